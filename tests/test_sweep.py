"""The Monte Carlo sweep: each run is the simulator's run from the same start, whatever the threads."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.sim import sweep as sw

MODEL = sipfbm.SIPFBM()
PAPER = sipfbm.LQRController(sipfbm.PAPER_K)


def test_random_tilts_are_seeded_and_within_the_bound():
    a = sw.random_tilts(50, math.radians(5.0), seed=3)
    np.testing.assert_array_equal(a, sw.random_tilts(50, math.radians(5.0), seed=3))
    assert not np.array_equal(a, sw.random_tilts(50, math.radians(5.0), seed=4))
    tilt = a[:, [sipfbm.core.state.PHI, sipfbm.core.state.THETA]]
    assert np.all(np.abs(tilt) <= math.radians(5.0)) and np.abs(tilt).max() > math.radians(4.0)
    np.testing.assert_array_equal(np.delete(a, [1, 2], axis=1), np.tile(np.delete(sipfbm.PAPER_EQUILIBRIUM, [1, 2]),
                                                                       (50, 1)))


def test_each_sweep_run_is_the_simulators_run_from_the_same_start():
    z0s = sw.random_tilts(6, math.radians(25.0), seed=1)  # large tilts: some fall, some balance
    result = sw.sweep(MODEL, PAPER, z0s, t_final=2.0, dt=1e-3, workers=2)
    statuses = []
    for i, z0 in enumerate(z0s):
        run = sipfbm.simulate(MODEL, PAPER, z0, 2.0, 1e-3)
        statuses.append(run.status)
        assert (result.code[i] == 0) == (run.status == "completed")
        assert (result.code[i] == 10) == (run.status == "fell")
        np.testing.assert_allclose(result.peak_tilt[i], run.tilt.max(), rtol=1e-12)
        np.testing.assert_allclose(result.t_end[i], run.t[-1], rtol=1e-12)  # same last sample
        if run.status == "completed":
            settle = run.settling_time()
            assert (settle is None and np.isnan(result.settling_time[i])) or \
                result.settling_time[i] == pytest.approx(settle, abs=1e-12)
            np.testing.assert_allclose(result.peak_torque[i], np.abs(run.tau[:-1]).max(), rtol=1e-12)
    assert {"completed", "fell"} <= set(statuses), statuses  # the comparison covered both outcomes


def test_the_number_of_threads_does_not_change_the_results():
    z0s = sw.random_tilts(8, math.radians(5.0), seed=2)
    one = sw.sweep(MODEL, PAPER, z0s, t_final=1.0, dt=1e-3, workers=1)
    two = sw.sweep(MODEL, PAPER, z0s, t_final=1.0, dt=1e-3, workers=2)
    for name in ("code", "t_end", "settling_time", "peak_tilt", "peak_torque"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    assert one.summary()["balanced"] == 8


# ---- the command: a torque limit, every stop named and explained ----------------------------------

def _sweep_cli(capsys, *args):
    from sipfbm.cli.commands import main

    code = main(["sweep", "--runs", "40", "--t-final", "2", "--max-tilt-deg", "20", *args])
    out = capsys.readouterr().out
    assert code == 0
    return out


def test_the_sweep_command_limits_the_torque_to_the_supervisors_by_default(capsys):
    import json

    limited = json.loads(_sweep_cli(capsys, "--json"))
    free = json.loads(_sweep_cli(capsys, "--json", "--tau-limit", "inf"))
    assert limited["tau_limit_Nm"] == 1.0 and limited["peak_torque_max_Nm"] == 1.0  # 20 deg starts saturate
    assert free["peak_torque_max_Nm"] > 1.0


def test_the_sweep_command_counts_every_kind_of_stop_and_says_what_it_means(capsys):
    import json

    from sipfbm.core.stops import StopCode

    summary = json.loads(_sweep_cli(capsys, "--json"))
    stops = summary["stops"]
    assert stops and "OK" not in stops and stops.get("FELL", 0) == summary["fell"] > 0
    assert summary["balanced"] + sum(stops.values()) <= summary["runs"]
    table = _sweep_cli(capsys)
    for name in stops:
        assert f"  {name}: {StopCode[name].meaning}" in table
        assert f"{StopCode[name].word} ({name}) {stops[name]}" in table
