"""The findings of a hostile run (issue 9), each a class of inputs closed everywhere it enters.

Every case is a row of docs/robustness.md ("Hostile run"). Library calls raise sipfbm's
own error types; the CLI prints one line on stderr and exits 2.
"""

import math
import os

import numpy as np
import pytest

import sipfbm
from sipfbm import SettingsError, StateError
from sipfbm.cli.commands import main
from sipfbm.core.errors import SipfbmError

MODEL = sipfbm.SIPFBM()
PAPER = sipfbm.LQRController(sipfbm.PAPER_K)
Z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
HUGE = "9" * 400
START = "z0_deg = [0, 5, -5, 90, 0, 0, 0, 0]\n"


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(code, err):
    return code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1 and "Traceback" not in err


# ------------------------------------------------ 3: integers too large for a float, at every key
SCENARIO_KEYS = [("t_final = {}", "t_final"), ("substeps = {}", "substeps"), ("delay = {}", "delay"),
                 ("tau_limit = {}", "tau_limit"), ("fall_limit_deg = {}", "fall_limit_deg"), ("dt = {}", "dt"),
                 ("z0_deg = [0, 5, -5, {}, 0, 0, 0, 0]", "z0_deg"),
                 ("dt = 0.001\n[sensors]\nseed = {}", "seed"), ("dt = 0.001\n[sensors]\ncutoff_hz = {}", "cutoff_hz"),
                 ("dt = 0.001\n[sensors]\ncounts_per_rev = [{}, 1, 1, 1]", "counts_per_rev"),
                 ("[[knocks]]\nt = {}\nduration = 0.1\nforce = [0, 0]", "'t'"),
                 ("[[knocks]]\nt = 1\nduration = 0.1\nforce = [{}, 0]", "force"),
                 ("[[knocks]]\nt = 1\nduration = 0.1\nforce = [0, 0]\narm = {}", "arm"),
                 ("[parameters]\nmp = {}", "mp")]


@pytest.mark.parametrize("line, key", SCENARIO_KEYS)
@pytest.mark.parametrize("command", ["simulate", "run"])
def test_a_400_digit_integer_at_any_scenario_key_is_one_line_naming_it(capsys, tmp_path, line, key, command):
    text = line.format(HUGE)
    body = text if text.startswith("z0_deg") else START + text
    path = tmp_path / "s.toml"
    path.write_text(body + "\n")
    args = ["simulate", path, "--out", tmp_path / "o"] if command == "simulate" else \
        ["run", "--scenario", path, "--duration", "0.1", "--log", tmp_path / "r.csv"]
    code, _, err = cli(capsys, *args)
    assert one_line(code, err), err
    assert "too large" in err and key in err, err
    assert not (tmp_path / "r.csv").exists()


# ------------------------------------------------ 4, 5: files nested too deeply, not regular, too large
@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("args", [
    ["gains", "--params", "{f}"], ["simulate", "{f}"], ["run", "--scenario", "{f}", "--duration", "0.1"],
    ["export", "mjcf", "--params", "{f}"], ["run", "--plant", "comedi", "--calibration", "{f}"],
    ["plot", "{f}"], ["sweep", "--runs", "2", "--t-final", "0.01", "--params", "{f}"],
])
@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "deep", "big", "directory"])
def test_unreadable_files_are_refused_up_front(capsys, tmp_path, fifo, args, kind):
    if kind == "fifo":
        f = fifo
    elif kind == "/dev/zero":
        f = "/dev/zero"
    elif kind == "directory":
        f = tmp_path
    else:
        f = tmp_path / ("f.csv" if args[0] == "plot" else "f.toml")
        f.write_text("mp = " + "[" * 1000 + "]" * 1000 + "\n" if kind == "deep" else "x" * (5 << 20))
    code, _, err = cli(capsys, *[a.format(f=f) for a in args])
    assert one_line(code, err), err
    assert str(f) in err or "--calibration" in err


