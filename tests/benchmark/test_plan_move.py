"""``sipfbm benchmark --plan``: a planned 10 mm move run by its TVLQR under the criteria, scored with the goal rule.

The plan is computed here (CasADi + IPOPT, a few seconds); without CasADi these tests are skipped,
since planning and TVLQR both need it (``pip install 'sipfbm[optimal]'``).
"""

import json
import math

import numpy as np
import pytest

pytest.importorskip("casadi", reason="planning a move and its TVLQR need CasADi (pip install 'sipfbm[optimal]')")

from sipfbm.model import kinematics as kin  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.benchmark import Plan, run_benchmark  # noqa: E402
from sipfbm.benchmark.criteria import CRITERIA, run_draws  # noqa: E402
from sipfbm.benchmark.engine import LocalExecutor  # noqa: E402
from sipfbm.benchmark.move import GOAL_TOLERANCE, move_data  # noqa: E402
from sipfbm.benchmark.runs import merge_summaries, success  # noqa: E402
from sipfbm.cli.commands import main  # noqa: E402
from sipfbm.core.params import Parameters  # noqa: E402
from sipfbm.core.stops import StopCode  # noqa: E402

START, GOAL = (0.127, 0.127), (0.137, 0.127)
T_FINAL = 4.0


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    from sipfbm.optimal.plan import plan_move
    from sipfbm.optimal.plan_options import PlanOptions

    path = tmp_path_factory.mktemp("plans") / "move10.npz"
    plan_move(START, GOAL, Parameters(), PlanOptions(duration=1.0, intervals=20)).save(path)
    return path


@pytest.fixture(scope="module")
def result(plan_file):
    plan = Plan(controllers=("tvlqr",), criteria=("tilt", "noise", "torque"), runs_per_criterion=8,
                t_final=T_FINAL, move=move_data(plan_file, Parameters()))
    return run_benchmark(plan, LocalExecutor(2))


def test_the_move_balances_from_small_tilts_and_under_noise(result):
    tilt = result.condition_scores("tvlqr", "tilt")  # one run per condition: 2.5, 5, 7.5 ... 20 deg
    assert tilt[:3] == [1.0, 1.0, 1.0]
    assert result.score("tvlqr", "noise") >= 0.8 and result.score("tvlqr", "tilt") >= 0.5


def test_torque_noise_leaves_runs_balanced_but_off_the_goal(result):
    rec, ok = result.records[("tvlqr", "torque")], result.success("tvlqr", "torque")
    balanced = (rec["code"] == StopCode.OK) & (rec["last_out"] < rec["done"]) & (rec["peak_tau"] <= 1.0)
    off = balanced & (rec["goal_distance"] > GOAL_TOLERANCE)
    assert off.any() and not ok[off].any() and ok[balanced & ~off].all()


def _own_run(plan_file, j):
    """Run j of the tilt criterion, rebuilt here: the plan's start plus the run's tilt, TVLQR, ideal loop."""
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.optimal.execute import load_plan, plan_controller
    from sipfbm.sim.simulation import simulate

    params = Parameters()
    plan = load_plan(plan_file, params)
    crit = CRITERIA["tilt"]
    bound = math.radians(crit.conditions[j])  # 8 runs, 8 conditions: run j is condition j
    up, ut, _, _ = run_draws(0, "tilt", j)
    z0 = plan.z[0].copy()
    z0[S.PHI] += up * bound
    z0[S.THETA] += ut * bound
    traj = simulate(SIPFBM(params), plan_controller(plan, 1e-3), z0, T_FINAL, 1e-3, fall_limit=math.radians(20))
    return traj


def test_end_position_rule_against_the_runs_own_final_states(result, plan_file):
    rec = result.records[("tvlqr", "tilt")]
    ok = result.success("tvlqr", "tilt")
    for j in range(8):
        traj = _own_run(plan_file, j)
        assert rec["done"][j] == len(traj.t) - 1
        if traj.status != "completed":
            assert rec["code"][j] != StopCode.OK and not ok[j]
            continue
        x, y = kin.direct(traj.z[-1, S.Q1], traj.z[-1, S.Q2], Parameters(), branch=1)
        distance = math.hypot(x - GOAL[0], y - GOAL[1])
        assert rec["goal_distance"][j] == pytest.approx(distance, rel=1e-9, abs=1e-12)
        tilt_end = max(abs(traj.z[-1, S.PHI]), abs(traj.z[-1, S.THETA]))
        if ok[j]:
            assert distance <= GOAL_TOLERANCE and tilt_end <= math.radians(2.0)
        elif tilt_end <= math.radians(2.0) and rec["last_out"][j] < rec["done"][j]:
            assert distance > GOAL_TOLERANCE  # balanced at the end, failed only on the goal
    assert np.all(rec["goal_distance"][ok] <= GOAL_TOLERANCE)


def test_success_needs_the_goal_only_with_a_move(result):
    rec = {"code": np.zeros(3, np.int64), "done": np.full(3, 100), "peak_tilt": np.zeros(3),
           "peak_tau": np.zeros(3), "last_out": np.full(3, -1), "goal_distance": np.array([0.5e-3, 2e-3, np.nan])}
    assert success(result.plan, rec).tolist() == [True, False, False]
    assert success(Plan(), rec).tolist() == [True, True, True]


