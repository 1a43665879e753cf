"""LQR design (Sec. 4.2.2), checked against an independent Riccati solution."""

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from sipfbm.control import PAPER_G, PAPER_K, PAPER_Q, dlqr, gain_comparison, lqr, zoh
from sipfbm.model.dynamics import SIPFBM

A, B = SIPFBM().linearize()


def hamiltonian_riccati(A, B, Q, G):
    """P from the stable invariant subspace of the Hamiltonian matrix (ordered real Schur form)."""
    n = A.shape[0]
    H = np.block([[A, -B @ np.linalg.solve(G, B.T)], [-Q, -A.T]])
    T, Z, sdim = scipy.linalg.schur(H, output="real", sort="lhp")
    assert sdim == n
    U11, U21 = Z[:n, :n], Z[n:, :n]
    return U21 @ np.linalg.inv(U11)


def test_continuous_gain_equals_independent_solution():
    design = lqr(A, B)
    P = hamiltonian_riccati(A, B, PAPER_Q, PAPER_G)
    np.testing.assert_allclose(design.P, P, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(design.K, np.linalg.solve(PAPER_G, B.T @ P), rtol=1e-7, atol=1e-10)


def test_riccati_residual_and_stability():
    d = lqr(A, B)
    P = d.P
    res = A.T @ P + P @ A - P @ B @ np.linalg.solve(PAPER_G, B.T @ P) + PAPER_Q
    assert np.abs(res).max() < 1e-9 * np.abs(P).max()
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(d.poles.real < 0)


def test_position_gains_that_do_not_depend_on_the_model():
    """For this decoupled structure k11 = k24 = -sqrt(q11/g11) (the printed -0.6236)."""
    K = lqr(A, B).K
    assert K[0, 0] == pytest.approx(-np.sqrt(7 / 18), rel=1e-9)
    assert K[1, 3] == pytest.approx(-np.sqrt(7 / 18), rel=1e-9)
    assert PAPER_K[0, 0] == pytest.approx(K[0, 0], abs=5e-5)


def test_gain_structure_matches_the_paper():
    """Zero where the paper prints zero, same signs elsewhere."""
    K = lqr(A, B).K
    assert np.all(np.abs(K[PAPER_K == 0]) < 1e-9)
    assert np.all(np.sign(K[PAPER_K != 0]) == np.sign(PAPER_K[PAPER_K != 0]))


def test_paper_gains_stabilize_the_linear_model():
    poles = np.linalg.eigvals(A - B @ PAPER_K)
    assert np.all(poles.real < 0)


def test_zoh_matches_scipy_signal():
    dt = 1e-3
    Ad, Bd = zoh(A, B, dt)
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((A, B, np.eye(8), np.zeros((8, 2))), dt, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, Bd2, rtol=1e-12, atol=1e-14)


def test_discrete_design_is_stable_and_tends_to_continuous():
    d = dlqr(A, B, 1e-3)
    assert np.all(np.abs(d.poles) < 1)
    Ad, Bd = d.A, d.B
    P = d.P
    res = Ad.T @ P @ Ad - P - Ad.T @ P @ Bd @ np.linalg.solve(PAPER_G + Bd.T @ P @ Bd, Bd.T @ P @ Ad) + PAPER_Q
    assert np.abs(res).max() < 1e-8 * np.abs(P).max()
    K = lqr(A, B).K
    err = [np.abs(dlqr(A, B, dt).K - K).max() for dt in (1e-3, 1e-4, 1e-5)]
    # first-order convergence in dt: each decade of dt gains a decade of accuracy
    assert 0.08 < err[1] / err[0] < 0.12 and 0.08 < err[2] / err[1] < 0.12
    assert err[2] < 2e-4 * np.abs(K).max()


def test_gain_comparison_lists_the_eight_printed_gains():
    rows = gain_comparison(PAPER_K)
    assert [r["gain"] for r in rows] == ["k11", "k13", "k15", "k17", "k22", "k24", "k26", "k28"]
    assert all(r["rel_diff"] == 0 for r in rows)


def test_bad_sampling_period():
    with pytest.raises(ValueError, match="dt"):
        dlqr(A, B, 0.0)
