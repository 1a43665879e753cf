"""The linearization of a rig with rotor inertia and viscous friction: A, B against finite differences of
the extended simulator's own dynamics (the generated extension terms, an independent derivation)."""

from __future__ import annotations

import numpy as np
import pytest

import sipfbm
from sipfbm.engine import simloop as _simloop
from sipfbm.core import state as S
from sipfbm.model.linearization import design_notes, linearize

RIG = sipfbm.Parameters().replace(Jr1=4e-4, Jr2=6e-4, b_q1=0.02, b_beta1=0.003, b_phi=2e-4, b_theta=3e-4,
                                  b_q2=0.015, b_beta2=0.004)


def _zdot(model, z, tau):
    out = np.empty(8)
    st = _simloop.forward_ext(np.ascontiguousarray(z, float), np.asarray(tau, float), np.zeros(3), 0.0,
                              model.parameter_array, np.array(model.params.extensions()), model.branch, out)
    assert st == 0
    return out


def _finite_differences(model, z_eq, h=1e-6):
    A = np.empty((8, 8))
    B = np.empty((8, 2))
    for j in range(8):
        e = np.zeros(8)
        e[j] = h
        A[:, j] = (_zdot(model, z_eq + e, [0, 0]) - _zdot(model, z_eq - e, [0, 0])) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        B[:, j] = (_zdot(model, z_eq, e) - _zdot(model, z_eq, -e)) / (2 * h)
    return A, B


@pytest.mark.parametrize("z_eq", [S.PAPER_EQUILIBRIUM, np.array([0.2, 0, 0, 1.4, 0, 0, 0, 0])])
def test_rotors_and_viscous_friction_enter_a_and_b_exactly(z_eq):
    model = sipfbm.SIPFBM(RIG)
    A, B = linearize(model, z_eq)
    A_fd, B_fd = _finite_differences(model, np.asarray(z_eq, float))
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-6 * np.abs(B).max())
    A0, B0 = linearize(sipfbm.SIPFBM(sipfbm.Parameters()), z_eq)
    assert np.abs(A[S.VEL, S.VEL]).max() > 1e-3  # the friction is there: damping in the velocity block
    assert np.abs(B - B0).max() > 1e-3 * np.abs(B0).max()  # and the rotors: less acceleration per N m
    assert np.all(A0[S.VEL, S.VEL] == 0.0)


def test_table_1_linearization_is_unchanged_and_has_no_notes():
    A, B = linearize(sipfbm.SIPFBM(sipfbm.Parameters()))
    A1, B1 = sipfbm.SIPFBM(sipfbm.Parameters()).linearize()
    assert np.array_equal(A, A1) and np.array_equal(B, B1)
    assert design_notes(sipfbm.Parameters()) == () and design_notes(RIG) == ()


def test_what_the_linearization_leaves_out_is_said():
    notes = design_notes(RIG.replace(Fc_q1=0.01, T_act=0.002))
    assert len(notes) == 2 and "Fc_q1" in notes[0] and "T_act = 0.002" in notes[1]


def test_gains_for_a_rig_with_coulomb_friction_say_what_the_design_leaves_out(tmp_path, capsys):
    from sipfbm.cli.commands import main

    rig = tmp_path / "rig.toml"
    rig.write_text("Fc_q1 = 0.01\nJr1 = 4e-4\n")
    assert main(["gains", "--params", str(rig)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("note: Coulomb friction (Fc_q1) is not in the linearization")
