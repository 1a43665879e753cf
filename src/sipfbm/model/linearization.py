"""Linearization of the reduced model at upright equilibria (Sec. 4.2.1).

At an upright equilibrium (phi = theta = 0, all rates zero, any base position
inside the workspace) the gravity vector vanishes, tau_e = 0, and the velocity
terms are quadratic in qd, so the exact linearization of (13) is

.. math::

    A = \\begin{bmatrix} 0 & I \\\\ -\\bar M^{-1} R^T \\frac{\\partial g}{\\partial \\rho} R & 0 \\end{bmatrix},
    \\qquad
    B = \\begin{bmatrix} 0 \\\\ \\bar M^{-1} B_u \\end{bmatrix},

with :math:`\\bar M = R^T M R` and :math:`B_u` the selection of q1, q2. This uses
the generated kernels directly in plain Python (no JIT), so it is cheap to call
once. The paper's closed form (h1..h4) is kept here as a reference.
"""

from __future__ import annotations

import numpy as np

from sipfbm.model import numeric_generated as gen
from sipfbm.core import state as S
from sipfbm.model.evaluate import evaluate
from sipfbm.core.errors import StateError
from sipfbm.model.kinematics import passive_angles
from sipfbm.core.params import Parameters


def _check_upright_equilibrium(z_eq: np.ndarray) -> None:
    if z_eq.shape != (S.N_STATE,):
        raise StateError(f"z_eq must have shape (8,), got {z_eq.shape}")
    if not np.all(np.isfinite(z_eq)):
        raise StateError(f"z_eq has non-finite entries: {z_eq}")
    off = np.abs(np.r_[z_eq[S.PHI], z_eq[S.THETA], z_eq[S.VEL]])
    if np.any(off > 1e-12):
        raise StateError(
            "linearize() is exact at upright equilibria only (phi = theta = 0, zero rates); "
            f"got z_eq = {np.array2string(z_eq, precision=6, separator=', ', max_line_width=10**6)}"
        )


