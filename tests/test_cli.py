"""The `sipfbm` command line: outputs, JSON schema, and one-line errors with exit status 2."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sipfbm.cli.commands import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_gains_json_has_the_documented_keys(capsys):
    code, out, err = run(capsys, "gains", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    for key in ("state", "input", "A", "B", "K", "K_discrete", "dt", "eigenvalues", "paper_K"):
        assert key in data
    assert data["state"] == ["q1", "phi", "theta", "q2", "dq1", "dphi", "dtheta", "dq2"]
    assert data["input"] == ["tau1", "tau2"]
    assert np.array(data["A"]).shape == (8, 8) and np.array(data["B"]).shape == (8, 2)
    assert np.array(data["K"]).shape == (2, 8) and np.array(data["K_discrete"]).shape == (2, 8)
    assert data["dt"] == 1e-3
    assert len(data["eigenvalues"]) == 8 and all(re < 0 for re, _ in data["eigenvalues"])
    # the gains as printed in Sec. 4.3.1 of the paper (k11 k13 k15 k17 / k22 k24 k26 k28), typed from the page
    printed = [[-0.6236, 0, -4.9548, 0, -0.2669, 0, -0.6912, 0], [0, 4.7337, 0, -0.6236, 0, 0.6591, 0, -0.2618]]
    np.testing.assert_array_equal(data["paper_K"], printed)


def test_gains_text_shows_the_comparison(capsys):
    code, out, _ = run(capsys, "gains")
    assert code == 0
    assert "k13" in out and "-4.9548" in out and "%" in out


def test_gains_with_a_parameter_file(capsys, tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("mp = 0.2\n")
    code, out, _ = run(capsys, "gains", "--params", str(path), "--json")
    code0, out0, _ = run(capsys, "gains", "--json")
    assert code == 0 and json.loads(out)["K"] != json.loads(out0)["K"]


def test_kinematics_direct_and_inverse_json(capsys):
    code, out, _ = run(capsys, "kinematics", "direct", "0", str(math.pi / 2), "--json")
    assert code == 0
    d = json.loads(out)
    assert set(d) == {"xb", "yb", "beta1", "beta2"}
    assert d["xb"] == pytest.approx(0.127) and d["yb"] == pytest.approx(0.127)
    code, out, _ = run(capsys, "kinematics", "inverse", "0.127", "0.127", "--json")
    d = json.loads(out)
    assert set(d) == {"q1", "q2", "beta1", "beta2"}
    assert d["q1"] == pytest.approx(0, abs=1e-12) and d["q2"] == pytest.approx(math.pi / 2)


def test_negative_angles_are_arguments_not_options(capsys):
    code, out, _ = run(capsys, "kinematics", "direct", "-0.1", "1.6", "--json")
    assert code == 0 and "xb" in json.loads(out)


@pytest.mark.parametrize(
    "args, words",
    [
        (["kinematics", "inverse", "1", "1"], "out of reach"),
        (["kinematics", "direct", "3.14159", "0"], "q1"),
        (["kinematics", "direct", "nan", "0"], "q1"),
        (["kinematics", "direct", "abc", "1"], "Q1"),
        (["kinematics", "direct"], "Missing argument"),
        (["kinematics", "inverse", "0.1", "0.1", "--mode", "x"], "mode"),
        (["gains", "--params", "/nonexistent/rig.toml"], "cannot read"),
        (["gains", "--dt", "-1"], "--dt"),
        (["no-such-command"], "No such command"),
    ],
)
def test_errors_are_one_line_with_status_2(capsys, args, words):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("sipfbm: ")
    assert words in err
    assert "Traceback" not in err


def test_bad_parameter_file_names_the_key(capsys, tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("mp = -1\n")
    code, _, err = run(capsys, "gains", "--params", str(path))
    assert code == 2 and "mp" in err and err.count("\n") == 1


def test_console_script_exit_status():
    """The installed entry point turns main's return value into the exit status."""
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "kinematics", "inverse", "1", "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_export_mjcf_writes_a_loadable_model(capsys, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    out = tmp_path / "rig.xml"
    code, stdout, err = run(capsys, "export", "mjcf", "-o", str(out))
    assert code == 0, err
    model = mujoco.MjModel.from_xml_path(str(out))
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    assert names == ["q1", "beta1", "phi", "theta", "q2", "beta2"] or sorted(names) == sorted(
        ["q1", "beta1", "phi", "theta", "q2", "beta2"])
    code, _, err = run(capsys, "export", "mjcf", "-o", str(tmp_path / "missing" / "rig.xml"))
    assert code == 0 and (tmp_path / "missing" / "rig.xml").is_file()  # its directory made, as every output's
    (tmp_path / "a-file").write_text("")
    code, _, err = run(capsys, "export", "mjcf", "-o", str(tmp_path / "a-file" / "rig.xml"))
    assert code == 2 and err.count("\n") == 1  # a directory that cannot be made: one line


