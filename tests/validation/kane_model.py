"""An independent second derivation of the SIP+FBM dynamics with Kane's method.

Nothing here is taken from :mod:`sipfbm.symbolic`: the geometry is written
from the physical description of the rig with :mod:`sympy.physics.mechanics`
(reference frames, points, rigid bodies, loads) and the equations of motion
are formed by :class:`~sympy.physics.mechanics.KanesMethod` with the five-bar's
loop closure as two holonomic constraints. Only plain parameter values (the
fields of :class:`sipfbm.Parameters`, read by name) cross the boundary.

Formulation
-----------
Coordinates (KanesMethod order, independent first, then dependent)::

    q = [q1, phi, theta, q2 | beta1, beta2]

Generalized speeds are the coordinate rates, ``u_i = dq_i/dt`` (kinematic
differential equations ``qdot - u = 0``), so the reduced equations are
directly in ``qdot`` coordinates and comparable with the project's
``Mbar qdd + Cbar qd + gbar = taubar``.

Geometry (horizontal plane z = 0, gravity ``-g N.z``, all moving links of
length ``L``):

* ``A1 = Rz(q1)``: link 1 from the origin ``O``; CoM at ``lc1 A1.x``.
* ``A2 = A1 Rz(beta1)``: link 2 from the tip of link 1; CoM at ``lc2 A2.x``.
* ``A4 = Rz(q2)``: link 4 from ``O4 = 2 L N.x``; CoM at ``lc4 A4.x``.
* ``A3 = A4 Rz(beta2)``: link 3 from the tip of link 4; CoM at ``lc3 A3.x``.
* Pendulum frame ``P = A2 Rx(phi) Ry(theta)`` (body-fixed X then Y from link
  2's frame), hung at the tip ``E`` of link 2; CoM at ``E + lcp P.z``; central
  inertia ``diag(Ipx, Ipx, Ipz)`` in ``P``.
* Link i is a rigid body of mass ``m_i`` whose central inertia is ``I_i`` about
  the vertical (only the z inertia matters: the links rotate about z only).

Loop closure (configuration constraints, 2 scalars)::

    f_h = [(r_E - r_F) . N.x, (r_E - r_F) . N.y] = 0,

``F`` the tip of link 3. The velocity constraints are the same vector
condition on velocities, ``(v_E - v_F) . N.x = (v_E - v_F) . N.y = 0``, linear
in u: ``B_ind u_ind + B_dep u_dep = 0``; dependent speeds are
``u_dep = A_rs u_ind`` with ``A_rs = -B_dep^{-1} B_ind``.

Loads: gravity on each centre of mass; the motor torque ``tau1 N.z`` on link 1
with its reaction ``-tau1 N.z`` on the ground, likewise ``tau2`` on link 4.

With ``build(extensions=True)`` (the model extensions): a rotor of inertia ``Jr1``
(``Jr2``) about the vertical, a massless rigid body turning with link 1 (link 4) at its
base joint; and at each of the six joints a friction torque
``T = -(b w + Fc tanh(w / v_s))`` of the joint's relative rate w about its own axis, on
the outer body with the reaction on the inner one (q1: link 1 / ground about N.z;
beta1: link 2 / link 1 about A1.z; phi: the intermediate frame P1 / link 2 about A2.x;
theta: the pendulum / P1 about P1.y; likewise q2, beta2). Nothing of
:mod:`sipfbm.symbolic.extensions` is used: joint torques between bodies, not
generalized forces at rho.

What KanesMethod returns (sympy 1.14)
-------------------------------------
With dependent speeds, ``kane.mass_matrix`` is 6 x 6 and ``kane.forcing``
6 x 1::

    [ K_i  K_d ] [udot_ind]   [ F   ]     (4 rows: Fr~ + Fr*~ = 0, already
    [ B_i  B_d ] [udot_dep] = [ -f  ]      premultiplied by [I, A_rs^T])
                                          (2 rows: acceleration constraints)

where the top block is ``[I A_rs^T] M_full`` (``M_full`` the 6 x 6 mass
matrix in u) and the bottom block is the time derivative of the velocity
constraints. Eliminating ``udot_dep = A_rs udot_ind + B_d^{-1} (-f)`` gives
the reduced equations in the independent speeds::

    Mred = K_i + K_d A_rs               (= R^T M_full R, R = [I; A_rs])
    Fred = F - K_d B_d^{-1} (-f)         (= taubar - Cbar qd - gbar)

:func:`reduce` does this elimination numerically from the two lambdified
matrices.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import sympy as sp
from sympy.physics.mechanics import (
    KanesMethod,
    Point,
    ReferenceFrame,
    RigidBody,
    dynamicsymbols,
    inertia,
)

#: Parameter names, read by name from a ``sipfbm.Parameters`` (or any object with these attributes).
PARAM_NAMES = ("L", "lc1", "lc2", "lc3", "lc4", "m1", "m2", "m3", "m4",
               "I1", "I2", "I3", "I4", "lcp", "mp", "Ipx", "Ipz", "g")

#: Kane's coordinate order: independent q1, phi, theta, q2, then dependent beta1, beta2.
KANE_Q_NAMES = ("q1", "phi", "theta", "q2", "beta1", "beta2")
#: The extension parameters of ``build(extensions=True)``, read by name, after PARAM_NAMES.
JOINTS = ("q1", "beta1", "phi", "theta", "q2", "beta2")
EXT_NAMES = tuple("b_" + j for j in JOINTS) + tuple("Fc_" + j for j in JOINTS) + ("Jr1", "Jr2", "v_s")


@dataclass
class KaneModel:
    """The symbolic derivation and its lambdified numeric functions.

    Attributes
    ----------
    kane : KanesMethod
        After ``kanes_equations``.
    q, u : list of sympy functions of t
        Coordinates and speeds in Kane's order (``KANE_Q_NAMES``).
    params : tuple of sympy.Symbol
        In the order of ``PARAM_NAMES``.
    tau : tuple of sympy.Symbol
        ``(tau1, tau2)``.
    mass_matrix, forcing : callable
        ``f(q6, u6, p18, tau2) -> ndarray`` of ``kane.mass_matrix`` (6, 6) and
        ``kane.forcing`` (6,).
    constraints : callable
        ``f(q6, p18) -> ndarray (2,)``, the loop-closure residual.
    """

    kane: KanesMethod
    q: list
    u: list
    params: tuple
    tau: tuple
    mass_matrix: Callable
    forcing: Callable
    constraints: Callable


def _extension_loads(ext, frames, speeds):
    """Rotor bodies and the six joint friction torques (module docstring); ``(bodies, loads)``."""
    N, A1, A2, A3, A4, P1, P, O, O4 = frames
    u1, uphi, uth, u2, ub1, ub2 = speeds
    X = dict(zip(EXT_NAMES, ext))
    bodies = [RigidBody("rotor1", O, A1, 0, (inertia(A1, 0, 0, X["Jr1"]), O)),
              RigidBody("rotor4", O4, A4, 0, (inertia(A4, 0, 0, X["Jr2"]), O4))]
    joints = {"q1": (A1, N, N.z, u1), "beta1": (A2, A1, A1.z, ub1), "phi": (P1, A2, A2.x, uphi),
              "theta": (P, P1, P1.y, uth), "q2": (A4, N, N.z, u2), "beta2": (A3, A4, A4.z, ub2)}
    loads = []
    for name, (outer, inner, axis, w) in joints.items():
        T = -(X["b_" + name] * w + X["Fc_" + name] * sp.tanh(w / X["v_s"]))
        loads += [(outer, T * axis), (inner, -T * axis)]
    return bodies, loads


def build(extensions: bool = False) -> KaneModel:
    """Derive the equations of motion with KanesMethod and lambdify them (see the module docstring).

    With ``extensions``, the parameters are PARAM_NAMES then EXT_NAMES (rotors and friction).
    """
    q1, phi, theta, q2, b1, b2 = dynamicsymbols("q1 phi theta q2 beta1 beta2")
    u1, uphi, uth, u2, ub1, ub2 = dynamicsymbols("u_q1 u_phi u_theta u_q2 u_beta1 u_beta2")
    q_ind, q_dep = [q1, phi, theta, q2], [b1, b2]
    u_ind, u_dep = [u1, uphi, uth, u2], [ub1, ub2]
    q, u = q_ind + q_dep, u_ind + u_dep
    qd_u = {qi.diff(): ui for qi, ui in zip(q, u)}

    params = sp.symbols(" ".join(PARAM_NAMES), positive=True)
    ext = sp.symbols(" ".join(EXT_NAMES), positive=True) if extensions else ()
    L, lc1, lc2, lc3, lc4, m1, m2, m3, m4, I1, I2, I3, I4, lcp, mp, Ipx, Ipz, g = params
    tau1, tau2 = sp.symbols("tau1 tau2")

    # Frames. Angular velocities are given directly in the speeds u.
    N = ReferenceFrame("N")
    A1 = N.orientnew("A1", "Axis", (q1, N.z))
    A2 = A1.orientnew("A2", "Axis", (b1, A1.z))
    A4 = N.orientnew("A4", "Axis", (q2, N.z))
    A3 = A4.orientnew("A3", "Axis", (b2, A4.z))
    P = A2.orientnew("P", "Body", (phi, theta, 0), "XYZ")  # Rz(q1+b1) Rx(phi) Ry(theta)
    A1.set_ang_vel(N, u1 * N.z)
    A2.set_ang_vel(N, (u1 + ub1) * N.z)
    A4.set_ang_vel(N, u2 * N.z)
    A3.set_ang_vel(N, (u2 + ub2) * N.z)
    P1 = A2.orientnew("P1", "Axis", (phi, A2.x))  # intermediate frame for the rate decomposition
    P.set_ang_vel(N, (u1 + ub1) * N.z + uphi * A2.x + uth * P1.y)

    # Points.
    O = Point("O"); O.set_vel(N, 0)
    O4 = O.locatenew("O4", 2 * L * N.x); O4.set_vel(N, 0)
    C1 = O.locatenew("C1", lc1 * A1.x); C1.v2pt_theory(O, N, A1)
    B = O.locatenew("B", L * A1.x); B.v2pt_theory(O, N, A1)           # elbow 1-2
    C2 = B.locatenew("C2", lc2 * A2.x); C2.v2pt_theory(B, N, A2)
    E = B.locatenew("E", L * A2.x); E.v2pt_theory(B, N, A2)           # tip of link 2, pivot
    C4 = O4.locatenew("C4", lc4 * A4.x); C4.v2pt_theory(O4, N, A4)
    D = O4.locatenew("D", L * A4.x); D.v2pt_theory(O4, N, A4)         # elbow 4-3
    C3 = D.locatenew("C3", lc3 * A3.x); C3.v2pt_theory(D, N, A3)
    F = D.locatenew("F", L * A3.x); F.v2pt_theory(D, N, A3)           # tip of link 3
    Cp = E.locatenew("Cp", lcp * P.z); Cp.v2pt_theory(E, N, P)

    # Bodies.
    bodies = [
        RigidBody("link1", C1, A1, m1, (inertia(A1, 0, 0, I1), C1)),
        RigidBody("link2", C2, A2, m2, (inertia(A2, 0, 0, I2), C2)),
        RigidBody("link3", C3, A3, m3, (inertia(A3, 0, 0, I3), C3)),
        RigidBody("link4", C4, A4, m4, (inertia(A4, 0, 0, I4), C4)),
        RigidBody("pendulum", Cp, P, mp, (inertia(P, Ipx, Ipx, Ipz), Cp)),
    ]
    loads = [(b.masscenter, -b.mass * g * N.z) for b in bodies]
    loads += [(A1, tau1 * N.z), (N, -tau1 * N.z), (A4, tau2 * N.z), (N, -tau2 * N.z)]
    if extensions:
        more_bodies, more_loads = _extension_loads(ext, (N, A1, A2, A3, A4, P1, P, O, O4),
                                                   (u1, uphi, uth, u2, ub1, ub2))
        bodies += more_bodies
        loads += more_loads

    # Loop closure E = F and its velocity form.
    gap = E.pos_from(O) - F.pos_from(O)
    config = [gap.dot(N.x), gap.dot(N.y)]
    vgap = E.vel(N) - F.vel(N)
    velcon = [vgap.dot(N.x), vgap.dot(N.y)]

    kane = KanesMethod(
        N, q_ind=q_ind, u_ind=u_ind, kd_eqs=[qi.diff() - ui for qi, ui in zip(q, u)],
        q_dependent=q_dep, configuration_constraints=config,
        u_dependent=u_dep, velocity_constraints=velcon,
    )
    kane.kanes_equations(bodies, loads)

    MM = kane.mass_matrix
    FF = kane.forcing.subs(qd_u)  # no qdot should survive; make sure
    # Plain symbols for lambdify.
    qs = sp.symbols("q_0:6"); us = sp.symbols("u_0:6")
    rep = dict(zip(q, qs)); rep.update(dict(zip(u, us)))
    MMs = MM.xreplace(rep)
    FFs = FF.xreplace(rep)
    CCs = sp.Matrix(config).xreplace(rep)
    params = tuple(params) + tuple(ext)
    leftover = (MMs.free_symbols | FFs.free_symbols) - set(qs) - set(us) - set(params) - {tau1, tau2}
    if leftover or MMs.atoms(sp.Derivative) or FFs.atoms(sp.Derivative):
        raise RuntimeError(f"unexpected symbols in Kane's equations: {leftover}")
    args = (qs, us, params, (tau1, tau2))
    f_MM = sp.lambdify(args, MMs, modules="numpy", cse=True)
    f_FF = sp.lambdify(args, FFs, modules="numpy", cse=True)
    f_CC = sp.lambdify((qs, params), CCs, modules="numpy", cse=True)

    return KaneModel(
        kane=kane, q=q, u=u, params=params, tau=(tau1, tau2),
        mass_matrix=lambda qv, uv, pv, tv: np.asarray(f_MM(qv, uv, pv, tv), dtype=float),
        forcing=lambda qv, uv, pv, tv: np.asarray(f_FF(qv, uv, pv, tv), dtype=float).reshape(-1),
        constraints=lambda qv, pv: np.asarray(f_CC(qv, pv), dtype=float).reshape(-1),
    )


def param_values(params, extensions: bool = False) -> np.ndarray:
    """The values of ``params`` (a ``sipfbm.Parameters``), read by field name in ``PARAM_NAMES`` order
    (then ``EXT_NAMES`` with ``extensions``)."""
    names = PARAM_NAMES + (EXT_NAMES if extensions else ())
    return np.array([getattr(params, name) for name in names], dtype=float)


def reduce(model: KaneModel, q6, u6, p, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eliminate the dependent speeds and accelerations numerically.

    Parameters
    ----------
    q6, u6 : array_like, shape (6,)
        Coordinates and speeds in Kane's order ``[q1, phi, theta, q2, beta1, beta2]``;
        they must satisfy the loop-closure constraints and velocity constraints.
    p : array_like, shape (18,)
        Parameter values in ``PARAM_NAMES`` order.
    tau : array_like, shape (2,)

    Returns
    -------
    Mred : ndarray (4, 4)
        ``K_i + K_d A_rs``.
    Fred : ndarray (4,)
        ``F - K_d B_d^{-1} (-f)``: generalized force minus velocity and gravity terms.
    Ars : ndarray (2, 4)
        ``u_dep = A_rs u_ind``.
    """
    M6 = model.mass_matrix(q6, u6, p, tau)
    F6 = model.forcing(q6, u6, p, tau)
    Ki, Kd = M6[:4, :4], M6[:4, 4:]
    Bi, Bd = M6[4:, :4], M6[4:, 4:]
    Ars = -np.linalg.solve(Bd, Bi)
    Mred = Ki + Kd @ Ars
    Fred = F6[:4] - Kd @ np.linalg.solve(Bd, F6[4:])
    return Mred, Fred, Ars


def solve_passive(model: KaneModel, q_ind, p, beta0=(np.pi / 2, np.pi / 2), tol=1e-14, maxiter=50) -> np.ndarray:
    """Newton's method on the loop closure for ``[beta1, beta2]`` given ``q_ind``, from ``beta0``.

    The Jacobian is the dependent block ``B_d`` of the velocity constraints
    (the bottom-right of Kane's mass matrix).
    """
    beta = np.array(beta0, dtype=float)
    zeros6, zeros2 = np.zeros(6), np.zeros(2)
    for _ in range(maxiter):
        q6 = np.r_[q_ind, beta]
        r = model.constraints(q6, p)
        Bd = model.mass_matrix(q6, zeros6, p, zeros2)[4:, 4:]
        step = np.linalg.solve(Bd, r)
        beta -= step
        if np.max(np.abs(step)) < tol:
            break
    return beta