def linearize(model, z_eq=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact A, B of the reduced model at an upright equilibrium.

    Parameters
    ----------
    model : SIPFBM
        The model (its parameters and assembly branch are used).
    z_eq : array_like, shape (8,), optional
        ``[q1, 0, 0, q2, 0, 0, 0, 0]``; default the paper's ``[0, 0, 0, pi/2, 0, 0, 0, 0]``.

    Returns
    -------
    A : numpy.ndarray, shape (8, 8)
    B : numpy.ndarray, shape (8, 2)
        ``d(z - z_eq)/dt = A (z - z_eq) + B tau`` to first order, tau in N m.

    Notes
    -----
    Of the model extensions of :class:`sipfbm.Parameters`, the rotor inertias
    (``Jr1``, ``Jr2``, added to the full-coordinate inertia at q1 and q2) and
    the viscous friction (``b_*``: the velocity block ``-Mbar^-1 R^T D R``) are
    linear at rest and enter A exactly. Coulomb friction (``Fc_*``) has no
    linearization at rest (its smoothing's slope ``Fc / v_s`` is an artefact of
    the smoothing) and the actuator lag (``T_act``) would add states: both are
    left out of A, B (``design_notes`` says so for a rig that has them).

    Raises
    ------
    StateError
        ``z_eq`` is not an upright equilibrium.
    UnreachableError, SingularityError
        The base position cannot be assembled or is singular.
    """
    z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else np.asarray(z_eq, dtype=float)
    _check_upright_equilibrium(z_eq)
    beta1, beta2 = passive_angles(z_eq[S.Q1], z_eq[S.Q2], model.params, branch=model.branch)
    rho = np.zeros(S.N_RHO)
    rho[list(S.RHO_OF_Q)] = z_eq[S.POS]
    rho[list(S.RHO_OF_BETA)] = [beta1, beta2]
    p = model.params.as_array()
    # M with the rotors on its diagonal (the generated extension terms), in plain Python: no numba here
    rotors = gen.extension_terms_s(*np.zeros(S.N_RHO), model.params.extensions())[S.N_RHO:]
    M = evaluate(gen.mass_matrix, (6, 6), rho, p) + np.diag(rotors)
    R = evaluate(gen.projection, (6, 4), rho, p)
    G = evaluate(gen.gravity_jacobian, (6, 6), rho, p)
    Mbar = R.T @ M @ R
    stiffness = R.T @ G @ R
    A = np.zeros((S.N_STATE, S.N_STATE))
    A[S.POS, S.VEL] = np.eye(S.N_Q)
    A[S.VEL, S.POS] = -np.linalg.solve(Mbar, stiffness)
    A[S.VEL, S.VEL] = -np.linalg.solve(Mbar, R.T @ _viscous_friction(model.params) @ R)
    B = np.zeros((S.N_STATE, S.N_INPUT))
    B[S.VEL, :] = np.linalg.solve(Mbar, model.input_matrix())
    return A, B


def _viscous_friction(params: Parameters) -> np.ndarray:
    """``D`` of the viscous generalized forces ``-D rhod`` at rho, N m s/rad, shape (6, 6)."""
    return np.diag([getattr(params, f"b_{name}") for name in S.RHO_NAMES])


def design_notes(params: Parameters) -> tuple[str, ...]:
    """What :func:`linearize` leaves out for this rig, one sentence each (empty for Table 1's model).

    Parameters
    ----------
    params : Parameters

    Returns
    -------
    tuple of str
    """
    notes = []
    coulomb = [n for n in params.extensions_set() if n.startswith("Fc_")]
    if coulomb:
        notes.append(f"Coulomb friction ({', '.join(coulomb)}) is not in the linearization (no slope at rest)")
    if params.T_act:
        notes.append(f"the actuator lag (T_act = {params.T_act:g} s) is not in the linearization (8 states)")
    return tuple(notes)


def paper_closed_form(params: Parameters | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The paper's closed-form A, B at z_e = [0, 0, 0, pi/2, 0, 0, 0, 0] (Sec. 4.2.1).

    A reference, transcribed from the paper (see docs/errata.md), not used by
    the model: ``A`` has the identity in its upper-right block and entries
    a53, a62, a73, a82; ``B`` has b51, b62, b71, b82 (1-based indices).

    Parameters
    ----------
    params : Parameters, optional
        The rig (SI units); default Table 1.

    Returns
    -------
    A : numpy.ndarray, shape (8, 8)
        1/s^2 in the acceleration-by-angle block.
    B : numpy.ndarray, shape (8, 2)
        rad/s^2 per N m in its nonzero entries.
    """
    P = params or Parameters()
    L, lc1, lc2, lc3, lc4 = P.L, P.lc1, P.lc2, P.lc3, P.lc4
    m1, m2, m3, m4, mp = P.m1, P.m2, P.m3, P.m4, P.mp
    I1, I2, I3, I4, Ipx, Ipz, lcp, g = P.I1, P.I2, P.I3, P.I4, P.Ipx, P.Ipz, P.lcp, P.g
    h1 = I2 + I4 + Ipz + L**2 * m3 + L**2 * mp + lc2**2 * m2 + lc4**2 * m4
    h2 = I1 + I3 + L**2 * m2 + L**2 * mp + lc1**2 * m1 + lc3**2 * m3
    h3 = (I2 * Ipx + I4 * Ipx + Ipx * Ipz + Ipx * L**2 * m3 + Ipx * L**2 * mp + I2 * lcp**2 * mp
          + Ipx * lc2**2 * m2 + I4 * lcp**2 * mp + Ipx * lc4**2 * m4 + Ipz * lcp**2 * mp
          + L**2 * lcp**2 * m3 * mp + lc2**2 * lcp**2 * m2 * mp + lc4**2 * lcp**2 * m4 * mp)
    h4 = (I1 * Ipx + I3 * Ipx + Ipx * L**2 * m2 + Ipx * L**2 * mp + I1 * lcp**2 * mp + Ipx * lc1**2 * m1
          + I3 * lcp**2 * mp + Ipx * lc3**2 * m3 + L**2 * lcp**2 * m2 * mp + lc1**2 * lcp**2 * m1 * mp
          + lc3**2 * lcp**2 * m3 * mp)
    A = np.zeros((S.N_STATE, S.N_STATE))
    A[S.POS, S.VEL] = np.eye(S.N_Q)
    B = np.zeros((S.N_STATE, S.N_INPUT))
    A[S.DQ1, S.THETA] = -g * L * lcp**2 * mp**2 / h4  # a53
    A[S.DPHI, S.PHI] = g * lcp * mp * h1 / h3  # a62
    A[S.DTHETA, S.THETA] = g * lcp * mp * h2 / h4  # a73
    A[S.DQ2, S.PHI] = g * L * lcp**2 * mp**2 / h3  # a82
    B[S.DQ1, 0] = (mp * lcp**2 + Ipx) / h4  # b51
    B[S.DPHI, 1] = L * lcp * mp / h3  # b62
    B[S.DTHETA, 0] = -L * lcp * mp / h4  # b71
    B[S.DQ2, 1] = (mp * lcp**2 + Ipx) / h3  # b82
    return A, B
