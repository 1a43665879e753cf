"""`simulate --estimator NAME`: the paper's knocked experiment run with each estimator, its error in the summary."""

import json

import pytest

from sipfbm.cli.commands import main


def _run(tmp_path, capsys, *extra):
    out = tmp_path / "-".join(extra or ("raw",))
    assert main(["simulate", "paper-experiment", "--out", str(out), "--no-figures", *extra]) == 0
    capsys.readouterr()
    return json.loads((out / "summary.json").read_text())


def test_each_estimator_holds_the_knocked_experiment_and_reports_its_error(tmp_path, capsys):
    rms = {}
    for name in ("filter", "kalman", "ekf"):
        summary = _run(tmp_path, capsys, "--estimator", name)
        assert summary["status"] == "completed" and summary["controller"] == f"paper + {name}"
        rms[name] = summary["estimation_rms"]
    # the filter is today's velocity estimate: its rates are the raw run's measurement, within rounding
    raw = _run(tmp_path, capsys)
    assert raw["status"] == "completed" and "estimation_rms" not in raw
    # the model-based filters see through the quantization; over the whole knocked run (measured: joint
    # rates 3.3-11x, pendulum rates 1.7-1.9x, angles 1.2-1.7x better than the velocity filter's)
    for name in ("kalman", "ekf"):
        for state, ratio in (("dq1", 1 / 3), ("dq2", 1 / 3), ("dphi", 0.7), ("dtheta", 0.7), ("q1", 1.0),
                             ("phi", 1.0), ("theta", 1.0), ("q2", 1.0)):
            assert rms[name][state] < ratio * rms["filter"][state], (name, state, rms)


def test_an_unknown_estimator_is_one_line(capsys):
    assert main(["simulate", "--estimator", "kalmann", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "kalmann" in err


def test_run_feeds_the_controller_the_estimate_on_the_1khz_loop(tmp_path):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--plant", "sim", "--estimator", "ekf",
                           "--scenario", "paper-experiment", "--duration", "1", "--log", str(tmp_path / "run.csv"),
                           "--json"], capture_output=True, text=True, timeout=300)
    assert "controller: paper + ekf" in done.stderr, done.stderr
    summary = json.loads(done.stdout)
    assert summary["estimator"] == "ekf" and summary["cycles"] > 0
    # 0: completed; 1: a watchdog stop on a busy machine (the loop's own rule), never a traceback
    assert done.returncode == 0 or (done.returncode == 1 and summary["stop_reason"] != "completed"), done.stderr