def test_the_command_list_is_not_truncated(capsys):
    from sipfbm.cli.commands import cli, main

    assert main(["--help"]) == 0
    listing = capsys.readouterr().out.split("Commands:")[1]
    lines = [line for line in listing.splitlines() if line.strip()]
    assert len(lines) == len(cli.commands) and not any(line.rstrip().endswith("...") for line in lines)


@pytest.mark.parametrize("args, words", [
    (["kinematics", "direct", "0", "1.5707963267948966"], ["xb", "yb", "m"]),
    (["kinematics", "inverse", "0.127", "0.127"], ["q1", "beta2", "rad"]),
    (["gains"], ["k13", "-4.9548"]),
    (["scenarios"], ["paper-simulation", "paper-experiment", "free-fall"]),
    (["sweep", "--runs", "3", "--t-final", "0.5"], ["balanced", "3"]),
    (["simulate", "free-fall", "--no-figures"], ["status            fell: the pendulum fell past 30 deg",
                                                 "peak tilt", "wrote"]),
])
def test_the_text_output_of_each_command(capsys, tmp_path, monkeypatch, args, words):
    from sipfbm.cli.commands import main

    monkeypatch.chdir(tmp_path)
    assert main(args) == 0
    out = capsys.readouterr().out
    for w in words:
        assert w in out, (w, out)


def test_gains_print_no_negative_zeros(capsys):
    from sipfbm.cli.commands import main

    assert main(["gains"]) == 0
    out = capsys.readouterr().out
    assert "-0. " not in out and "-0.]" not in out, out


def test_the_mjcf_scene_has_no_float_noise():
    import re

    from sipfbm.export.mjcf import mjcf

    from sipfbm import Parameters

    text = mjcf(Parameters())
    world = text[text.index("<worldbody>"):text.index('<body name="link1"')]
    noisy = [n for n in re.findall(r"-?\d+\.\d+", world) if len(n.lstrip("-").replace(".", "").strip("0")) > 10]
    assert not noisy, noisy


def test_a_shown_scenario_is_a_file_that_simulates_as_the_shipped_one(tmp_path, capsys):
    # scenarios --show NAME > mine.toml; simulate mine.toml: the same run as simulate NAME
    assert main(["scenarios", "--show", "free-fall"]) == 0
    mine = tmp_path / "mine.toml"
    mine.write_text(capsys.readouterr().out)
    for source, out in ((str(mine), "a"), ("free-fall", "b")):
        assert main(["simulate", source, "--out", str(tmp_path / out), "--no-figures"]) == 0
    a, b = ((tmp_path / d / "trajectory.csv").read_text() for d in "ab")
    assert a == b and len(a.splitlines()) > 10
    capsys.readouterr()
    assert main(["scenarios", "--show", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "paper-simulation" in err


@pytest.mark.parametrize("args, words", [
    (["kinematics", "direct", "0", "90"], "90 deg = 1.5708 rad"),
    (["kinematics", "inverse", "127", "127"], "127 mm = 0.127 m"),
])
def test_a_value_in_the_wrong_unit_is_refused_with_the_conversion(capsys, args, words):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
