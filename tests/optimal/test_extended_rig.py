"""The CasADi model (plan, TVLQR, the NMPC) carries the rig's friction and rotor inertia; a lag is refused.

The extended CasADi functions are printed from the same SymPy source as the numeric model's
extension terms (``symbolic/extensions.py``); here they are checked against the numeric model,
finite differences and the closed loop, on a rig whose linearization is far from Table 1's.
"""

import math

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the CasADi model needs the [optimal] extra")

import sipfbm  # noqa: E402
from sipfbm import Parameters
from sipfbm.core import state as S  # noqa: E402
from sipfbm.cli.commands import main  # noqa: E402
from sipfbm.core.errors import ParameterError, SettingsError  # noqa: E402
from sipfbm.model import casadi_form as model  # noqa: E402

#: A rig with every term the CasADi model carries: viscous and Coulomb friction at all six coordinates, rotors.
FULL = Parameters(b_q1=0.05, b_beta1=0.002, b_phi=0.001, b_theta=0.0015, b_q2=0.04, b_beta2=0.003,
                  Fc_q1=0.01, Fc_beta1=0.002, Fc_phi=0.0005, Fc_theta=0.0007, Fc_q2=0.012, Fc_beta2=0.001,
                  Jr1=4e-4, Jr2=3e-4, v_s=0.08)
#: The rig of the lab's identified model, with the terms a linearization at rest sees exactly.
RIG = Parameters(b_q1=0.05, b_q2=0.05, Jr1=4e-4, Jr2=4e-4)


def _states(rng, n):
    z = np.tile(S.PAPER_EQUILIBRIUM, (n, 1))
    z[:, [S.Q1, S.Q2]] += rng.uniform(-0.3, 0.3, (n, 2))
    z[:, [S.PHI, S.THETA]] = rng.uniform(-0.6, 0.6, (n, 2))
    z[:, S.VEL] = rng.uniform(-3.0, 3.0, (n, 4))
    return z


def test_the_extended_casadi_model_equals_the_numeric_model_to_1e_12(rng):
    p = model.parameter_vector(FULL)
    assert p.shape == (model.N_EXTENDED,)
    z, tau = _states(rng, 200), rng.uniform(-1.0, 1.0, (200, 2))
    numeric = sipfbm.SIPFBM(FULL).forward_dynamics(z, tau)
    cas = np.array(model.model_for(p).f.map(200)(z.T, tau.T, p)).T
    np.testing.assert_allclose(cas, numeric, rtol=1e-12, atol=1e-12)
    # and the terms matter: Table 1's accelerations are far away
    assert np.abs(numeric - sipfbm.SIPFBM().forward_dynamics(z, tau)).max() > 1.0


def test_table_1_keeps_its_own_functions_and_values(rng):
    p = model.parameter_vector(Parameters())
    assert np.array_equal(p, Parameters().as_array()) and model.model_for(p).n_p == model.N_TABLE
    # the extended functions with every extension zero compute Table 1's numbers
    z, tau = _states(rng, 50), rng.uniform(-1.0, 1.0, (50, 2))
    zero = np.concatenate([p, Parameters().extensions()])
    ext = np.array(model.casadi_model(1, extended=True).f.map(50)(z.T, tau.T, zero)).T
    table = np.array(model.casadi_model(1).f.map(50)(z.T, tau.T, p)).T
    np.testing.assert_allclose(ext, table, rtol=1e-14, atol=1e-13)


def test_ad_jacobians_of_the_extended_model_match_finite_differences_of_the_numeric_one(rng):
    numeric = sipfbm.SIPFBM(FULL)
    p = model.parameter_vector(FULL)
    jac = model.model_for(p).jacobians
    eps = 1e-6
    for z in _states(rng, 4):
        tau = rng.uniform(-0.5, 0.5, 2)
        A, B = (np.array(m) for m in jac(z, tau, p))
        cols = [(numeric.forward_dynamics(z + eps * e, tau) - numeric.forward_dynamics(z - eps * e, tau)) / (2 * eps)
                for e in np.eye(8)]
        np.testing.assert_allclose(A, np.column_stack(cols), rtol=1e-5, atol=1e-5)
        cols = [(numeric.forward_dynamics(z, tau + eps * e) - numeric.forward_dynamics(z, tau - eps * e)) / (2 * eps)
                for e in np.eye(2)]
        np.testing.assert_allclose(B, np.column_stack(cols), rtol=1e-6, atol=1e-6)


