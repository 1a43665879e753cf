"""The SIP+FBM derived from first principles (Sec. 3.2), in SymPy.

Coordinates ``rho = [q1, beta1, phi, theta, q2, beta2]`` (the paper's order),
independent ``q = [q1, phi, theta, q2]``, dependent ``beta = [beta1, beta2]``.
The loop is cut at the pendulum base, the tip of link 2 (= tip of link 3).

Geometry: base joints at (0, 0) (link 1, angle q1) and (2 L, 0) (link 4, angle
q2), all moving links of length L; link 2 at absolute angle ``psi1 = q1 + beta1``,
link 3 at ``psi2 = q2 + beta2``. The pendulum frame is
``Rz(psi1) Rx(phi) Ry(theta)`` at the tip of link 2, its centre of mass at
``lcp`` along its own z axis, its inertia ``diag(Ipx, Ipx, Ipz)`` in its frame.
The mechanism moves in the horizontal plane; gravity acts along -z.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from sipfbm.core.params import PARAM_NAMES
from sipfbm.core.state import N_RHO, RHO_NAMES, RHO_OF_BETA, RHO_OF_Q
from sipfbm.symbolic import constrained as cc

# Symbols --------------------------------------------------------------------
rho = sp.Matrix(sp.symbols(" ".join(RHO_NAMES), real=True))
rhod = sp.Matrix(sp.symbols(" ".join("d" + n for n in RHO_NAMES), real=True))
params = sp.Matrix(sp.symbols(" ".join(PARAM_NAMES), positive=True))
q1, beta1, phi, theta, q2, beta2 = rho
dq1, dbeta1, dphi, dtheta, dq2, dbeta2 = rhod
P = dict(zip(PARAM_NAMES, params))
L, g = P["L"], P["g"]


def Rx(a):
    """Rotation matrix about the x axis by the angle ``a``.

    Parameters
    ----------
    a : sympy.Expr
        Angle, rad.

    Returns
    -------
    sympy.Matrix, shape (3, 3)
    """
    return sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])


def Ry(a):
    """Rotation matrix about the y axis by the angle ``a``.

    Parameters
    ----------
    a : sympy.Expr
        Angle, rad.

    Returns
    -------
    sympy.Matrix, shape (3, 3)
    """
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def Rz(a):
    """Rotation matrix about the z axis by the angle ``a``.

    Parameters
    ----------
    a : sympy.Expr
        Angle, rad.

    Returns
    -------
    sympy.Matrix, shape (3, 3)
    """
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def planar(x, y):
    """A point of the mechanism's (horizontal) plane as a 3-vector ``[x, y, 0]``.

    Parameters
    ----------
    x, y : sympy.Expr
        Coordinates in Sigma_0, m.

    Returns
    -------
    sympy.Matrix, shape (3, 1)
    """
    return sp.Matrix([x, y, 0])


psi1 = q1 + beta1
psi2 = q2 + beta2


@dataclass(frozen=True)
class Kinematics:
    """Positions and rotations of every body, in the base frame Sigma_0.

    Attributes
    ----------
    p1, p2, p3, p4 : sympy.Matrix, shape (3, 1)
        Centres of mass of links 1 to 4, m.
    pb : sympy.Matrix, shape (3, 1)
        Pendulum base = tip of link 2, m.
    pb_right : sympy.Matrix, shape (3, 1)
        Tip of link 3 (equal to ``pb`` on the constraint manifold), m.
    Rp : sympy.Matrix, shape (3, 3)
        Rotation of the pendulum frame, ``Rz(psi1) Rx(phi) Ry(theta)``.
    pp : sympy.Matrix, shape (3, 1)
        Centre of mass of the pendulum, m.
    omega_p_body : sympy.Matrix, shape (3, 1)
        Pendulum angular velocity in its own frame, rad/s.
    omega_p : sympy.Matrix, shape (3, 1)
        Pendulum angular velocity in Sigma_0, rad/s.
    """

    p1: sp.Matrix  # centre of mass of link 1
    p2: sp.Matrix  # centre of mass of link 2
    p3: sp.Matrix  # centre of mass of link 3
    p4: sp.Matrix  # centre of mass of link 4
    pb: sp.Matrix  # pendulum base = tip of link 2
    pb_right: sp.Matrix  # tip of link 3 (equal to pb on the constraint manifold)
    Rp: sp.Matrix  # rotation of the pendulum frame
    pp: sp.Matrix  # centre of mass of the pendulum
    omega_p_body: sp.Matrix  # pendulum angular velocity in its own frame
    omega_p: sp.Matrix  # pendulum angular velocity in Sigma_0


@lru_cache(maxsize=1)
def kinematics() -> Kinematics:
    """Positions of all centres of mass and the pendulum's rotation and angular velocity."""
    lc1, lc2, lc3, lc4, lcp = (P[k] for k in ("lc1", "lc2", "lc3", "lc4", "lcp"))
    p1 = planar(lc1 * sp.cos(q1), lc1 * sp.sin(q1))
    p2 = planar(L * sp.cos(q1) + lc2 * sp.cos(psi1), L * sp.sin(q1) + lc2 * sp.sin(psi1))
    p4 = planar(2 * L + lc4 * sp.cos(q2), lc4 * sp.sin(q2))
    p3 = planar(2 * L + L * sp.cos(q2) + lc3 * sp.cos(psi2), L * sp.sin(q2) + lc3 * sp.sin(psi2))
    pb = planar(L * sp.cos(q1) + L * sp.cos(psi1), L * sp.sin(q1) + L * sp.sin(psi1))
    pb_right = planar(2 * L + L * sp.cos(q2) + L * sp.cos(psi2), L * sp.sin(q2) + L * sp.sin(psi2))
    Rp = Rz(psi1) * Rx(phi) * Ry(theta)
    pp = pb + Rp * sp.Matrix([0, 0, lcp])
    # Angular velocity of Rz(psi1) Rx(phi) Ry(theta), by composition of the
    # three elementary rotations, expressed in the pendulum frame.
    ez = sp.Matrix([0, 0, 1])
    ex = sp.Matrix([1, 0, 0])
    ey = sp.Matrix([0, 1, 0])
    omega_body = (
        (Rx(phi) * Ry(theta)).T * ez * (dq1 + dbeta1)
        + Ry(theta).T * ex * dphi
        + ey * dtheta
    )
    omega = (Rp * omega_body).applyfunc(sp.simplify)
    return Kinematics(p1, p2, p3, p4, pb, pb_right, Rp, pp, omega_body, omega)