def test_benchmark_json_names_the_plan_file_and_hash(result, plan_file):
    import hashlib

    move = result.to_dict()["plan"]["move"]
    assert move["file"] == "move10.npz" and move["sha256"] == hashlib.sha256(plan_file.read_bytes()).hexdigest()
    assert move["goal_mm"] == pytest.approx([137.0, 127.0]) and "npz" not in move


def test_a_plan_for_other_parameters_is_refused(capsys, tmp_path, plan_file):
    toml = tmp_path / "rig.toml"
    Parameters().replace(mp=0.2).save_toml(toml)
    rc = main(["benchmark", "--plan", str(plan_file), "--params", str(toml), "--criteria", "tilt",
               "--runs-per-criterion", "2", "-o", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "other parameters" in err and "mp" in err
    assert not (tmp_path / "b").exists()


def test_tvlqr_without_a_plan_and_a_run_shorter_than_the_plan_are_refused(capsys, plan_file):
    assert main(["benchmark", "tvlqr", "--criteria", "tilt", "--runs-per-criterion", "2"]) == 2
    assert "--plan" in capsys.readouterr().err
    assert main(["benchmark", "--plan", str(plan_file), "--t-final", "0.5", "--criteria", "tilt",
                 "--runs-per-criterion", "2"]) == 2
    assert "t_final must be longer than the plan's 1 s" in capsys.readouterr().err


def test_resume_with_another_plan_is_refused(capsys, tmp_path, plan_file):
    from sipfbm.optimal.plan import Plan as Move

    other = tmp_path / "other.npz"
    p = Move.load(plan_file)
    Move(p.t, p.z, p.tau * 1.001, p.status, p.objective, p.cost, p.start, p.goal, p.options, p.branch,
         p.params).save(other)
    out = tmp_path / "b"
    args = ["benchmark", "--criteria", "tilt", "--runs-per-criterion", "2", "--no-figure"]
    assert main(args + ["--plan", str(plan_file), "-o", str(out)]) == 0
    capsys.readouterr()
    before = sorted(p.name for p in (out / "chunks").iterdir())
    assert main(args + ["--plan", str(other), "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "other.npz" in err and "move10.npz" in err
    assert sorted(p.name for p in (out / "chunks").iterdir()) == before
    assert main(args + ["--plan", str(plan_file), "--resume", str(out)]) == 0


def test_a_python_controllers_summary_is_collected_per_criterion(tmp_path):
    plan = Plan(controllers=("tests.benchmark.plan_helpers:summarised", "paper"), criteria=("tilt", "lag"),
                runs_per_criterion=5, t_final=0.3)
    res = run_benchmark(plan, LocalExecutor(1))
    entry = res.to_dict()["controllers"]["tests.benchmark.plan_helpers:summarised"]["criteria"]
    for k in ("tilt", "lag"):
        assert entry[k]["summary"] == {"runs": 5, "ran": 5, "label": "paper gains", "rate_hz": 1000.0}
    assert all("summary" not in v for v in res.to_dict()["controllers"]["paper"]["criteria"].values())


def test_summaries_merge_counts_by_sum_and_times_by_worst():
    a = {"solves": 10, "p99_ms": 2.0, "worst_ms": None, "variant": "rti", "late": 1}
    b = {"solves": 5, "p99_ms": 3.5, "worst_ms": 4.0, "variant": "full", "late": 0}
    assert merge_summaries([a, b]) == {"runs": 2, "solves": 15, "p99_ms": 3.5, "worst_ms": 4.0, "late": 1}
    assert merge_summaries([merge_summaries([a]), merge_summaries([a, a])])["solves"] == 30


def test_a_controllers_summary_is_read_back_on_a_resume(tmp_path):
    from sipfbm.benchmark.store import ChunkStore

    plan = Plan(controllers=("tests.benchmark.plan_helpers:summarised",), criteria=("tilt",),
                runs_per_criterion=3, t_final=0.2)
    first = run_benchmark(plan, LocalExecutor(1), ChunkStore(tmp_path, plan, resume=False))
    again = run_benchmark(plan, LocalExecutor(1), ChunkStore(tmp_path, plan, resume=True))
    assert json.dumps(again.to_dict()["controllers"]) == json.dumps(first.to_dict()["controllers"])


def test_a_chunk_file_from_before_checksums_is_recomputed_and_named(tmp_path):
    from sipfbm.benchmark.store import ChunkStore

    plan = Plan(controllers=("paper",), criteria=("tilt",), runs_per_criterion=2, t_final=0.2)
    fresh = run_benchmark(plan, LocalExecutor(1))
    ChunkStore(tmp_path, plan, resume=False)
    old = {"code": np.zeros(2, np.int64), "done": np.full(2, 200), "peak_tilt": np.full(2, 0.01),
           "peak_tau": np.full(2, 0.1), "last_out": np.full(2, -1)}  # as written before plans and checksums
    np.savez(tmp_path / "chunks" / "c0-k0-0000000.npz", **old)
    store = ChunkStore(tmp_path, plan, resume=True)
    assert len(store.damaged) == 1 and "carries no checksum" in store.damaged[0]
    again = run_benchmark(plan, LocalExecutor(1), store)
    assert json.dumps(again.to_dict()["controllers"]) == json.dumps(fresh.to_dict()["controllers"])
    assert ChunkStore(tmp_path, plan, resume=True).damaged == []  # the new chunk file replaced it
