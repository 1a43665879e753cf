"""The benchmark on a rig with model extensions: the simulator's runs of that rig; Table 1's runs as they were."""

import json
import math
from dataclasses import asdict

import numpy as np
import pytest

import sipfbm
from sipfbm.engine import lockstep as _lockstep
from sipfbm.benchmark import Plan
from sipfbm.benchmark import _lanes
from sipfbm.benchmark import runs as R
from sipfbm.benchmark.plan import Chunk
from sipfbm.cli.commands import main
from sipfbm.engine.events import check_events
from sipfbm.core.stops import FALL_LIMIT, SINGULARITY_LIMIT, StopCode

#: An identified rig: every kind of extension (viscous and Coulomb friction, rotors, the actuator lag).
RIG = sipfbm.Parameters(b_q1=0.004, b_q2=0.006, b_phi=2e-4, b_theta=1e-4, Fc_q1=0.002, Fc_q2=0.003,
                        Fc_phi=1e-4, Jr1=0.0008, Jr2=0.0012, T_act=0.004)
PAPER = sipfbm.LQRController(sipfbm.PAPER_K)
DT = 1e-3
_WORD = {c.word: int(c) for c in StopCode}


def _lqr(K, z_eq, lim, z):
    """``clip(-K (z - z_eq))`` summed in the order of ``sipfbm.engine.simloop.lqr_torque``."""
    u = np.empty(2)
    for r in range(2):
        s = 0.0
        for j in range(8):
            s -= K[r, j] * (z[j] - z_eq[j])
        u[r] = min(max(s, -lim[r]), lim[r])
    return u


def test_the_extended_lanes_run_the_simulators_run_of_the_rig():
    """Lanes stepped by step_lanes_ext under the LQR law: simulate's states, sample by sample, and its stop."""
    model = sipfbm.SIPFBM(RIG)
    z0 = np.tile(sipfbm.PAPER_EQUILIBRIUM, (3, 1))
    z0[:, 1] = [0.03, -0.12, 0.2]  # balances; near-singular (an event); unreachable (a step fails)
    z0[:, 2] = [-0.02, 0.1, 0.2]
    n = 1200
    runs = [sipfbm.simulate(model, PAPER, z, n * DT, DT, method="fast") for z in z0]
    done = [len(r.t) - 1 for r in runs]
    codes = [_WORD[r.status] for r in runs]
    z, a = z0.copy(), np.zeros((3, 2))
    out, status = np.empty_like(z), np.zeros(3, np.int64)
    for k in range(max(done) + 1 if max(done) < n else n):
        u = np.array([_lqr(PAPER.K, PAPER.z_eq, PAPER.tau_limit, row) for row in z])
        _lockstep.step_lanes_ext(z, u, a, np.zeros((3, 3)), 0.0, (model.parameter_array, np.array(RIG.extensions()),
                                                                   model.branch), DT, out, status)
        for i, run in enumerate(runs):
            if k < done[i]:
                assert status[i] == StopCode.OK, (i, k)
                np.testing.assert_allclose(out[i], run.z[k + 1], rtol=1e-12, atol=1e-13)
                if k + 1 == done[i] and StopCode(codes[i]).is_event:  # stopped on an event of this state
                    stop = check_events(out[i].copy(), model.parameter_array, model.branch, FALL_LIMIT, SINGULARITY_LIMIT,
                                        np.empty(2))
                    assert stop == codes[i], (i, stop, codes[i])
            elif k == done[i] and not StopCode(codes[i]).is_event:  # the step failed: so does the lane's
                assert status[i] == codes[i], (i, k, status[i], codes[i])
        z = out.copy()
    assert codes[0] == StopCode.OK and StopCode(codes[1]).is_event and codes[2] not in (0, codes[1]), codes


class SequentialLQR(sipfbm.LQRController):
    """LQRController's feedback called from Python, summed as the compiled law sums it (the same numbers)."""

    def __call__(self, t, y):
        return _lqr(self.K, self.z_eq, self.tau_limit, np.asarray(y, float))


def _both_paths(name, runs, t_final, params):
    """Records of the compiled path (LQRController) and the Python path (the same K, called from Python)."""
    plan = Plan(controllers=("paper",), criteria=(name,), runs_per_criterion=runs, t_final=t_final,
                params=asdict(params))
    settings, z0, seeds = R.chunk_runs(plan, Chunk(0, 0, 0, runs))
    fast, slow = {}, {}
    for out, ctrl, group in ((fast, PAPER, R._linear_group), (slow, SequentialLQR(sipfbm.PAPER_K), R._python_group)):
        for i, s in enumerate(settings):
            rec = group(plan, s.plant(plan.parameters()), ctrl, [s], z0[i:i + 1], seeds[i:i + 1])
            for k, v in rec.items():
                out.setdefault(k, []).append(v[0])
    return plan, {k: np.array(v) for k, v in fast.items()}, {k: np.array(v) for k, v in slow.items()}


