"""Each criterion changes what it says it changes, and the compiled LQR path runs what the Python path runs."""

import math
from dataclasses import asdict, fields

import numpy as np
import pytest

import sipfbm
from sipfbm.benchmark import CRITERIA, Plan, Setting
from sipfbm.benchmark import runs as R
from sipfbm.benchmark.plan import Chunk
from tests.benchmark.helpers import PythonLQR

#: The Setting fields each criterion may change (and must change in every condition).
CHANGES = {"mismatch": {"scale"}, "encoder": {"counts_per_rev", "velocity"}, "noise": {"noise_std", "velocity"},
           "torque": {"torque_noise"}, "lag": {"rig"}, "delay": {"delay"}, "knock": {"knock"}, "tilt": {"tilt"},
           "friction": {"rig"}, "rotor": {"rig"}}
#: The plant parameters each criterion that sets some sets (to the condition's value).
RIG = {"lag": ("T_act",), "friction": ("b_q1", "b_q2"), "rotor": ("Jr1", "Jr2")}


def test_every_criterion_is_listed():
    assert set(CRITERIA) == set(CHANGES)


@pytest.mark.parametrize("name", sorted(CHANGES))
def test_each_condition_changes_only_its_own_fields(name):
    base = asdict(Setting())
    crit = CRITERIA[name]
    seen = set()
    for c in crit.conditions:
        s = asdict(crit.setting(c))
        changed = {k for k in base if s[k] != base[k]}
        assert changed and changed <= CHANGES[name], (c, changed)
        seen.add(repr(s))
    assert len(seen) == len(crit.conditions)  # every condition is a different setting


def test_mismatch_scales_exactly_one_plant_parameter():
    p = sipfbm.Parameters()
    for c in CRITERIA["mismatch"].conditions:
        plant = CRITERIA["mismatch"].setting(c).plant(p)
        diff = {f.name for f in fields(p) if getattr(plant, f.name) != getattr(p, f.name)}
        assert diff == {c[0]} and getattr(plant, c[0]) == pytest.approx(getattr(p, c[0]) * c[1], rel=1e-15)


def test_knock_gives_its_impulse_in_its_direction():
    s = CRITERIA["knock"].setting((0.02, 90.0))
    (k,) = R.knocks_of(s)
    np.testing.assert_allclose(k.impulse(), [0.0, 0.02, 0.0], atol=1e-15)


def test_runs_are_the_same_for_every_controller_and_spread_over_the_conditions():
    plan = Plan(controllers=("lqr", "dlqr"), criteria=("lag",), runs_per_criterion=12)
    s0, z0, seeds0 = R.chunk_runs(plan, Chunk(0, 0, 0, 12))
    s1, z1, seeds1 = R.chunk_runs(plan, Chunk(1, 0, 0, 12))
    assert s0 == s1 and np.array_equal(z0, z1) and np.array_equal(seeds0, seeds1)
    assert [s.plant(plan.parameters()).T_act for s in s0] == [c for c in CRITERIA["lag"].conditions for _ in range(2)]
    tilt = np.abs(z0[:, [1, 2]])
    assert tilt.max() <= math.radians(1.0) and tilt.max() > math.radians(0.5)


def _both_paths(name, runs, t_final):
    """Records of the compiled path (LQRController) and the Python path (the same K, called from Python)."""
    plan = Plan(controllers=("paper",), criteria=(name,), runs_per_criterion=runs, t_final=t_final)
    settings, z0, seeds = R.chunk_runs(plan, Chunk(0, 0, 0, runs))
    p = plan.parameters()
    fast, slow = {}, {}
    for key, ctrl, group in (("fast", sipfbm.LQRController(sipfbm.PAPER_K), R._linear_group),
                             ("slow", PythonLQR(sipfbm.PAPER_K), R._python_group)):
        out = fast if key == "fast" else slow
        for i, s in enumerate(settings):
            rec = group(plan, s.plant(p), ctrl, [s], z0[i:i + 1], seeds[i:i + 1])
            for k, v in rec.items():
                out.setdefault(k, []).append(v[0])
    return {k: np.array(v) for k, v in fast.items()}, {k: np.array(v) for k, v in slow.items()}


@pytest.mark.parametrize("name, runs", [("encoder", 6), ("noise", 6), ("torque", 5), ("lag", 6), ("delay", 6),
                                        ("knock", 8), ("mismatch", 6), ("tilt", 8), ("friction", 5),
                                        ("rotor", 6)])
def test_compiled_path_equals_the_python_path(name, runs):
    """Completed runs agree to round-off. A run that blows up ends in both paths within a sample, but
    which failure is seen first in the last, violent step (a singular five-bar inside an RK4 stage, or
    near-singular after it) depends on the kernel's order of checks (the two kernels differ there)."""
    fast, slow = _both_paths(name, runs, 1.5)
    plan = Plan(criteria=(name,))
    np.testing.assert_array_equal(R.success(plan, fast), R.success(plan, slow))
    ok = (fast["code"] == 0) | (slow["code"] == 0)
    np.testing.assert_array_equal(fast["code"][ok], slow["code"][ok])
    np.testing.assert_array_equal(fast["done"][ok], slow["done"][ok])
    assert np.all(np.abs(fast["done"] - slow["done"]) <= 1)
    np.testing.assert_allclose(fast["peak_tilt"][ok], slow["peak_tilt"][ok], rtol=1e-6)
    np.testing.assert_allclose(fast["peak_tau"][ok], slow["peak_tau"][ok], rtol=1e-6)
    np.testing.assert_array_equal(fast["last_out"][ok], slow["last_out"][ok])
    assert ok.any()


def test_the_lag_criterion_slows_the_torque_reaching_the_plant():
    """The lag criterion's plant has the actuator lag T_act: the applied torque trails the command."""
    plan = Plan(controllers=("paper",), criteria=("lag",), runs_per_criterion=6, t_final=0.3)
    settings, z0, seeds = R.chunk_runs(plan, Chunk(0, 0, 0, 6))
    plant = settings[-1].plant(plan.parameters())
    slow = R._python_group(plan, plant, PythonLQR(sipfbm.PAPER_K), settings[-1:], z0[-1:], seeds[-1:])
    ideal = R._python_group(plan, plan.parameters(), PythonLQR(sipfbm.PAPER_K), [Setting()], z0[-1:], seeds[-1:])
    assert plant.T_act == 0.2 and plant.extensions_set() == ("T_act",)
    assert slow["peak_tilt"][0] > ideal["peak_tilt"][0]  # a slow actuator lets the tilt grow further


@pytest.mark.parametrize("name", sorted(RIG))
def test_the_plant_criteria_set_their_parameters_on_the_nominal_rig(name):
    """lag, friction, rotor: each condition's plant is the nominal rig with those fields at its level."""
    nominal = sipfbm.Parameters(b_phi=0.001, T_act=0.003)  # an identified rig: its other extensions are kept
    for c in CRITERIA[name].conditions:
        plant = CRITERIA[name].setting(c).plant(nominal)
        diff = {f.name for f in fields(nominal) if getattr(plant, f.name) != getattr(nominal, f.name)}
        assert diff == set(RIG[name]) and all(getattr(plant, f) == c for f in RIG[name])
        assert plant.b_phi == 0.001 and (name == "lag" or plant.T_act == 0.003)


def test_the_default_criteria_are_the_benchmarks_eight():
    from sipfbm.benchmark.criteria import DEFAULT_CRITERIA

    assert Plan().criteria == DEFAULT_CRITERIA == tuple(c for c in CRITERIA if c not in ("friction", "rotor"))