def test_a_utf8_bom_is_accepted_in_toml_and_csv(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_bytes(b"\xef\xbb\xbfmp = 0.2\n")
    assert sipfbm.Parameters.from_toml(rig).mp == 0.2
    code, _, err = cli(capsys, "simulate", "--out", tmp_path / "o", "--t-final", "0.05", "--no-figures")
    assert code == 0, err
    csv_path = tmp_path / "o" / "trajectory.csv"
    csv_path.write_bytes(b"\xef\xbb\xbf" + csv_path.read_bytes())
    code, _, err = cli(capsys, "plot", csv_path, "--out", tmp_path / "figs")
    assert code == 0, err


# ------------------------------------------------ 6, 7: seeds and run counts
@pytest.mark.parametrize("args, option", [
    (["sweep", "--runs", "3", "--t-final", "0.01", "--seed", "-1"], "--seed"),
    (["sweep", "--runs", "10000000000", "--t-final", "0.01"], "--runs"),
    (["sweep", "--runs", "99999999999999999999999", "--t-final", "0.01"], "--runs"),
    (["run", "--seed", "-1", "--duration", "0.1"], "--seed"),
    (["run", "--spin-us", "1e308", "--rt-priority", "0", "--duration", "0.3"], "--spin-us"),
])
def test_bad_counts_and_seeds_are_one_line_naming_the_option(capsys, tmp_path, args, option):
    code, _, err = cli(capsys, *args, *(["--log", tmp_path / "x.csv"] if args[0] == "run" else []))
    assert one_line(code, err), err
    assert option in err
    assert not (tmp_path / "x.csv").exists()


def test_a_scenario_sensor_seed_of_minus_one_is_named(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(START + "dt = 0.001\n[sensors]\nseed = -1\nnoise_std_deg = [0.1, 0.1, 0.1, 0.1]\n")
    code, _, err = cli(capsys, "simulate", path, "--out", tmp_path / "o")
    assert one_line(code, err) and "seed" in err


# ------------------------------------------------ 9: logs with values no plot can draw
@pytest.mark.parametrize("value", ["inf", "1e308", "nan", "x" * 200_000])
def test_plot_of_a_log_with_an_undrawable_value_is_one_line(capsys, tmp_path, value):
    log = tmp_path / "run.csv"
    log.write_text("t,q1,phi,theta,q2,tau1,tau2\n0,0,0,0,1.57,0,0\n" f"{value},0,0,0,1.57,0,0\n")
    code, _, err = cli(capsys, "plot", log, "--out", tmp_path / "figs")
    assert one_line(code, err), err
    assert "line 3" in err


# ------------------------------------------------ 19: wrong types at the API
@pytest.mark.parametrize("call, error, words", [
    (lambda: sipfbm.dlqr(*MODEL.linearize(), "1e-3"), SettingsError, "dt"),
    (lambda: sipfbm.dlqr(*MODEL.linearize(), 10**400), SettingsError, "dt"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 10**400, 1e-3), SettingsError, "t_final"),
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=[1, 2, 3]), SettingsError, "tau_limit"),
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=10**400), SettingsError, "tau_limit"),
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K, z_eq="abcdefgh"), SettingsError, "z_eq"),
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K.astype(complex)), SettingsError, "K"),
    (lambda: sipfbm.Knock(0, 0.1, ("a", "b")), SettingsError, "force"),
    (lambda: sipfbm.Knock(0, 0.1, (0, 0), arm="x"), SettingsError, "arm"),
    (lambda: sipfbm.Knock(t="0", duration=0.1, force=(0, 0)), SettingsError, "t"),
    (lambda: sipfbm.Knock(t=1e308, duration=0.1, force=(0, 0)), SettingsError, "t"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, 1e-3, knocks=[{"t": 0}]), SettingsError, "duration"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, 1e-3, fall_limit="x"), SettingsError, "fall_limit"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, None, rtol=0), SettingsError, "rtol"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0.astype(complex), 1.0, 1e-3), StateError, "z0"),
    (lambda: sipfbm.lqr(MODEL.linearize()[0].astype(complex), MODEL.linearize()[1]), SettingsError, "A"),
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K)(0.0, np.full(8, np.nan)), StateError, "non-finite"),
])
def test_wrong_types_at_the_api_are_named_sipfbm_errors(call, error, words, recwarn):
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, SipfbmError) and words in str(info.value)
    if error is SettingsError:
        assert words in info.value.settings
    assert not [w for w in recwarn if issubclass(w.category, (UserWarning, np.exceptions.ComplexWarning))]