@pytest.mark.parametrize("name, runs", [("torque", 5), ("delay", 6), ("knock", 8), ("encoder", 6), ("lag", 6),
                                        ("friction", 6)])
def test_on_an_identified_rig_the_compiled_lanes_run_what_simulate_runs(name, runs):
    """The plan's nominal rig has every extension: lanes (step_lanes_ext, sweep_linear_ext) against
    simulate's extended model behind the benchmark's Actuator (delay, torque noise), the feedback summed
    in the same order: the same stops, in the same samples, even of the runs that blow up."""
    plan, fast, slow = _both_paths(name, runs, 1.5, RIG)
    np.testing.assert_array_equal(R.success(plan, fast), R.success(plan, slow))
    np.testing.assert_array_equal(fast["code"], slow["code"])
    np.testing.assert_array_equal(fast["done"], slow["done"])
    np.testing.assert_allclose(fast["peak_tilt"], slow["peak_tilt"], rtol=1e-9)
    np.testing.assert_allclose(fast["peak_tau"], slow["peak_tau"], rtol=1e-9)
    np.testing.assert_array_equal(fast["last_out"], slow["last_out"])
    assert (fast["code"] == 0).any()


@pytest.mark.parametrize("name", ["tilt", "lag", "rotor"])
def test_a_chunk_on_an_identified_rig_is_simulate_of_each_runs_plant(name):
    plan = Plan(controllers=("paper",), criteria=(name,), runs_per_criterion=6, t_final=1.0, params=asdict(RIG))
    rec = R.run_chunk(plan.to_dict(), (0, 0, 0, 6))
    settings, z0, _ = R.chunk_runs(plan, Chunk(0, 0, 0, 6))
    for i, (s, z) in enumerate(zip(settings, z0)):
        plant = s.plant(RIG)
        assert plant.extended
        run = sipfbm.simulate(sipfbm.SIPFBM(plant), PAPER, z, plan.t_final, plan.dt, fall_limit=plan.tilt_limit)
        assert rec["code"][i] == _WORD[run.status] and rec["done"][i] == len(run.t) - 1
        np.testing.assert_allclose(rec["peak_tilt"][i], run.tilt.max(), rtol=1e-12)


def test_friction_and_rotors_change_the_runs():
    """When the tilt settles within 0.3 deg (the last sample outside) is the plant's: it moves with b or Jr."""
    plan = Plan(controllers=("paper",), criteria=("tilt",), runs_per_criterion=8, t_final=2.0,
                end_band=math.radians(0.3))
    nominal = R.run_chunk(plan.to_dict(), (0, 0, 0, 8))
    for rig in (sipfbm.Parameters(b_q1=0.1, b_q2=0.1), sipfbm.Parameters(Jr1=0.005, Jr2=0.005)):
        other = R.run_chunk(Plan(**{**plan.to_dict(), "params": asdict(rig)}).to_dict(), (0, 0, 0, 8))
        both = (other["code"] == 0) & (nominal["code"] == 0)
        assert both.sum() >= 2
        assert np.all(np.abs(other["last_out"][both] - nominal["last_out"][both]) >= 5), rig


@pytest.mark.parametrize("name", ["delay", "tilt", "knock"])
def test_table_1s_plant_never_runs_the_extended_kernels(name, monkeypatch):
    plan = Plan(controllers=("paper",), criteria=(name,), runs_per_criterion=8, t_final=1.0)
    before = R.run_chunk(plan.to_dict(), (0, 0, 0, 8))

    def refuse(*args, **kwargs):
        raise AssertionError("Table 1's plant ran an extended kernel")

    monkeypatch.setattr(_lanes, "_loop_ext", refuse)
    monkeypatch.setattr(_lockstep, "sweep_linear_ext", refuse)
    zeros = sipfbm.Parameters(b_q1=0.0, Fc_q2=0.0, Jr1=0.0, T_act=0.0)
    again = R.run_chunk(Plan(**{**plan.to_dict(), "params": asdict(zeros)}).to_dict(), (0, 0, 0, 8))
    for k in R.RECORDS:
        np.testing.assert_array_equal(again[k], before[k])


def test_a_plan_takes_an_identified_rig():
    plan = Plan(params=asdict(RIG))
    assert plan.parameters() == RIG and Plan.from_dict(plan.to_dict()) == plan
    with pytest.raises(sipfbm.core.errors.ParameterError, match="T_act"):
        Plan(params={**asdict(RIG), "T_act": -1.0})


def test_the_benchmark_command_scores_controllers_on_a_rig_file(tmp_path, capsys):
    path = tmp_path / "rig.toml"
    RIG.save_toml(path)
    args = ["benchmark", "paper", "--criteria", "friction,tilt", "--runs-per-criterion", "6", "--t-final", "1",
            "--params", str(path), "--json"]
    assert main(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert sipfbm.Parameters.from_dict(data["plan"]["params"]) == RIG
    assert data["runs"] == 12 and set(data["controllers"]["paper"]["criteria"]) == {"friction", "tilt"}
