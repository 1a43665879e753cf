"""The multiple-shooting NLP of :mod:`sipfbm.optimal.plan`, built once per discretization and solved by IPOPT.

Decision variables ``w = [vec(Z) (8 (N+1)), vec(U) (2 N), T]``; constraints
``g = [defects (8 N), measures (3 (N+1))]``; the rig's parameters are the NLP's
parameter vector, the limits and boundary states its bounds, so one solver
serves every request of the same ``(objective, N, substeps, branch)``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sipfbm.core import state as S
from sipfbm.optimal.deps import call_solver, require_casadi
from sipfbm.model.casadi_form import N_EXTENDED, casadi_model, rk4_step

_NX = S.N_STATE
_NU = S.N_INPUT
_NM = 3  # singularity measures


@lru_cache(maxsize=8)
def _solver(objective: str, n: int, substeps: int, branch: int, n_p: int, ipopt_items: tuple):
    ca = require_casadi("trajectory optimization")
    from sipfbm.optimal.plan_options import TIME_EFFORT_WEIGHT

    model = casadi_model(branch, extended=n_p == N_EXTENDED)
    F = rk4_step(model, substeps).map(n)
    Z = ca.MX.sym("Z", _NX, n + 1)
    U = ca.MX.sym("U", _NU, n)
    T = ca.MX.sym("T")
    p = ca.MX.sym("p", n_p)
    h = T / n
    defects = F(Z[:, :n], U, ca.repmat(p, 1, n), ca.repmat(h, 1, n)) - Z[:, 1:]
    measures = model.measures.map(n + 1)(Z, ca.repmat(p, 1, n + 1))
    effort = ca.sumsqr(U) * h
    cost = effort if objective == "effort" else T + TIME_EFFORT_WEIGHT * effort
    w = ca.vertcat(ca.vec(Z), ca.vec(U), T)
    g = ca.vertcat(ca.vec(defects), ca.vec(measures))
    opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-8, **dict(ipopt_items)},
            "print_time": False}
    return ca.nlpsol("plan", "ipopt", {"x": w, "p": p, "f": cost, "g": g}, opts)


def _bounds(z0, zN, options, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    inf = np.inf
    zlo = np.full((_NX, n + 1), -inf)
    zhi = np.full((_NX, n + 1), inf)
    for i in (S.PHI, S.THETA):
        zlo[i], zhi[i] = -options.tilt_limit, options.tilt_limit
    zlo[:, 0] = zhi[:, 0] = z0
    zlo[:, n] = zhi[:, n] = zN
    ulo = np.full((_NU, n), -options.tau_limit)
    if options.objective == "effort":
        tlo = thi = options.duration
    else:
        tlo, thi = options.t_min, options.t_max
    lbx = np.concatenate([zlo.ravel(order="F"), ulo.ravel(order="F"), [tlo]])
    ubx = np.concatenate([zhi.ravel(order="F"), -ulo.ravel(order="F"), [thi]])
    lbg = np.concatenate([np.zeros(_NX * n), np.full(_NM * (n + 1), options.margin)])
    ubg = np.concatenate([np.zeros(_NX * n), np.full(_NM * (n + 1), inf)])
    return lbx, ubx, lbg, ubg


def solve(z0, zN, guess, p, options, branch: int, ipopt_options: dict) -> dict:
    """Solve one planning request; returns the solution arrays and IPOPT's status.

    Parameters
    ----------
    z0, zN : numpy.ndarray, shape (8,)
        Boundary states.
    guess : (numpy.ndarray (N + 1, 8), numpy.ndarray (N, 2))
        Initial guess of the node states and torques.
    p : numpy.ndarray, shape (18,) or (34,)
        The CasADi model's parameters (:func:`sipfbm.model.casadi_form.parameter_vector`).
    options : PlanOptions
    branch : int
    ipopt_options : dict
        Extra IPOPT options.

    Returns
    -------
    dict
        ``z`` (N + 1, 8), ``tau`` (N, 2), ``T`` (s), ``cost``, ``status`` (str), ``iterations``.
    """
    n = options.intervals
    solver = _solver(options.objective, n, options.substeps, branch, len(p), tuple(sorted(ipopt_options.items())))
    lbx, ubx, lbg, ubg = _bounds(z0, zN, options, n)
    zg, ug = guess
    x0 = np.concatenate([zg.T.ravel(order="F"), ug.T.ravel(order="F"), [options.duration]])
    x0 = np.clip(x0, lbx, ubx)
    sol = call_solver(solver, x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    x = np.array(sol["x"]).ravel()
    nz = _NX * (n + 1)
    Z = x[:nz].reshape((n + 1, _NX))
    U = x[nz: nz + _NU * n].reshape((n, _NU))
    return {"z": Z, "tau": U, "T": float(x[-1]), "cost": float(sol["f"]), "status": str(stats["return_status"]),
            "iterations": int(stats.get("iter_count", 0))}
