"""The reduced SIP+FBM model (13) as CasADi functions, built from the generated expressions.

``f(z, tau, p) -> zdot`` is the same model as :meth:`sipfbm.SIPFBM.forward_dynamics`
(``tests/optimal/test_model.py`` compares them to 1e-12 at random states): the
passive angles are the closed form of ``_casadi_generated.passive_angles`` on
the model's assembly branch, ``rhod = R qd``, and

.. math::

    \\bar M \\ddot q = R^T (\\tau_\\rho - C \\dot\\rho - g - M \\dot R \\dot q),
    \\qquad \\bar M = R^T M R,

solved symbolically (4 x 4). Derivatives are CasADi's AD.

State ``z`` (8,) and input ``tau`` (2,) as in :mod:`sipfbm.state`; ``p`` (18,) is
:meth:`sipfbm.Parameters.as_array`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from .. import state as S
from ..errors import SettingsError
from ..params import Parameters
from .deps import require_casadi


class CasadiModel(NamedTuple):
    """CasADi functions of the reduced model on one assembly branch (all on ``casadi.SX``).

    Attributes
    ----------
    f : casadi.Function
        ``f(z (8), tau (2), p (18)) -> zdot (8)``: ``[qd, qdd]``, rad/s and rad/s^2.
    jacobians : casadi.Function
        ``jacobians(z, tau, p) -> (A (8, 8), B (8, 2))``: ``df/dz``, ``df/dtau`` by AD.
    measures : casadi.Function
        ``measures(z, p) -> m (3)``: ``[sin beta1, sin beta2, branch sin(psi2 - psi1)]``,
        each positive in working mode "++" on the branch and 0 at a singularity
        (serial: the first two; parallel: the third), dimensionless.
    base : casadi.Function
        ``base(z, p) -> [xb, yb]``, m.
    energy : casadi.Function
        ``energy(z, p) -> K + U``, J.
    branch : int
        The assembly branch (+1 or -1).
    """

    f: Any
    jacobians: Any
    measures: Any
    base: Any
    energy: Any
    branch: int


def _matrix(ca, flat: list, rows: int, cols: int):
    return ca.vertcat(*[ca.horzcat(*flat[r * cols:(r + 1) * cols]) for r in range(rows)])


def _full_coordinates(ca, gen, z, p, branch: int):
    """rho (6), rhod (6) and R (6, 4) as CasADi expressions of z."""
    beta1, beta2 = gen.passive_angles(ca.vertcat(z[S.Q1], z[S.Q2]), branch, p)[0]
    entries = [None] * S.N_RHO
    for qi, ri in zip(range(S.N_Q), S.RHO_OF_Q):
        entries[ri] = z[qi]
    entries[S.RHO_BETA1], entries[S.RHO_BETA2] = beta1, beta2
    rho = ca.vertcat(*entries)
    R = _matrix(ca, gen.projection(rho, p)[0], S.N_RHO, S.N_Q)
    rhod = R @ z[S.VEL]
    return rho, rhod, R


def _accelerations(ca, gen, z, tau, p, branch: int):
    rho, rhod, R = _full_coordinates(ca, gen, z, p, branch)
    Mf, crhod, gvec, rdot_qd = gen.forward_terms(rho, rhod, p)
    M = _matrix(ca, Mf, S.N_RHO, S.N_RHO)
    tau_rho = [0] * S.N_RHO
    for col, qi in enumerate(S.ACTUATED):
        tau_rho[S.RHO_OF_Q[qi]] = tau[col]
    force = ca.vertcat(*tau_rho) - ca.vertcat(*crhod) - ca.vertcat(*gvec) - M @ ca.vertcat(*rdot_qd)
    return ca.solve(R.T @ M @ R, R.T @ force)


@lru_cache(maxsize=4)
def casadi_model(branch: int = 1) -> CasadiModel:
    """The CasADi functions of the reduced model on ``branch`` (built once per branch).

    Parameters
    ----------
    branch : {1, -1}
        Assembly branch, as in :class:`sipfbm.SIPFBM`.

    Returns
    -------
    CasadiModel

    Raises
    ------
    SettingsError
        ``branch`` not +1 or -1.
    OptionalDependencyError
        CasADi is not installed.
    """
    if branch not in (1, -1):
        raise SettingsError(f"branch must be +1 or -1, got {branch!r}", ("branch",))
    ca = require_casadi("the CasADi model")
    from . import _casadi_generated as gen

    z = ca.SX.sym("z", S.N_STATE)
    tau = ca.SX.sym("tau", S.N_INPUT)
    p = ca.SX.sym("p", 18)
    zdot = ca.vertcat(z[S.VEL], _accelerations(ca, gen, z, tau, p, branch))
    f = ca.Function("f", [z, tau, p], [zdot], ["z", "tau", "p"], ["zdot"])
    jac = ca.Function("jacobians", [z, tau, p], [ca.jacobian(zdot, z), ca.jacobian(zdot, tau)],
                      ["z", "tau", "p"], ["A", "B"])
    rho, rhod, _ = _full_coordinates(ca, gen, z, p, branch)
    psi1 = rho[S.RHO_Q1] + rho[S.RHO_BETA1]
    psi2 = rho[S.RHO_Q2] + rho[S.RHO_BETA2]
    m = ca.vertcat(ca.sin(rho[S.RHO_BETA1]), ca.sin(rho[S.RHO_BETA2]), branch * ca.sin(psi2 - psi1))
    measures = ca.Function("measures", [z, p], [m], ["z", "p"], ["m"])
    base = ca.Function("base", [z, p], [ca.vertcat(*gen.base_position(rho, p)[0])], ["z", "p"], ["xb_yb"])
    k, u = gen.energy(rho, rhod, p)[0]
    energy = ca.Function("energy", [z, p], [k + u], ["z", "p"], ["E"])
    return CasadiModel(f, jac, measures, base, energy, int(branch))


def rk4_step(model: CasadiModel, substeps: int = 1):
    """One zero-order-hold interval of ``h`` s by ``substeps`` classic RK4 steps, as a CasADi function.

    Parameters
    ----------
    model : CasadiModel
    substeps : int
        RK4 steps per interval (>= 1).

    Returns
    -------
    casadi.Function
        ``F(z (8), tau (2), p (18), h) -> z_next (8)``, tau held over the interval.
    """
    ca = require_casadi("the CasADi model")
    z = ca.SX.sym("z", S.N_STATE)
    tau = ca.SX.sym("tau", S.N_INPUT)
    p = ca.SX.sym("p", 18)
    h = ca.SX.sym("h")
    dt = h / substeps
    x = z
    for _ in range(int(substeps)):
        k1 = model.f(x, tau, p)
        k2 = model.f(x + dt / 2 * k1, tau, p)
        k3 = model.f(x + dt / 2 * k2, tau, p)
        k4 = model.f(x + dt * k3, tau, p)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [z, tau, p, h], [x], ["z", "tau", "p", "h"], ["z_next"])


#: What the CasADi model serves, for the refusal of a rig it does not describe.
USERS = "plan, TVLQR and the NMPC (the CasADi model of Table 1's terms)"


def parameter_vector(params: Parameters) -> np.ndarray:
    """``params.as_array()`` for the CasADi model, refusing a rig with terms the model does not carry.

    The CasADi model is generated from Table 1's terms only; a rig with friction, rotor inertia or an
    actuator lag would otherwise be planned and controlled as if it had none.

    Parameters
    ----------
    params : Parameters

    Returns
    -------
    numpy.ndarray, shape (18,)

    Raises
    ------
    ParameterError
        Naming the first extension that is not zero (``exc.names`` holds them all).
    """
    params.require_table_model(USERS)
    return params.as_array()


def linearize(z, tau, params: Parameters | None = None, branch: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A = df/dz, B = df/dtau at (z, tau) by CasADi's AD (any state, not only equilibria).

    Parameters
    ----------
    z : array_like, shape (8,)
        State, :mod:`sipfbm.state`.
    tau : array_like, shape (2,)
        Torques, N m.
    params : Parameters, optional
        Default Table 1; a rig with friction, rotors or a lag is refused (:func:`parameter_vector`).
    branch : {1, -1}

    Returns
    -------
    A : numpy.ndarray, shape (8, 8)
    B : numpy.ndarray, shape (8, 2)
    """
    p = parameter_vector(params or Parameters())
    A, B = casadi_model(branch).jacobians(np.asarray(z, float), np.asarray(tau, float), p)
    return np.array(A), np.array(B)
