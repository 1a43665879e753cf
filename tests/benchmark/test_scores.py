"""Scores: reproducible with a seed, zero for a controller that does nothing, the paper's K as the sweep finds."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.sim import sweep as sw
from sipfbm.benchmark import Plan, run_benchmark
from sipfbm.benchmark import runs as R
from sipfbm.benchmark.engine import LocalExecutor
from sipfbm.benchmark.plan import Chunk
from sipfbm.core.outputs import dumps
from sipfbm.core.stops import FALL_LIMIT
from sipfbm.sim.trajectory import SETTLING_BAND

SMALL = dict(runs_per_criterion=24, t_final=2.0)


def test_the_same_seed_gives_the_same_records_and_another_seed_other_runs():
    plan = Plan(controllers=("paper",), seed=7, **SMALL)
    a = run_benchmark(plan, LocalExecutor(2))
    b = run_benchmark(plan, LocalExecutor(1))
    for key in a.records:
        for name in a.records[key]:
            np.testing.assert_array_equal(a.records[key][name], b.records[key][name])
    assert dumps(a.to_dict()["controllers"]) == dumps(b.to_dict()["controllers"])  # NaN: conditions without runs
    c = run_benchmark(Plan(controllers=("paper",), seed=8, **SMALL), LocalExecutor(2))
    assert not np.array_equal(a.records[("paper", "tilt")]["peak_tilt"], c.records[("paper", "tilt")]["peak_tilt"])


def test_a_controller_that_does_nothing_scores_zero_everywhere():
    result = run_benchmark(Plan(controllers=("zero",), runs_per_criterion=24, t_final=5.0), LocalExecutor(2))
    for k in result.plan.criteria:
        assert result.score("zero", k) == 0.0, k
    assert result.score("zero") == 0.0


def test_the_paper_K_scores_on_initial_tilt_what_the_sweep_finds():
    """With the sweep's notion of balanced (30 deg fall limit, 0.5 deg settling band, no torque limit)."""
    plan = Plan(controllers=("paper",), criteria=("tilt",), runs_per_criterion=96, t_final=5.0,
                tilt_limit=FALL_LIMIT, end_band=SETTLING_BAND, tau_max=math.inf)
    result = run_benchmark(plan, LocalExecutor(2))
    _, z0, _ = R.chunk_runs(plan, Chunk(0, 0, 0, 96))
    swept = sw.sweep(sipfbm.SIPFBM(), sipfbm.LQRController(sipfbm.PAPER_K), z0, t_final=5.0, dt=1e-3)
    np.testing.assert_array_equal(result.success("paper", "tilt"), swept.balanced)
    assert 0.2 < result.score("paper", "tilt") < 1.0  # the grid reaches tilts the loop cannot catch
    # and a few of them against the simulator itself
    for i in (0, 40, 95):
        run = sipfbm.simulate(sipfbm.SIPFBM(), sipfbm.LQRController(sipfbm.PAPER_K), z0[i], 5.0, 1e-3)
        balanced = run.status == "completed" and run.settling_time() is not None
        assert balanced == bool(result.success("paper", "tilt")[i]), i


def test_condition_scores_fall_with_harder_conditions():
    result = run_benchmark(Plan(controllers=("paper",), criteria=("delay", "tilt"), runs_per_criterion=48,
                                t_final=3.0), LocalExecutor(2))
    for k in ("delay", "tilt"):
        s = result.condition_scores("paper", k)
        assert s[0] == 1.0 and s[-1] < 0.5, (k, s)


def test_json_and_table_name_every_controller_and_criterion():
    result = run_benchmark(Plan(controllers=("paper", "dlqr"), criteria=("lag",), runs_per_criterion=6,
                                t_final=1.0), LocalExecutor(2))
    d = result.to_dict()
    assert set(d["controllers"]) == {"paper", "dlqr"} and d["runs"] == 12
    assert len(d["controllers"]["paper"]["criteria"]["lag"]["condition_scores"]) == 6
    assert "paper" in result.table() and "lag" in result.table()