def test_the_linearization_at_rest_equals_the_numeric_models():
    # viscous friction and rotors are linear at rest: the numeric linearization (its own formulation)
    # and CasADi's AD through the generated terms must agree
    A_num, B_num = sipfbm.SIPFBM(RIG).linearize()
    A_cas, B_cas = model.linearize(S.PAPER_EQUILIBRIUM, np.zeros(2), RIG)
    np.testing.assert_allclose(A_cas, A_num, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(B_cas, B_num, rtol=1e-9, atol=1e-9)
    assert np.abs(A_cas - model.linearize(S.PAPER_EQUILIBRIUM, np.zeros(2))[0]).max() > 1.0


def test_the_extended_energy_changes_by_the_power_of_torques_and_friction(rng):
    # dE/dt along f = tau . qd_actuated + f_friction . rhod (rotors store energy, friction takes it)
    p = model.parameter_vector(FULL)
    cm = model.model_for(p)
    ca = pytest.importorskip("casadi")
    zs = ca.SX.sym("z", 8)
    grad = ca.Function("g", [zs], [ca.gradient(cm.energy(zs, p), zs)])
    numeric = sipfbm.SIPFBM(FULL)
    for z in _states(rng, 5):
        tau = rng.uniform(-0.5, 0.5, 2)
        zdot = np.array(cm.f(z, tau, p)).ravel()
        rhod = numeric.full_coordinates(z)[S.N_RHO:]
        friction = np.array([-getattr(FULL, "b_" + n) * r - getattr(FULL, "Fc_" + n) * math.tanh(r / FULL.v_s)
                             for n, r in zip(S.RHO_NAMES, rhod)])
        power = tau[0] * z[S.VEL][S.Q1] + tau[1] * z[S.VEL][S.Q2] + friction @ rhod
        assert float(np.array(grad(z)).ravel() @ zdot) == pytest.approx(power, rel=1e-9, abs=1e-12)
        # and the numeric model's energy is the CasADi model's (rotors included)
        assert numeric.energy(z) == pytest.approx(float(cm.energy(z, p)), rel=1e-12, abs=1e-14)


def test_an_actuator_lag_is_refused_by_name():
    lagged = RIG.replace(T_act=0.01)
    for call in (lambda: model.parameter_vector(lagged),
                 lambda: __import__("sipfbm.optimal.nmpc", fromlist=["x"]).NMPCController(lagged)):
        with pytest.raises(ParameterError, match="'T_act' = 0.01 s: plan, TVLQR and the NMPC") as info:
            call()
        assert info.value.names == ("T_act",)


def test_parameters_of_inverts_parameter_vector():
    for rig in (Parameters(), FULL, RIG):
        assert model.parameters_of(model.parameter_vector(rig)) == (rig if rig.extended else Parameters())
    with pytest.raises(SettingsError, match="18 or 34 entries, got 5"):
        model.parameters_of(np.ones(5))


def test_the_nmpc_designed_on_the_rig_balances_it():
    from sipfbm.optimal.nmpc import NMPCController, NMPCOptions

    ctrl = NMPCController(RIG, NMPCOptions(horizon=20))
    # its terminal gain is the rig's discrete LQR, not Table 1's
    assert np.abs(ctrl.K - NMPCController(Parameters(), NMPCOptions(horizon=20)).K).max() > 1e-3
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI] = math.radians(4)
    traj = sipfbm.simulate(sipfbm.SIPFBM(RIG), ctrl, z0, t_final=2.0, dt=0.01)
    assert traj.status == "completed", traj.status
    assert abs(traj.z[-1, S.PHI]) < math.radians(0.2) and ctrl.stats.failed == 0


def test_plan_then_simulate_on_an_identified_rig(tmp_path, capsys):
    # the lab's chain: a rig file (what identify writes) -> plan -> simulate --plan, with the same rig
    rig = tmp_path / "rig.toml"
    RIG.save_toml(rig)
    plan = tmp_path / "p.npz"
    assert main(["plan", "127,127", "147,127", "-o", str(plan), "--params", str(rig)]) == 0
    from sipfbm.optimal.plan import Plan

    assert model.parameters_of(Plan.load(plan).params) == RIG
    out = tmp_path / "run"
    assert main(["simulate", "--plan", str(plan), "--params", str(rig), "--out", str(out), "--no-figures"]) == 0
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["plan"]["reached_goal"], summary["plan"]
    # the same plan on Table 1's rig is refused, naming the first field that differs
    capsys.readouterr()
    assert main(["simulate", "--plan", str(plan), "--out", str(tmp_path / "t1"), "--no-figures"]) == 2
    assert "b_q1" in capsys.readouterr().err