# ------------------------------------------------ 20: huge values in messages; a log that is no file
def test_a_5_mb_value_gives_a_readable_line(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('mp = "' + "x" * 900_000 + '"\n')
    code, _, err = cli(capsys, "gains", "--params", rig)
    assert one_line(code, err) and len(err) < 600


def test_a_log_target_that_is_not_a_regular_file_is_refused(capsys, tmp_path):
    code, _, err = cli(capsys, "run", "--log", "/dev/null", "--overwrite", "--duration", "0.1")
    assert one_line(code, err) and "--log" in err and "regular file" in err
    assert not os.path.exists("/dev/null.json")


# ------------------------------------------------ 3, 19 as classes: any value at any key of any table
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sipfbm.scenario import spec as sc  # noqa: E402

ANY_NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
                       st.sampled_from([10**400, -10**400, 5e-324, -0.0, 1e308]), st.text(max_size=3),
                       st.booleans(), st.lists(st.integers(-10**400, 10**400), max_size=4))
SENSOR = st.dictionaries(st.sampled_from(sorted(sc._SENSOR_KEYS)), ANY_NUMBER, max_size=3)
KNOCK = st.dictionaries(st.sampled_from(sorted(sc._KNOCK_KEYS)), ANY_NUMBER, max_size=4)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(top=st.dictionaries(st.sampled_from(["t_final", "dt", "substeps", "delay", "tau_limit", "fall_limit_deg"]),
                           ANY_NUMBER, max_size=3),
       z0=st.lists(ANY_NUMBER, min_size=8, max_size=8), sensors=st.one_of(st.none(), SENSOR),
       knocks=st.lists(KNOCK, max_size=2))
def test_any_value_at_any_scenario_key_is_valid_or_named(top, z0, sensors, knocks):
    data = dict(top, z0_deg=z0, knocks=knocks)
    if sensors is not None:
        data["sensors"] = sensors
    try:
        s = sc.from_dict(data, "fuzz")
    except sc.ScenarioError as exc:
        assert str(exc).startswith("fuzz") and "\n" not in str(exc)
    else:
        assert np.all(np.isfinite(s.z0)) and math.isfinite(s.t_final) and math.isfinite(s.fall_limit)
        assert all(math.isfinite(k.t) and math.isfinite(k.duration) for k in s.knocks)


# ------------------------------------------------ a run's rows out of time order
@pytest.mark.parametrize("order", ["reversed", "shuffled"])
@pytest.mark.parametrize("command", ["plot", "animate"])
def test_a_log_whose_rows_are_out_of_time_order_is_one_line(capsys, tmp_path, order, command):
    import random

    assert cli(capsys, "simulate", "--t-final", "0.1", "--no-figures", "--out", tmp_path / "run")[0] == 0
    lines = (tmp_path / "run" / "trajectory.csv").read_text().splitlines(keepends=True)
    rows = lines[1:][::-1] if order == "reversed" else random.Random(1).sample(lines[1:], len(lines) - 1)
    bad = tmp_path / "bad.csv"
    bad.write_text(lines[0] + "".join(rows))
    args = ["plot", bad, "--out", tmp_path / "figs"] if command == "plot" else ["animate", bad, "-o", tmp_path / "a.html"]
    code, _, err = cli(capsys, *args)
    assert one_line(code, err) and "comes before the previous row's" in err, err
