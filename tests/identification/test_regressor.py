"""The regressor against the simulator's own dynamics, and the base parameters' structure."""

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.identification.regressor import _random_states
from sipfbm.core.params import PARAM_NAMES, Parameters


def _states(params, n, seed):
    return _random_states(params, n, np.random.default_rng(seed))


@pytest.mark.parametrize("scale", [1.0, 1.25])
def test_regressor_times_theta_is_the_inverse_dynamics(scale):
    # tau from the numeric model's forward dynamics, solved backwards: Y(q, qd, qdd) theta = [tau1, 0, 0, tau2]
    P0 = Parameters()
    P = P0.replace(I1=P0.I1 * scale, I4=P0.I4 * scale, mp=P0.mp * scale)
    model = sipfbm.SIPFBM(P)
    q, qd, _ = _states(P, 40, 3)
    tau = np.random.default_rng(4).normal(size=(40, 2)) * 0.3
    qdd = model.forward_dynamics(np.column_stack([q, qd]), tau)[:, 4:]
    lhs = idn.regressor(q, qd, qdd, P) @ idn.standard_parameters(P)
    rhs = np.column_stack([tau[:, 0], np.zeros(40), np.zeros(40), tau[:, 1]])
    assert np.abs(lhs - rhs).max() < 1e-10


def test_energies_in_theta_equal_the_models():
    import sympy as sp

    from sipfbm.symbolic import model as mdl
    from sipfbm.symbolic import regressor as rg

    P = Parameters(I1=0.002, mp=0.11, lcp=0.14)
    rng = np.random.default_rng(0)
    th = dict(zip(idn.standard_names(), idn.standard_parameters(P, Jr1=1e-4, Jr2=2e-4)))
    point = {s: v for s, v in zip(mdl.rho, rng.uniform(-1, 1, 6))}
    point.update({s: v for s, v in zip(mdl.rhod, rng.uniform(-1, 1, 6))})
    phys = {mdl.P[n]: getattr(P, n) for n in PARAM_NAMES}
    K_model = float(mdl.kinetic_energy().subs(phys).subs(point)) + 0.5 * 1e-4 * float(point[mdl.dq1]) ** 2 \
        + 0.5 * 2e-4 * float(point[mdl.dq2]) ** 2
    K_theta = float(rg.kinetic_energy_theta().subs({rg.TH[k]: v for k, v in th.items()}).subs(phys).subs(point))
    U_model = float(mdl.potential_energy().subs(phys).subs(point))
    U_theta = float(rg.potential_energy_theta().subs({rg.TH[k]: v for k, v in th.items()}).subs(phys).subs(point))
    assert K_theta == pytest.approx(K_model, rel=1e-12)
    assert U_theta == pytest.approx(U_model, rel=1e-12, abs=1e-15)
    assert sp.Symbol("eps", positive=True) in rg.friction_force().free_symbols


def test_generated_module_is_current():
    from sipfbm.symbolic import regressor as rg

    ok, message = rg.check()
    assert ok, message


def test_a_hand_edit_of_the_generated_module_is_found(tmp_path):
    from sipfbm.symbolic import regressor as rg

    copy = tmp_path / "_regressor_generated.py"
    copy.write_text(rg.GENERATED_PATH.read_text().replace("out[:, 0, 0] =", "out[:, 0, 0] = 1.0 +", 1))
    ok, message = rg.check(copy)
    assert not ok and "edited by hand" in message


def test_base_parameters_group_rotors_and_point_masses():
    P = Parameters()
    b = idn.base_parameters(P)
    names = idn.standard_names()
    row = b.K[b.names.index("zz1")]
    L2 = P.L ** 2
    assert row[names.index("Jr1")] == pytest.approx(1.0)   # a rotor at q1 is indistinguishable from link 1
    assert row[names.index("m2")] == pytest.approx(L2)     # link 2's mass moves on a circle of radius L
    assert row[names.index("mp")] == pytest.approx(L2)     # the pendulum's mass sits at link 2's tip
    assert len(b.names) == 8 + 12                          # 8 inertial combinations and 12 friction terms
    assert "zz3" not in b.names                            # the closed chain removes one more column
    assert b.physical_alone() == ("Ipz",)
    # theta and theta + a null-space direction give the same torques: the grouping is real
    q, qd, qdd = _states(P, 30, 9)
    Y = idn.regressor(q, qd, qdd, P).reshape(-1, len(names))
    th = idn.standard_parameters(P)
    th2 = th.copy()
    th2[names.index("Jr1")] += 1e-3
    th2[names.index("zz1")] -= 1e-3
    assert np.abs(Y @ th2 - Y @ th).max() < 1e-12
    assert np.allclose(b.K @ th2, b.K @ th, rtol=0, atol=1e-15)


def test_regressor_with_rotors_and_friction_is_the_extended_simulators_inverse_dynamics():
    # The regressor's friction and rotor columns (sipfbm.symbolic.regressor) against the simulator's
    # extensions (sipfbm.symbolic.extensions, compiled): two derivations of the same terms.
    from sipfbm.engine import simloop as _simloop

    P = Parameters(Jr1=4e-4, Jr2=3e-4, b_q1=3e-3, b_beta1=4e-4, b_phi=2e-4, b_theta=2.5e-4, b_q2=3.5e-3,
                   b_beta2=5e-4, Fc_q1=5e-3, Fc_beta1=1e-3, Fc_phi=5e-4, Fc_theta=6e-4, Fc_q2=4e-3,
                   Fc_beta2=1.5e-3, v_s=0.08)
    q, qd, _ = _states(P, 40, 5)
    tau = np.random.default_rng(6).normal(size=(40, 2)) * 0.3
    out, qdd = np.empty(8), np.empty((40, 4))
    for i in range(40):
        assert _simloop.forward_ext(np.r_[q[i], qd[i]], tau[i], np.zeros(3), 0.0, P.as_array(),
                                    np.array(P.extensions()), 1, out) == 0
        qdd[i] = out[4:]
    lhs = idn.regressor(q, qd, qdd, P, eps=P.v_s) @ idn.standard_parameters(P)
    rhs = np.column_stack([tau[:, 0], np.zeros(40), np.zeros(40), tau[:, 1]])
    assert np.abs(lhs - rhs).max() < 1e-10
    # and the extensions matter: Table 1's theta misses by far more
    lhs0 = idn.regressor(q, qd, qdd, P, eps=P.v_s) @ idn.standard_parameters(Parameters())
    assert np.abs(lhs0 - rhs).max() > 1e-4
