"""One real-time iteration (Gauss-Newton SQP step) of the multiple-shooting NMPC, condensed to a dense QP.

At the guess ``(xbar_0..N, ubar_0..N-1)``, CasADi gives for every interval the
end ``F(xbar_k, ubar_k)`` of its RK4 steps and its Jacobians ``A_k, B_k``, and
at every node the singularity measures and their Jacobians (one mapped call
each). With ``dx_0 = y - xbar_0`` fixed by the measurement, the linearized
shooting equations ``dx_{k+1} = A_k dx_k + B_k du_k + d_k`` (``d_k`` the
defect) are eliminated (condensing): ``dx = S_0 dx_0 + S_u du + s``. The cost
is quadratic (Q, G per interval, the discrete LQR's P at the end), so its
Gauss-Newton Hessian is exact; the QP in ``du`` (2 N variables) has the torque
bounds as boxes and the tilt and singularity-margin constraints of nodes
1..N as linear rows. It is solved by qpOASES (dense).

**Soft state constraints.** With a noisy or quantized measurement the predicted
states can violate the tilt or margin rows whatever the torques do, and the QP
has no solution. With a penalty ``rho`` each node ``k`` gets a slack
``s_k >= 0`` that relaxes all of its rows (``lb - s_k <= a du <= ub + s_k``)
at the cost ``rho s_k + (eps / 2) s_k^2`` (an exact penalty: for ``rho`` above
the rows' multipliers the solution is the hard one whenever that exists), so
the QP always has one. The torque bounds stay hard.
"""

from __future__ import annotations

import numpy as np

from sipfbm.core import state as S
from sipfbm.optimal.deps import native_output_dropped, require_casadi
from sipfbm.model.casadi_form import model_for, rk4_step

_NX, _NU, _NM = S.N_STATE, S.N_INPUT, 3


class RTIStep:
    """The CasADi functions and the QP solver of one horizon, built once.

    Parameters
    ----------
    n : int
        Shooting intervals.
    h : float
        Interval, s.
    substeps : int
        RK4 steps per interval.
    branch : int
    p : numpy.ndarray, shape (18,) or (34,)
        The CasADi model's parameters (:func:`sipfbm.model.casadi_form.parameter_vector`).
    compile : bool
        Compile the linearization to C (cached, :mod:`sipfbm.optimal._compile`); else CasADi's VM.
    soft : bool
        Size the QP for soft state constraints (:func:`soften`).

    Attributes
    ----------
    compiled : bool
        Whether the linearization runs compiled.
    """

    def __init__(self, n: int, h: float, substeps: int, branch: int, p: np.ndarray, compile: bool = True,
                 soft: bool = True) -> None:
        ca = require_casadi("NMPC")
        from sipfbm.optimal._compile import compiled

        model = model_for(p, branch)
        F = rk4_step(model, substeps)
        z, u = ca.SX.sym("z", _NX), ca.SX.sym("u", _NU)
        x = F(z, u, p, h)
        interval = ca.Function("interval", [z, u], [x, ca.jacobian(x, z), ca.jacobian(x, u)])
        m = model.measures(z, p)
        node = ca.Function("node", [z], [m, ca.jacobian(m, z)])
        X, U = ca.MX.sym("X", _NX, n + 1), ca.MX.sym("U", _NU, n)
        ends, A, B = interval.map(n)(X[:, :n], U)
        meas, C = node.map(n)(X[:, 1:])
        lin = ca.Function("sipfbm_rti_linearize", [X, U], [ends, A, B, meas, C])
        self.lin, self.compiled = compiled(lin, enabled=compile)
        self.n, self.soft = n, bool(soft)
        nvar, nrow = qp_size(n, self.soft)
        H = ca.Sparsity.dense(nvar, nvar)
        A = ca.Sparsity.dense(nrow, nvar)
        with native_output_dropped():  # qpOASES's notice, printed whenever a solver is made
            self.qp = ca.conic("rti_qp", "qpoases", {"h": H, "a": A},
                               {"printLevel": "none", "error_on_fail": False, "sparse": False})

    def linearize(self, xbar: np.ndarray, ubar: np.ndarray):
        """Interval ends (N, 8), A (N, 8, 8), B (N, 8, 2); node measures (N, 3) and Jacobians (N, 3, 8) at 1..N.

        Parameters
        ----------
        xbar : numpy.ndarray, shape (N + 1, 8)
        ubar : numpy.ndarray, shape (N, 2)
        """
        n = self.n
        Fk, A, B, m, C = self.lin(xbar.T, ubar.T)
        Fk = np.array(Fk).T
        A = np.array(A).reshape((_NX, n, _NX)).transpose(1, 0, 2)
        B = np.array(B).reshape((_NX, n, _NU)).transpose(1, 0, 2)
        m = np.array(m).T
        C = np.array(C).reshape((_NM, n, _NX)).transpose(1, 0, 2)
        return Fk, A, B, m, C