def _velocity(p: sp.Matrix) -> sp.Matrix:
    return p.jacobian(list(rho)) * rhod


@lru_cache(maxsize=1)
def kinetic_energy() -> sp.Expr:
    """Total kinetic energy K(rho, rhod), eqs. (27)-(29), J."""
    k = kinematics()
    m1, m2, m3, m4, mp = (P[s] for s in ("m1", "m2", "m3", "m4", "mp"))
    I1, I2, I3, I4, Ipx, Ipz = (P[s] for s in ("I1", "I2", "I3", "I4", "Ipx", "Ipz"))
    half = sp.Rational(1, 2)

    def trans(m, p):
        v = _velocity(p)
        return half * m * (v.T * v)[0, 0]

    K_links = (
        trans(m1, k.p1) + half * I1 * dq1**2
        + trans(m2, k.p2) + half * I2 * (dq1 + dbeta1) ** 2
        + trans(m3, k.p3) + half * I3 * (dq2 + dbeta2) ** 2
        + trans(m4, k.p4) + half * I4 * dq2**2
    )
    w = k.omega_p_body
    K_pend = trans(mp, k.pp) + half * (Ipx * w[0] ** 2 + Ipx * w[1] ** 2 + Ipz * w[2] ** 2)
    return K_links + K_pend


@lru_cache(maxsize=1)
def potential_energy() -> sp.Expr:
    """Potential energy U(rho) = mp g z_p (links move in the horizontal plane), J."""
    return P["mp"] * g * kinematics().pp[2]


@lru_cache(maxsize=1)
def constraints() -> sp.Matrix:
    """Loop-closure constraints gamma(rho) = tip of link 2 - tip of link 3, shape (2, 1), m."""
    k = kinematics()
    return (k.pb - k.pb_right)[:2, :]


def _tidy(M: sp.Matrix) -> sp.Matrix:
    return M.applyfunc(lambda e: sp.trigsimp(sp.expand(e)))


@lru_cache(maxsize=1)
def mass_matrix() -> sp.Matrix:
    """M(rho), eq. (8), shape (6, 6)."""
    return _tidy(cc.mass_matrix(sp.expand(kinetic_energy()), list(rhod)))


@lru_cache(maxsize=1)
def coriolis_matrix() -> sp.Matrix:
    """C(rho, rhod) by Christoffel symbols, eqs. (10)-(11), shape (6, 6)."""
    return cc.coriolis_matrix(mass_matrix(), list(rho), list(rhod)).applyfunc(sp.expand)


@lru_cache(maxsize=1)
def gravity_vector() -> sp.Matrix:
    """g(rho) = dU/drho, eq. (9), shape (6, 1)."""
    return cc.gravity_vector(potential_energy(), list(rho)).applyfunc(sp.expand)


@lru_cache(maxsize=1)
def constraint_jacobian() -> sp.Matrix:
    """D(rho) = d gamma / d rho, shape (2, 6)."""
    return cc.constraint_jacobian(constraints(), list(rho))


@lru_cache(maxsize=1)
def projection_matrix() -> sp.Matrix:
    """R(rho), shape (6, 4): rows of q are the identity, rows of beta are J_beta."""
    R = cc.projection_matrix_partitioned(constraint_jacobian(), RHO_OF_Q, RHO_OF_BETA)
    return R.applyfunc(sp.simplify)


@lru_cache(maxsize=1)
def projection_matrix_rate() -> sp.Matrix:
    """dR/dt(rho, rhod), shape (6, 4)."""
    return cc.time_derivative(projection_matrix(), list(rho), list(rhod))


def passive_jacobian() -> sp.Matrix:
    """J_beta(rho) of eq. (26): betad = J_beta [q1d, q2d], shape (2, 2)."""
    R = projection_matrix()
    return sp.Matrix([[R[b, 0], R[b, 3]] for b in RHO_OF_BETA])


assert N_RHO == len(rho)
