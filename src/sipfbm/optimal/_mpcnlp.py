"""The full NMPC's multiple-shooting NLP, solved by IPOPT with a warm start (see :mod:`sipfbm.optimal.nmpc`)."""

from __future__ import annotations

import numpy as np

from sipfbm.core import state as S
from sipfbm.optimal.deps import call_solver, require_casadi
from sipfbm.model.casadi_form import model_for, rk4_step

_NX, _NU = S.N_STATE, S.N_INPUT
#: IPOPT statuses whose solution is used.
USABLE = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class FullNMPC:
    """IPOPT on the horizon's NLP; parameters ``[y, z_ref]``; warm-started from the last solution.

    Parameters
    ----------
    options : NMPCOptions
    branch : int
    p : numpy.ndarray, shape (18,) or (34,)
    Q, G, P : numpy.ndarray
        Stage and terminal weights.
    """

    def __init__(self, options, branch: int, p: np.ndarray, Q, G, P) -> None:
        ca = require_casadi("NMPC")
        n, h = options.horizon, options.period
        model = model_for(p, branch)
        F = rk4_step(model, options.substeps)
        X = ca.MX.sym("X", _NX, n + 1)
        U = ca.MX.sym("U", _NU, n)
        par = ca.MX.sym("par", 2 * _NX)
        y, ref = par[:_NX], par[_NX:]
        ends = F.map(n)(X[:, :n], U, ca.repmat(ca.DM(p), 1, n), h)
        meas = model.measures.map(n)(X[:, 1:], ca.repmat(ca.DM(p), 1, n))
        E = X - ca.repmat(ref, 1, n + 1)
        cost = sum(ca.bilin(ca.DM(Q), E[:, k], E[:, k]) + ca.bilin(ca.DM(G), U[:, k], U[:, k]) for k in range(n))
        cost += ca.bilin(ca.DM(P), E[:, n], E[:, n])
        g = ca.vertcat(X[:, 0] - y, ca.vec(ends - X[:, 1:]), ca.vec(meas))
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": 100, "tol": 1e-6, "warm_start_init_point": "yes",
                 "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-4}
        self.solver = ca.nlpsol("nmpc", "ipopt", {"x": w, "p": par, "f": cost, "g": g},
                                {"ipopt": ipopt, "print_time": False, "expand": True})
        self.n = n
        zlo = np.full((_NX, n + 1), -np.inf)
        for i in (S.PHI, S.THETA):
            zlo[i, 1:] = -options.tilt_limit
        ulo = np.full((_NU, n), -options.tau_limit)
        self.lbx = np.concatenate([zlo.ravel(order="F"), ulo.ravel(order="F")])
        self.ubx = -self.lbx
        ng = _NX * (n + 1)
        self.lbg = np.concatenate([np.zeros(ng), np.full(3 * n, options.margin)])
        self.ubg = np.concatenate([np.zeros(ng), np.full(3 * n, np.inf)])
        self.reset()

    def reset(self) -> None:
        """Forget the duals of the last solve."""
        self._lam_x = None
        self._lam_g = None

    def solve(self, y: np.ndarray, z_ref: np.ndarray, xbar: np.ndarray, ubar: np.ndarray):
        """Solve from ``y``; returns the solution ``(X (N+1, 8), U (N, 2))``, or None if IPOPT failed.

        Parameters
        ----------
        y, z_ref : numpy.ndarray, shape (8,)
        xbar, ubar : numpy.ndarray
            The initial guess, (N + 1, 8) and (N, 2).
        """
        x0 = np.concatenate([xbar.ravel(), ubar.ravel()])
        args = {"x0": np.clip(x0, self.lbx, self.ubx), "p": np.concatenate([y, z_ref]), "lbx": self.lbx,
                "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if self._lam_x is not None:
            args.update(lam_x0=self._lam_x, lam_g0=self._lam_g)
        sol = call_solver(self.solver, **args)
        if self.solver.stats()["return_status"] not in USABLE:
            self.reset()
            return None
        self._lam_x, self._lam_g = sol["lam_x"], sol["lam_g"]
        x = np.array(sol["x"]).ravel()
        nz = _NX * (self.n + 1)
        return x[:nz].reshape((self.n + 1, _NX)), x[nz:].reshape((self.n, _NU))