def condense(dx0: np.ndarray, Fk, A, B, xbar) -> tuple[np.ndarray, np.ndarray]:
    """``dx_k = c_k + S_k du`` for k = 1..N: offsets c (N, 8) and sensitivities S (N, 8, 2N).

    Parameters
    ----------
    dx0 : numpy.ndarray, shape (8,)
    Fk, A, B, xbar : as :meth:`RTIStep.linearize` and the guess.
    """
    n = A.shape[0]
    c = np.empty((n, _NX))
    Su = np.zeros((n, _NX, _NU * n))
    prev_c, prev_S = dx0, np.zeros((_NX, _NU * n))
    for k in range(n):
        c[k] = A[k] @ prev_c + Fk[k] - xbar[k + 1]
        Su[k] = A[k] @ prev_S
        Su[k][:, _NU * k: _NU * (k + 1)] += B[k]
        prev_c, prev_S = c[k], Su[k]
    return c, Su


#: The slack's quadratic weight beside its penalty ``rho`` (keeps the QP's Hessian definite).
SLACK_QUADRATIC = 1e-3


def qp_size(n: int, soft: bool) -> tuple[int, int]:
    """Variables and rows of the QP of ``n`` intervals: ``2n`` torques (+ ``n`` slacks), ``5n`` rows (``7n``).

    Parameters
    ----------
    n : int
        Intervals.
    soft : bool
        With the slacks of :func:`soften`.

    Returns
    -------
    (int, int)
    """
    return (_NU * n + n, n * (_NM + 4)) if soft else (_NU * n, n * (_NM + 2))


def soften(qp: dict, n: int, penalty: float) -> dict:
    """The QP of :func:`qp_matrices` with one slack per node relaxing all that node's state rows.

    Parameters
    ----------
    qp : dict
        From :func:`qp_matrices` (its rows: ``3n`` margin rows, node by node, then ``2n`` tilt rows).
    n : int
        Intervals.
    penalty : float
        ``rho``, the cost of a unit of slack (the objective's units per unit of constraint).

    Returns
    -------
    dict
        The same keys; variables ``[du (2n), s (n)]``, rows: the margins (``a du + s_k >= lb``), the
        tilts' lower (``a du + s_k >= lb``) and upper (``a du - s_k <= ub``) sides.
    """
    nu = _NU * n
    node_m = np.repeat(np.arange(n), _NM)  # the node of each margin row
    node_t = np.repeat(np.arange(n), 2)    # and of each tilt row
    A_m, A_t = qp["a"][: n * _NM], qp["a"][n * _NM:]
    S_m, S_t = np.zeros((n * _NM, n)), np.zeros((2 * n, n))
    S_m[np.arange(n * _NM), node_m] = 1.0
    S_t[np.arange(2 * n), node_t] = 1.0
    a = np.block([[A_m, S_m], [A_t, S_t], [A_t, -S_t]])
    inf_m, inf_t = np.full(n * _NM, np.inf), np.full(2 * n, np.inf)
    lb_t, ub_t = qp["lba"][n * _NM:], qp["uba"][n * _NM:]
    H = np.zeros((nu + n, nu + n))
    H[:nu, :nu] = qp["h"]
    H[nu:, nu:] = SLACK_QUADRATIC * np.eye(n)
    return {"h": H, "g": np.concatenate([qp["g"], np.full(n, float(penalty))]), "a": a,
            "lba": np.concatenate([qp["lba"][: n * _NM], lb_t, -inf_t]),
            "uba": np.concatenate([inf_m, inf_t, ub_t]),
            "lbx": np.concatenate([qp["lbx"], np.zeros(n)]), "ubx": np.concatenate([qp["ubx"], np.full(n, np.inf)])}


def qp_matrices(c, Su, xbar, ubar, z_ref, Q, G, P, m, C, limits) -> dict:
    """The dense QP ``min 1/2 du' H du + g' du, lba <= A du <= uba, lbx <= du <= ubx``.

    Parameters
    ----------
    c, Su : from :func:`condense`.
    xbar, ubar : the guess.
    z_ref : numpy.ndarray, shape (8,)
    Q, G, P : numpy.ndarray
        Stage state and input weights and the terminal weight.
    m, C : node measures and their Jacobians at 1..N.
    limits : (tau_limit, tilt_limit, margin)
    """
    n = Su.shape[0]
    tau_limit, tilt_limit, margin = limits
    e = xbar[1:] + c - z_ref  # state errors at 1..N when du = 0
    W = np.broadcast_to(Q, (n, _NX, _NX)).copy()
    W[-1] = P
    WS = W @ Su  # (n, 8, 2n)
    H = np.einsum("kia,kib->ab", Su, WS) + np.kron(np.eye(n), G)
    g = np.einsum("kia,ki->a", WS, e) + (ubar @ G).ravel()
    tilt = [S.PHI, S.THETA]
    A_rows = np.concatenate([(C @ Su).reshape(n * _NM, -1), Su[:, tilt, :].reshape(n * 2, -1)])
    lo_m = (margin - m - np.einsum("kij,kj->ki", C, c)).ravel()
    x_t = (xbar[1:] + c)[:, tilt].ravel()
    lba = np.concatenate([lo_m, -tilt_limit - x_t])
    uba = np.concatenate([np.full(n * _NM, np.inf), tilt_limit - x_t])
    lbx = (-tau_limit - ubar).ravel()
    ubx = (tau_limit - ubar).ravel()
    return {"h": 0.5 * (H + H.T), "g": g, "a": A_rows, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx}
