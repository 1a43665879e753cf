"""LQR design (Sec. 4.2.2) and the paper's printed gains.

The paper's control law is ``tau = -K z`` with the state measured from the
equilibrium; here it is written ``tau = -K (z - z_eq)``.

.. math::

    J = \\int_0^\\infty \\left( \\tilde z^T Q \\tilde z + \\tau^T G \\tau \\right) dt,
    \\qquad K = G^{-1} B^T P,
    \\qquad A^T P + P A - P B G^{-1} B^T P + Q = 0 .
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError

#: The paper's state weight Q = diag(7, 6, 6, 7, 1e-4, 1e-4, 1e-4, 1e-4) (Sec. 4.3.1).
PAPER_Q = np.diag([7.0, 6.0, 6.0, 7.0, 1e-4, 1e-4, 1e-4, 1e-4])
#: The paper's input weight G = diag(18, 18), 1/(N m)^2.
PAPER_G = np.diag([18.0, 18.0])
#: The paper's printed gains (Sec. 4.3.1), shape (2, 8): k11 k13 k15 k17 / k22 k24 k26 k28.
PAPER_K = np.array(
    [
        [-0.6236, 0.0, -4.9548, 0.0, -0.2669, 0.0, -0.6912, 0.0],
        [0.0, 4.7337, 0.0, -0.6236, 0.0, 0.6591, 0.0, -0.2618],
    ]
)
for _a in (PAPER_Q, PAPER_G, PAPER_K):
    _a.setflags(write=False)


@dataclass(frozen=True)
class LQRDesign:
    """Result of an LQR design.

    Attributes
    ----------
    K : numpy.ndarray, shape (2, 8)
        Gain of ``tau = -K (z - z_eq)``.
    P : numpy.ndarray, shape (8, 8)
        Solution of the Riccati equation.
    poles : numpy.ndarray, shape (8,), complex
        Closed-loop eigenvalues (of A - B K; of Ad - Bd K for a discrete design).
    A, B : numpy.ndarray
        The (continuous or ZOH-discretized) model the design used.
    Q, G : numpy.ndarray
        The weights.
    z_eq : numpy.ndarray, shape (8,)
        Operating point.
    dt : float or None
        Sampling period, s, for a discrete design; None for continuous.
    """

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    G: np.ndarray
    z_eq: np.ndarray
    dt: float | None = None


def _matrix(value, name: str, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a finite real matrix of ``shape``, else a SettingsError naming ``name``."""
    try:
        if np.iscomplexobj(value):
            raise TypeError("complex")
        M = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        M = None
    if M is None or M.shape != shape or not np.all(np.isfinite(M)):
        got = "a complex or non-numeric array" if M is None else f"shape {M.shape}" if M.shape != shape \
            else "non-finite entries"
        raise SettingsError(f"{name} must be {shape}, a finite real matrix; got {got}", (name,))
    return M


def _model(A, B) -> tuple[np.ndarray, np.ndarray]:
    return _matrix(A, "A", (S.N_STATE, S.N_STATE)), _matrix(B, "B", (S.N_STATE, S.N_INPUT))


def _weights(Q, G):
    Q = _matrix(PAPER_Q if Q is None else Q, "Q", (S.N_STATE, S.N_STATE))
    G = _matrix(PAPER_G if G is None else G, "G", (S.N_INPUT, S.N_INPUT))
    return Q, G


def _riccati(solve, A, B, Q, G, kind: str) -> np.ndarray:
    """``solve(A, B, Q, G)`` for P, with a failure (no stabilizing solution) as a SettingsError."""
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            P = solve(A, B, Q, G)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SettingsError(f"the {kind} Riccati equation has no stabilizing solution for these A, B, Q, G "
                            f"({exc}); is the model stabilizable, Q >= 0 and G > 0?") from None
    if not np.all(np.isfinite(P)):
        raise SettingsError(f"the {kind} Riccati solution is not finite for these A, B, Q, G")
    return P


