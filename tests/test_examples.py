"""The scripts in examples/ run, and their results say what their docstrings claim."""

import pathlib
import runpy

import numpy as np

import sipfbm

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def load(name: str) -> dict:
    return runpy.run_path(str(EXAMPLES / f"{name}.py"))  # defines main() without running it


def test_every_example_is_tested_here():
    tested = {"model_mismatch", "lqr_weights", "custom_controller"}
    # Not run here: trains PPO for minutes and needs torch and stable-baselines3, in no extra of sipfbm
    # (its controller wrapper is tested with a torch-free policy in tests/test_policy.py).
    not_run = {"ppo_balance"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested | not_run


def test_model_mismatch_scales_the_links_and_the_pendulum_and_the_nominal_plant_balances(capsys):
    ex = load("model_mismatch")
    p = sipfbm.Parameters()
    q = ex["scaled"](p, 1.25, 0.8)
    assert q.I3 == 1.25 * p.I3 and q.m1 == 1.25 * p.m1 and q.mp == 0.8 * p.mp and q.lcp == p.lcp
    rows = ex["main"](link_scales=(1.0,), pendulum_scales=(1.0,))
    assert rows[0]["status"] == "completed" and rows[0]["peak_tilt_deg"] < 10.0
    assert len(capsys.readouterr().out.splitlines()) == 2  # header and one row


def test_a_heavier_tilt_weight_gives_a_smaller_peak_tilt(capsys):
    rows = load("lqr_weights")["main"](tilt_weights=(6.0, 600.0))
    assert [r["status"] for r in rows] == ["completed", "completed"]
    assert rows[1]["peak_tilt_deg"] < rows[0]["peak_tilt_deg"]
    assert all(0.0 < r["slowest_pole"] < 1.0 for r in rows)  # stable discrete poles


def test_the_soft_start_fades_the_torque_in_and_clips_it():
    ex = load("custom_controller")
    ctrl = ex["SoftStartLQR"](sipfbm.PAPER_K, ramp=0.5, limit=0.5)
    tilted = sipfbm.PAPER_EQUILIBRIUM + np.radians([0, 5, -5, 0, 0, 0, 0, 0])
    full = sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=0.5)(0.0, tilted)
    np.testing.assert_allclose(ctrl(10.0, tilted), 0.0)  # the first call starts the ramp
    np.testing.assert_allclose(ctrl(10.25, tilted), 0.5 * full)
    np.testing.assert_allclose(ctrl(11.0, tilted), full)
    assert np.all(np.abs(full) <= 0.5)
    ctrl.reset()
    np.testing.assert_allclose(ctrl(20.0, tilted), 0.0)


def test_one_controller_balances_in_simulation_and_on_the_real_time_loop(capsys):
    out = load("custom_controller")["main"](duration=1.5)
    assert out["simulated"]["status"] == "completed" and out["real_time"]["status"] == "completed"
    assert out["simulated"]["final_tilt_deg"] < 0.1
    # On the loop, "balanced" as sipfbm run defines it (final tilt < 5 deg): a VM stall of tens of ms
    # near the end can leave a few degrees (see tests/realtime/test_runtime.py).
    assert out["real_time"]["final_tilt_deg"] < 5.0
