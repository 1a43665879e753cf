"""Generic tools for closed-chain mechanisms in non-minimal coordinates (Sec. 2, Appendix).

Everything here works on SymPy expressions and knows nothing of a particular
mechanism. The coordinates are ``rho = [q; beta]`` in any order (``q``
independent, ``beta`` dependent), with ``p`` holonomic constraints
``gamma(rho) = 0`` and the independent coordinates extracted by
``q = alpha(rho)``.

The matrix functions of the projection method (:func:`projection_matrix_appendix`,
:func:`projection_matrix_psi`) accept SymPy matrices or NumPy arrays, so the same
formula can be checked numerically at random configurations.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import sympy as sp


def _column(symbols: Sequence[sp.Symbol] | sp.Matrix) -> sp.Matrix:
    return sp.Matrix(list(symbols))


def mass_matrix(kinetic_energy: sp.Expr, rhod: Sequence[sp.Symbol]) -> sp.Matrix:
    """Inertia matrix from the kinetic energy, eq. (8): ``K = 1/2 rhod^T M rhod``.

    Parameters
    ----------
    kinetic_energy : sympy.Expr
        K(rho, rhod), a quadratic form in the rates.
    rhod : sequence of sympy.Symbol, length m
        The generalized rates.

    Returns
    -------
    sympy.Matrix, shape (m, m)
        ``M = d^2 K / d rhod^2`` (symmetric by construction).
    """
    rhod = list(rhod)
    return sp.hessian(kinetic_energy, rhod)


def christoffel_symbols(M: sp.Matrix, rho: Sequence[sp.Symbol]) -> list[list[list[sp.Expr]]]:
    """Christoffel symbols of the first kind, eq. (10).

    ``c[i][j][k] = 1/2 (dM_kj/drho_i + dM_ki/drho_j - dM_ij/drho_k)``.

    Parameters
    ----------
    M : sympy.Matrix, shape (m, m)
        Inertia matrix M(rho).
    rho : sequence of sympy.Symbol, length m
        The generalized coordinates.

    Returns
    -------
    nested list, shape (m, m, m)
    """
    rho = list(rho)
    m = len(rho)
    dM = [M.diff(r) for r in rho]
    return [
        [
            [sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) for k in range(m)]
            for j in range(m)
        ]
        for i in range(m)
    ]


def coriolis_matrix(M: sp.Matrix, rho: Sequence[sp.Symbol], rhod: Sequence[sp.Symbol]) -> sp.Matrix:
    """Centrifugal and Coriolis matrix by Christoffel symbols, eq. (11).

    ``C_kj = sum_i c_ijk rhod_i``. With this choice ``Mdot - 2 C`` is
    skew-symmetric.

    Parameters
    ----------
    M : sympy.Matrix, shape (m, m)
        Inertia matrix M(rho).
    rho, rhod : sequence of sympy.Symbol, length m
        The generalized coordinates and their rates.

    Returns
    -------
    sympy.Matrix, shape (m, m)
    """
    rho, rhod = list(rho), list(rhod)
    m = len(rho)
    c = christoffel_symbols(M, rho)
    return sp.Matrix(m, m, lambda k, j: sum(c[i][j][k] * rhod[i] for i in range(m)))


def gravity_vector(potential_energy: sp.Expr, rho: Sequence[sp.Symbol]) -> sp.Matrix:
    """Gravity vector from the potential energy, eq. (9): ``g = dU/drho``.

    Parameters
    ----------
    potential_energy : sympy.Expr
        U(rho).
    rho : sequence of sympy.Symbol, length m
        The generalized coordinates.

    Returns
    -------
    sympy.Matrix, shape (m, 1)
    """
    return sp.Matrix([potential_energy.diff(r) for r in rho])


def constraint_jacobian(gamma: sp.Matrix, rho: Sequence[sp.Symbol]) -> sp.Matrix:
    """Constraint Jacobian ``D = d gamma / d rho``, shape (p, m) (Sec. 2.2).

    Parameters
    ----------
    gamma : sympy.Matrix, shape (p, 1)
        The holonomic constraints gamma(rho) = 0.
    rho : sequence of sympy.Symbol, length m
        The generalized coordinates.

    Returns
    -------
    sympy.Matrix, shape (p, m)
    """
    return sp.Matrix(gamma).jacobian(list(rho))


def time_derivative(expr, rho: Sequence[sp.Symbol], rhod: Sequence[sp.Symbol]):
    """Total time derivative ``sum_i d expr / d rho_i rhod_i`` of an expression (or matrix) of ``rho``.

    Parameters
    ----------
    expr : sympy.Expr or sympy.Matrix
        A function of ``rho`` (not of time explicitly).
    rho, rhod : sequence of sympy.Symbol, length m
        The generalized coordinates and their rates.

    Returns
    -------
    sympy.Expr or sympy.Matrix
        Of the kind and shape of ``expr``.
    """
    rho, rhod = list(rho), list(rhod)
    total = sp.diff(expr, rho[0]) * rhod[0]
    for r, rd in zip(rho[1:], rhod[1:]):
        total = total + sp.diff(expr, r) * rd
    return total


def _inv(A):
    return A.inv() if isinstance(A, sp.MatrixBase) else np.linalg.inv(A)


def _eye(m: int, like):
    return sp.eye(m) if isinstance(like, sp.MatrixBase) else np.eye(m)


def _T(A):
    return A.T


def projection_matrix_appendix(D, dalpha):
    """Projection matrix R(rho) by the Appendix formula (35).

    ``R = [I - G] (d alpha/d rho)^T S`` with ``G = D^T (D D^T)^-1 D`` and
    ``S = ((d alpha/d rho) [I - G] (d alpha/d rho)^T)^-1``.

    Parameters
    ----------
    D : sympy.Matrix or numpy.ndarray, shape (p, m)
        Constraint Jacobian d gamma / d rho.
    dalpha : sympy.Matrix or numpy.ndarray, shape (n, m)
        Jacobian of the extraction q = alpha(rho).

    Returns
    -------
    R : same kind as the inputs, shape (m, n)
        Columns span the null space of D, and ``dalpha R = I``.
    """
    m = D.shape[1]
    eye = _eye(m, D)
    G = _T(D) * _inv(D * _T(D)) * D if isinstance(D, sp.MatrixBase) else D.T @ np.linalg.solve(D @ D.T, D)
    P = eye - G
    if isinstance(D, sp.MatrixBase):
        S = (dalpha * P * dalpha.T).inv()
        return P * dalpha.T * S
    S = np.linalg.inv(dalpha @ P @ dalpha.T)
    return P @ dalpha.T @ S


def projection_matrix_psi(D, dalpha):
    """Projection matrix by the Psi form: ``R = Psi^-1 [0; I]``, ``Psi = [D; d alpha/d rho]``.

    Parameters
    ----------
    D : sympy.Matrix or numpy.ndarray, shape (p, m)
        Constraint Jacobian d gamma / d rho.
    dalpha : sympy.Matrix or numpy.ndarray, shape (n, m)
        Jacobian of the extraction q = alpha(rho); ``Psi`` must be square (``p + n = m``).

    Returns
    -------
    R : same kind as the inputs, shape (m, n)
        As :func:`projection_matrix_appendix`.
    """
    p, m = D.shape
    n = dalpha.shape[0]
    if isinstance(D, sp.MatrixBase):
        Psi = D.col_join(dalpha)
        rhs = sp.zeros(p, n).col_join(sp.eye(n))
        return Psi.LUsolve(rhs)
    Psi = np.vstack([D, dalpha])
    rhs = np.vstack([np.zeros((p, n)), np.eye(n)])
    return np.linalg.solve(Psi, rhs)


def projection_matrix_partitioned(D: sp.Matrix, q_index: Sequence[int], beta_index: Sequence[int]) -> sp.Matrix:
    """Projection matrix when ``alpha`` selects coordinates: rows of q are I, rows of beta are J_beta.

    With ``q = rho[q_index]`` and ``beta = rho[beta_index]``, the constraint
    ``D rhod = 0`` gives ``betad = -D_beta^-1 D_q qd = J_beta qd``. This is
    ``Psi^-1 [0; I]`` written out for a selection ``alpha`` and needs only the
    inverse of the (p, p) block ``D_beta``.

    Parameters
    ----------
    D : sympy.Matrix, shape (p, m)
        Constraint Jacobian d gamma / d rho.
    q_index : sequence of int, length n
        Positions of the independent coordinates q in rho.
    beta_index : sequence of int, length p
        Positions of the dependent coordinates beta in rho.

    Returns
    -------
    sympy.Matrix, shape (m, n)
    """
    q_index, beta_index = list(q_index), list(beta_index)
    m, n, p = D.shape[1], len(q_index), len(beta_index)
    Dq = D.extract(list(range(p)), q_index)
    Db = D.extract(list(range(p)), beta_index)
    Jbeta = -Db.inv() * Dq
    R = sp.zeros(m, n)
    for col, _ in enumerate(q_index):
        R[q_index[col], col] = 1
    for row, b in enumerate(beta_index):
        for col in range(n):
            R[b, col] = Jbeta[row, col]
    return R


def selection_jacobian(q_index: Sequence[int], m: int) -> sp.Matrix:
    """``d alpha / d rho`` for ``alpha(rho) = rho[q_index]``, shape (n, m).

    Parameters
    ----------
    q_index : sequence of int, length n
        Positions of the independent coordinates q in rho.
    m : int
        Number of coordinates in rho.

    Returns
    -------
    sympy.Matrix, shape (n, m)
        Ones at ``(row, q_index[row])``, zeros elsewhere.
    """
    A = sp.zeros(len(q_index), m)
    for row, col in enumerate(q_index):
        A[row, col] = 1
    return A


def reduced_model(M: sp.Matrix, C: sp.Matrix, g: sp.Matrix, R: sp.Matrix, Rdot: sp.Matrix):
    """The reduced (projected) model, eq. (13).

    ``Mbar = R^T M R``, ``Cbar = R^T C R + R^T M Rdot``, ``gbar = R^T g``; the
    reduced input is ``taubar = R^T tau_rho``.

    Parameters
    ----------
    M, C : sympy.Matrix, shape (m, m)
        Inertia and Coriolis matrices in rho.
    g : sympy.Matrix, shape (m, 1)
        Gravity vector in rho.
    R, Rdot : sympy.Matrix, shape (m, n)
        Projection matrix (``rhod = R qd``) and its time derivative.

    Returns
    -------
    (Mbar, Cbar, gbar) : sympy.Matrix of shapes (n, n), (n, n), (n, 1)
    """
    return R.T * M * R, R.T * C * R + R.T * M * Rdot, R.T * g
