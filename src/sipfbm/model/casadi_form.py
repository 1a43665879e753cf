"""The reduced SIP+FBM model (13) as CasADi functions, built from the generated expressions.

``f(z, tau, p) -> zdot`` is the same model as :meth:`sipfbm.SIPFBM.forward_dynamics`
(``tests/optimal/test_model.py`` compares them to 1e-12 at random states): the
passive angles are the closed form of ``casadi_generated.passive_angles`` on
the model's assembly branch, ``rhod = R qd``, and

.. math::

    \\bar M \\ddot q = R^T (\\tau_\\rho - C \\dot\\rho - g - M \\dot R \\dot q),
    \\qquad \\bar M = R^T M R,

solved symbolically (4 x 4). Derivatives are CasADi's AD.

State ``z`` (8,) and input ``tau`` (2,) as in :mod:`sipfbm.core.state`; ``p`` is
:func:`parameter_vector`: :meth:`sipfbm.Parameters.as_array` (18,) for Table 1's model, followed by
:meth:`sipfbm.Parameters.extensions` (34 in all) for a rig with friction or rotor inertia. The
extended model adds the generated ``extension_terms`` (the same SymPy source as the numeric
model's): the rotors to M's diagonal at q1, q2 and the joint friction to the generalized forces at
rho. Table 1's rigs get the 18-parameter functions, which compute none of it. An actuator lag
(``T_act``) is a state of the rig, not a term of the mechanics: the CasADi model refuses it by name.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import COULOMB_NAMES, EXTENSION_NAMES, PARAM_NAMES, ROTOR_NAMES, VISCOUS_NAMES, Parameters
from sipfbm.core.extras import require

#: Length of ``p`` for Table 1's model and for the extended one (``as_array()`` then ``extensions()``).
N_TABLE: int = len(PARAM_NAMES)
N_EXTENDED: int = len(PARAM_NAMES) + len(EXTENSION_NAMES) + 1
#: The extensions the CasADi model carries (all but the actuator lag).
CARRIED = VISCOUS_NAMES + COULOMB_NAMES + ROTOR_NAMES


class CasadiModel(NamedTuple):
    """CasADi functions of the reduced model on one assembly branch (all on ``casadi.SX``).

    Attributes
    ----------
    f : casadi.Function
        ``f(z (8), tau (2), p (n_p)) -> zdot (8)``: ``[qd, qdd]``, rad/s and rad/s^2.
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
    n_p : int
        Length of ``p``: :data:`N_TABLE` (Table 1's terms) or :data:`N_EXTENDED` (with friction and rotors).
    """

    f: Any
    jacobians: Any
    measures: Any
    base: Any
    energy: Any
    branch: int
    n_p: int = N_TABLE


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


def _accelerations(ca, gen, z, tau, p, x, branch: int):
    """qdd (4) of the reduced model; ``x`` the extensions (16) or None for Table 1's terms only."""
    rho, rhod, R = _full_coordinates(ca, gen, z, p, branch)
    Mf, crhod, gvec, rdot_qd = gen.forward_terms(rho, rhod, p)
    M = _matrix(ca, Mf, S.N_RHO, S.N_RHO)
    tau_rho = [0] * S.N_RHO
    for col, qi in enumerate(S.ACTUATED):
        tau_rho[S.RHO_OF_Q[qi]] = tau[col]
    force = ca.vertcat(*tau_rho) - ca.vertcat(*crhod) - ca.vertcat(*gvec)
    if x is not None:
        friction, diagonal = gen.extension_terms(rhod, x)
        force = force + ca.vertcat(*friction)
        M = M + ca.diag(ca.vertcat(*diagonal))
    force = force - M @ ca.vertcat(*rdot_qd)
    return ca.solve(R.T @ M @ R, R.T @ force)


@lru_cache(maxsize=8)
def casadi_model(branch: int = 1, extended: bool = False) -> CasadiModel:
    """The CasADi functions of the reduced model on ``branch`` (built once per branch and form).

    Parameters
    ----------
    branch : {1, -1}
        Assembly branch, as in :class:`sipfbm.SIPFBM`.
    extended : bool
        With the friction and rotor terms (``p`` of :data:`N_EXTENDED`); else Table 1's (``p`` of
        :data:`N_TABLE`).

    Returns
    -------
    CasadiModel

    Raises
    ------
    SettingsError
        ``branch`` not +1 or -1.
    MissingExtraError
        CasADi is not installed.
    """
    if branch not in (1, -1):
        raise SettingsError(f"branch must be +1 or -1, got {branch!r}", ("branch",))
    ca = require("casadi", extra="optimal", purpose="the CasADi model", dist="CasADi")
    from sipfbm.model import casadi_generated as gen

    z = ca.SX.sym("z", S.N_STATE)
    tau = ca.SX.sym("tau", S.N_INPUT)
    n_p = N_EXTENDED if extended else N_TABLE
    p_all = ca.SX.sym("p", n_p)  # every function takes the whole p; the mechanics read its first 18
    p, x = (p_all[:N_TABLE], p_all[N_TABLE:]) if extended else (p_all, None)
    zdot = ca.vertcat(z[S.VEL], _accelerations(ca, gen, z, tau, p, x, branch))
    f = ca.Function("f", [z, tau, p_all], [zdot], ["z", "tau", "p"], ["zdot"])
    jac = ca.Function("jacobians", [z, tau, p_all], [ca.jacobian(zdot, z), ca.jacobian(zdot, tau)],
                      ["z", "tau", "p"], ["A", "B"])
    rho, rhod, _ = _full_coordinates(ca, gen, z, p, branch)
    psi1 = rho[S.RHO_Q1] + rho[S.RHO_BETA1]
    psi2 = rho[S.RHO_Q2] + rho[S.RHO_BETA2]
    m = ca.vertcat(ca.sin(rho[S.RHO_BETA1]), ca.sin(rho[S.RHO_BETA2]), branch * ca.sin(psi2 - psi1))
    measures = ca.Function("measures", [z, p_all], [m], ["z", "p"], ["m"])
    base = ca.Function("base", [z, p_all], [ca.vertcat(*gen.base_position(rho, p)[0])], ["z", "p"], ["xb_yb"])
    k, u = gen.energy(rho, rhod, p)[0]
    if extended:  # the rotors' kinetic energy (the friction dissipates: it has none)
        _, diagonal = gen.extension_terms(rhod, x)
        k = k + sum(diagonal[i] * rhod[i] ** 2 for i in range(S.N_RHO)) / 2
    energy = ca.Function("energy", [z, p_all], [k + u], ["z", "p"], ["E"])
    return CasadiModel(f, jac, measures, base, energy, int(branch), n_p)


def model_for(p, branch: int = 1) -> CasadiModel:
    """:func:`casadi_model` of the form ``p`` (from :func:`parameter_vector`) was made for.

    Parameters
    ----------
    p : array_like, shape (18,) or (34,)
    branch : {1, -1}

    Returns
    -------
    CasadiModel
    """
    return casadi_model(branch, extended=len(p) == N_EXTENDED)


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
        ``F(z (8), tau (2), p (model.n_p), h) -> z_next (8)``, tau held over the interval.
    """
    ca = require("casadi", extra="optimal", purpose="the CasADi model", dist="CasADi")
    z = ca.SX.sym("z", S.N_STATE)
    tau = ca.SX.sym("tau", S.N_INPUT)
    p = ca.SX.sym("p", model.n_p)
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
USERS = "plan, TVLQR and the NMPC (the CasADi model, which has no actuator lag state)"


def parameter_vector(params: Parameters) -> np.ndarray:
    """The CasADi model's ``p`` for a rig, refusing a term the model does not carry.

    Table 1's rig (no extension) gets ``params.as_array()`` (18,), so its functions compute no
    friction or rotor term; a rig with friction or rotor inertia gets ``as_array()`` then
    ``extensions()`` (34,), the extended functions' ``p``. An actuator lag is refused: it would be
    planned and controlled as if the torque were applied at once.

    Parameters
    ----------
    params : Parameters

    Returns
    -------
    numpy.ndarray, shape (18,) or (34,)

    Raises
    ------
    ParameterError
        ``T_act`` is not zero (``exc.names`` holds it).
    """
    params.require_table_model(USERS, allow=CARRIED)
    if not params.extended:
        return params.as_array()
    return np.concatenate([params.as_array(), params.extensions()])


def parameters_of(p) -> Parameters:
    """The rig a CasADi parameter vector describes: the inverse of :func:`parameter_vector`.

    Parameters
    ----------
    p : array_like, shape (18,) or (34,)
        Table 1's fields (the extensions then default: zero), or every field in the dataclass's order.

    Returns
    -------
    Parameters

    Raises
    ------
    ParameterError
        A value the dataclass refuses.
    SettingsError
        ``p`` of another length.
    """
    values = [float(v) for v in np.asarray(p, dtype=float).ravel()]
    if len(values) not in (N_TABLE, N_EXTENDED):
        raise SettingsError(f"a parameter vector has {N_TABLE} or {N_EXTENDED} entries, got {len(values)}", ("params",))
    return Parameters(**dict(zip(Parameters.__dataclass_fields__, values)))


def linearize(z, tau, params: Parameters | None = None, branch: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A = df/dz, B = df/dtau at (z, tau) by CasADi's AD (any state, not only equilibria).

    Parameters
    ----------
    z : array_like, shape (8,)
        State, :mod:`sipfbm.core.state`.
    tau : array_like, shape (2,)
        Torques, N m.
    params : Parameters, optional
        Default Table 1; friction and rotors included, an actuator lag refused (:func:`parameter_vector`).
    branch : {1, -1}

    Returns
    -------
    A : numpy.ndarray, shape (8, 8)
    B : numpy.ndarray, shape (8, 2)
    """
    p = parameter_vector(params or Parameters())
    A, B = model_for(p, branch).jacobians(np.asarray(z, float), np.asarray(tau, float), p)
    return np.array(A), np.array(B)
