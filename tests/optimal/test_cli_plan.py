"""`sipfbm plan`: a plan written; bad input is one line on stderr, status 2, and nothing written."""

import json

import numpy as np
import pytest

from sipfbm.cli.commands import main
from sipfbm.optimal.plan import Plan


def test_plan_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "plan.npz"
    assert main(["plan", "97,127", "157,127", "--intervals", "20", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["status"] == "Solve_Succeeded" and report["peak_torque_Nm"] <= 1.0
    plan = Plan.load(out)
    assert len(plan.tau) == 20 and plan.goal == pytest.approx((0.157, 0.127))
    assert [p.name for p in tmp_path.iterdir()] == ["plan.npz"]


@pytest.mark.parametrize("args, words", [
    (["97,127", "400,127"], "out of reach"),
    (["97,127", "126.8,219.5"], "singularity margin"),
    (["97,127", "157,127", "--objective", "time", "--tau-limit", "0.001", "--t-max", "0.5", "--intervals", "20"],
     "IPOPT status"),
    (["97,127", "157,127", "--tau-limit", "nan"], "tau_limit"),
    (["97,127", "157,127", "--duration", "inf"], "duration"),
    (["97,127", "157,127", "--tilt-limit-deg", "nan"], "tilt"),
    (["97;127", "157,127"], "FROM"),
    (["97,127", "157,nan"], "TO"),
])
def test_bad_input_is_one_line_status_2_and_nothing_written(tmp_path, capsys, args, words):
    out = tmp_path / "plan.npz"
    out.write_bytes(b"the user's earlier file")
    assert main(["plan", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sipfbm: ") and words in err[0], err
    assert out.read_bytes() == b"the user's earlier file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.npz"]


def test_plan_and_run_with_tvlqr(tmp_path, capsys):
    out = tmp_path / "plan.npz"
    assert main(["plan", "97,127", "157,127", "-o", str(out), "--simulate", str(tmp_path / "run"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    sim = report["simulation"]
    assert sim["status"] == "completed" and sim["final_base_error_mm"] < 1.0
    assert (tmp_path / "run" / "trajectory.csv").exists()
    t = np.loadtxt(tmp_path / "run" / "trajectory.csv", delimiter=",", skiprows=1, usecols=0)
    assert t[-1] == pytest.approx(3.5, abs=2e-3)
