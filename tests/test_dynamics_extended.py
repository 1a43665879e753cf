"""SIPFBM takes any rig: friction and rotor inertia in forward_dynamics, energy and M, the same model as the simulator's."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm import Parameters
from sipfbm.core import state as S
from sipfbm.engine import simloop as _simloop

RIG = Parameters(b_q1=0.05, b_phi=0.002, b_q2=0.04, Fc_q1=0.01, Fc_theta=0.001, Fc_q2=0.012, Jr1=4e-4, Jr2=3e-4)


def _states(rng, n):
    z = np.tile(S.PAPER_EQUILIBRIUM, (n, 1))
    z[:, [S.Q1, S.Q2]] += rng.uniform(-0.3, 0.3, (n, 2))
    z[:, [S.PHI, S.THETA]] = rng.uniform(-0.5, 0.5, (n, 2))
    z[:, S.VEL] = rng.uniform(-2.0, 2.0, (n, 4))
    return z


def _friction(params, rhod):
    return np.array([-getattr(params, "b_" + n) * r - getattr(params, "Fc_" + n) * math.tanh(r / params.v_s)
                     for n, r in zip(S.RHO_NAMES, rhod)])


def test_energy_changes_by_the_power_of_the_torques_and_of_the_friction(rng):
    # dE/dt along zdot = tau . (dq1, dq2) + f_friction . rhod; E includes the rotors' kinetic energy
    model = sipfbm.SIPFBM(RIG)
    h = 1e-6
    for z in _states(rng, 6):
        tau = rng.uniform(-0.5, 0.5, 2)
        zdot = model.forward_dynamics(z, tau)
        dE = (model.energy(z + h * zdot) - model.energy(z - h * zdot)) / (2 * h)
        rhod = model.full_coordinates(z)[S.N_RHO:]
        power = tau @ z[S.VEL][[S.Q1, S.Q2]] + _friction(RIG, rhod) @ rhod
        assert dE == pytest.approx(power, rel=1e-6, abs=1e-9)


def test_the_rotors_are_kinetic_energy_and_inertia_on_the_actuated_joints(rng):
    z = _states(rng, 1)[0]
    plain, rig = sipfbm.SIPFBM(), sipfbm.SIPFBM(RIG)
    dq = z[S.VEL][[S.Q1, S.Q2]]
    assert rig.energy(z) - plain.energy(z) == pytest.approx(0.5 * (4e-4 * dq[0] ** 2 + 3e-4 * dq[1] ** 2), rel=1e-10)
    dM = rig.full_matrices(z).M - plain.full_matrices(z).M
    np.testing.assert_allclose(dM, np.diag([4e-4, 0, 0, 0, 3e-4, 0]), rtol=0, atol=1e-17)  # the subtraction rounds
    Mbar = rig.reduced_matrices(z).Mbar
    np.testing.assert_allclose(Mbar, Mbar.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(Mbar).min() > 0


def test_forward_dynamics_is_the_simulators_extended_step_row_by_row_and_in_batches(rng):
    model = sipfbm.SIPFBM(RIG)
    z, tau = _states(rng, 7), rng.uniform(-1, 1, (7, 2))
    batch = model.forward_dynamics(z, tau)
    x = np.array(RIG.extensions())
    for row in range(7):
        out = np.empty(8)
        assert _simloop.forward_ext(z[row], tau[row], np.zeros(3), 0.0, RIG.as_array(), x, 1, out) == 0
        np.testing.assert_array_equal(model.forward_dynamics(z[row], tau[row]), out)
        np.testing.assert_array_equal(batch[row], out)
    # and friction matters: Table 1's model gives other accelerations
    assert np.abs(batch - sipfbm.SIPFBM().forward_dynamics(z, tau)).max() > 0.1


def test_an_extended_rig_that_cannot_assemble_raises_as_table_1s(rng):
    z = S.PAPER_EQUILIBRIUM.copy()
    z[S.Q1], z[S.Q2] = math.pi, 0.0  # the elbows more than 2 L apart
    with pytest.raises(sipfbm.UnreachableError):
        sipfbm.SIPFBM(RIG).forward_dynamics(z, np.zeros(2))
    with pytest.raises(sipfbm.StateError, match="non-finite"):
        sipfbm.SIPFBM(RIG).forward_dynamics(np.full(8, np.nan), np.zeros(2))