def lqr(A, B, Q=None, G=None, *, z_eq=None) -> LQRDesign:
    """Continuous-time LQR by SciPy's ``solve_continuous_are``.

    Parameters
    ----------
    A : array_like, shape (8, 8)
    B : array_like, shape (8, 2)
    Q : array_like, shape (8, 8), optional
        State weight; default :data:`PAPER_Q`.
    G : array_like, shape (2, 2), optional
        Input weight; default :data:`PAPER_G`.
    z_eq : array_like, shape (8,), optional
        Operating point recorded in the result (default the paper's).

    Returns
    -------
    LQRDesign
    """
    A, B = _model(A, B)
    Q, G = _weights(Q, G)
    import scipy.linalg  # here, not at import: `import sipfbm` stays light

    P = _riccati(scipy.linalg.solve_continuous_are, A, B, Q, G, "continuous")
    K = np.linalg.solve(G, B.T @ P)
    poles = np.linalg.eigvals(A - B @ K)
    z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else np.asarray(z_eq, float)
    return LQRDesign(K, P, poles, A, B, Q, G, z_eq, None)


def zoh(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization: ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B``.

    Computed with the matrix exponential of the augmented matrix ``[[A, B], [0, 0]] dt``.

    Parameters
    ----------
    A : array_like, shape (8, 8)
        Continuous state matrix, 1/s.
    B : array_like, shape (8, 2)
        Continuous input matrix.
    dt : float
        Sampling period, s.

    Returns
    -------
    Ad : numpy.ndarray, shape (8, 8)
    Bd : numpy.ndarray, shape (8, 2)

    Raises
    ------
    SettingsError
        ``dt`` not a positive number, or so long that ``e^{A dt}`` overflows.
    """
    if not (is_real(dt) and dt > 0):
        raise SettingsError(f"sampling period dt must be a positive number of seconds, got {dt!r}", ("dt",))
    dt = float(dt)
    A, B = _model(A, B)
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        import scipy.linalg

        E = scipy.linalg.expm(aug * dt)
    if not np.all(np.isfinite(E)):
        raise SettingsError(f"e^(A dt) overflows at dt = {dt!r} s: the sampling period is far too long "
                            "for this unstable model")
    return E[:n, :n], E[:n, n:]


def dlqr(A, B, dt: float = 1e-3, Q=None, G=None, *, z_eq=None) -> LQRDesign:
    """Discrete-time LQR on the ZOH model at sampling period ``dt`` (SciPy's ``solve_discrete_are``).

    ``A``, ``B`` are the continuous model, ``dt`` the period in s, ``Q``, ``G``
    the weights (default the paper's) and ``z_eq`` the operating point recorded
    in the result. The per-sample cost is ``sum_k z_k^T Q z_k + tau_k^T G tau_k`` with the same
    Q and G as the continuous design (only their ratio matters for K, so
    K_d -> K as dt -> 0).

    Parameters
    ----------
    A : array_like, shape (8, 8)
        Continuous state matrix, 1/s.
    B : array_like, shape (8, 2)
        Continuous input matrix.
    dt : float
        Sampling period, s.
    Q : array_like, shape (8, 8), optional
        State weight; default :data:`PAPER_Q`.
    G : array_like, shape (2, 2), optional
        Input weight; default :data:`PAPER_G`.
    z_eq : array_like, shape (8,), optional
        Operating point recorded in the result (default the paper's).

    Returns
    -------
    LQRDesign
        With ``A``, ``B`` the discretized model, ``dt`` set, and ``poles`` the
        eigenvalues of ``Ad - Bd K`` (inside the unit circle when stable).
    """
    Ad, Bd = zoh(A, B, dt)
    Q, G = _weights(Q, G)
    import scipy.linalg

    P = _riccati(scipy.linalg.solve_discrete_are, Ad, Bd, Q, G, f"discrete (dt = {dt!r} s)")
    K = np.linalg.solve(G + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    poles = np.linalg.eigvals(Ad - Bd @ K)
    z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else np.asarray(z_eq, float)
    return LQRDesign(K, P, poles, Ad, Bd, Q, G, z_eq, float(dt))


def gain_comparison(K) -> list[dict]:
    """Each nonzero printed gain of the paper beside ``K``, with the relative difference.

    Parameters
    ----------
    K : array_like, shape (2, 8)
        A gain matrix, N m per unit of the state (:mod:`sipfbm.core.state`).

    Returns
    -------
    list of dict
        ``{"gain": "k13", "paper": ..., "computed": ..., "rel_diff": (computed - paper)/|paper|}``.
    """
    K = np.asarray(K, float)
    rows = []
    for i in range(S.N_INPUT):
        for j in range(S.N_STATE):
            if PAPER_K[i, j] != 0.0:
                paper, mine = float(PAPER_K[i, j]), float(K[i, j])
                rows.append({"gain": f"k{i + 1}{j + 1}", "paper": paper, "computed": mine,
                             "rel_diff": (mine - paper) / abs(paper)})
    return rows
