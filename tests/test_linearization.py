"""Linearization (Sec. 4.2.1): the paper's closed form, and finite differences elsewhere."""

import math

import numpy as np
import pytest

from sipfbm import Parameters, StateError
from sipfbm.core import state as S
from sipfbm.model.dynamics import SIPFBM
from sipfbm.model.linearization import paper_closed_form


def _assert_matches_closed_form(A, B, Ap, Bp):
    for X, Xp in ((A, Ap), (B, Bp)):
        nz = Xp != 0
        np.testing.assert_allclose(X[nz], Xp[nz], rtol=1e-9, atol=0)
        assert np.abs(X[~nz]).max() <= 1e-12 * np.abs(Xp).max()


def test_paper_equilibrium_matches_closed_form():
    A, B = SIPFBM().linearize()
    _assert_matches_closed_form(A, B, *paper_closed_form())


def test_closed_form_holds_for_other_parameters():
    p = Parameters(m1=0.3, m2=0.1, m3=0.05, m4=0.2, lc2=0.08, I2=2e-4, I3=3e-4, lcp=0.3, mp=0.2, Ipx=0.004, Ipz=1e-4)
    A, B = SIPFBM(p).linearize()
    _assert_matches_closed_form(A, B, *paper_closed_form(p))


def central_difference_jacobians(model, z0, eps=1e-6):
    A = np.empty((8, 8))
    B = np.empty((8, 2))
    tau0 = np.zeros(2)
    for i in range(8):
        dz = np.zeros(8)
        dz[i] = eps
        A[:, i] = (model.forward_dynamics(z0 + dz, tau0) - model.forward_dynamics(z0 - dz, tau0)) / (2 * eps)
    for j in range(2):
        dt = np.zeros(2)
        dt[j] = eps
        B[:, j] = (model.forward_dynamics(z0, dt) - model.forward_dynamics(z0, -dt)) / (2 * eps)
    return A, B


@pytest.mark.parametrize("q1, q2", [(0.0, math.pi / 2), (0.3, 1.9), (-0.4, 1.2), (0.5, 2.3), (-0.2, 1.0)])
def test_linearization_equals_finite_differences_across_the_workspace(q1, q2):
    model = SIPFBM()
    z_eq = S.upright_state(q1, q2)
    A, B = model.linearize(z_eq)
    Afd, Bfd = central_difference_jacobians(model, z_eq)
    np.testing.assert_allclose(A, Afd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, Bfd, rtol=1e-6, atol=1e-6)


def test_away_from_the_square_the_channels_couple():
    """At the paper's point q1 drives only theta and q2 only phi; elsewhere they mix."""
    A, _ = SIPFBM().linearize(S.upright_state(0.3, 1.9))
    assert abs(A[S.DQ1, S.PHI]) > 1e-3


def test_tilted_state_is_not_an_equilibrium():
    z = S.PAPER_EQUILIBRIUM.copy()
    z[S.PHI] = 0.1
    with pytest.raises(StateError, match="upright"):
        SIPFBM().linearize(z)
