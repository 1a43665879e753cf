r"""Gain scheduling over the workspace, and the controllers that track a reference.

**The schedule.** The linearization of the SIP+FBM is exact at every upright equilibrium
(:func:`sipfbm.model.linearization.linearize`), and it changes across the workspace: the five-bar's inertia seen
at the base and the base Jacobian vary with the base position. :func:`design_schedule` designs an LQR
(continuous, or discrete on the ZOH model at ``dt``) at each node of a rectangular grid in
``(xb, yb)`` where the five-bar assembles in the working mode with some margin from its
singularities, and :class:`GainSchedule` interpolates each gain entry between the nodes with a piecewise-cubic,
continuously differentiable interpolant on their triangulation (SciPy's Clough-Tocher): it equals
the direct design at every node and is smooth in between. Queries outside the triangles of the nodes
are refused (:meth:`GainSchedule.gain`); the tracking controller designs directly at the few points
of a reference beyond the outermost nodes (a band of a few mm at the workspace's edge, where the
curved boundary passes between grid nodes).

Why not a bicubic spline on the full rectangle: the gains grow steeply toward the serial
singularities at the edge of the workspace (``k13`` goes from -5 at the square to -28 at 2 mm
from the reach of leg 1), and a tensor-product spline needs values at the grid nodes outside the
workspace too; filled with the nearest design's, it overshoots in the cells at the edge, and the
interpolated gain at (210, 134) mm (serial measure 0.38) was unstable (largest closed-loop real part
+3.0 1/s). The triangulated interpolant uses designed nodes only; on a 13 x 13 grid it was stable at
every one of the 1851 test points of the region references may use that it covers (largest real part
-1.6 1/s; the test suite checks a sample). Adding nodes on the margin's contour, to reach the edge,
made it worse (skinny triangles next to steep gains: real parts up to +500 1/s), so it does not.

A schedule records the parameters of the rig it was designed for; :meth:`GainSchedule.load` refuses
to hand it to another rig.

**The controllers.** :class:`TrackingController` follows a *plan*: any object with
``at(t) -> (z_ref (8,), tau_ff (2,))``, e.g. a :class:`sipfbm.tracking.feedforward.Feedforward` or a
:class:`MovingSetPoint`, with

.. math::

    \tau = \tau_{ff}(t) - K(t) \, (y - z_{ref}(t)),

``K(t)`` fixed, or from a schedule at the plan's base position. :class:`ScheduledLQRController` is
the scheduled regulator to one set point. Both are controllers of :mod:`sipfbm.control.controllers`
(``reset()``, ``__call__(t, y)``): :func:`sipfbm.simulate` and the real-time loop call them alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import real
from sipfbm.core.errors import KinematicsError, SettingsError
from sipfbm.core.params import PARAM_NAMES, Parameters
from sipfbm.control.controllers import BaseController
from sipfbm.core.checks import real_array
from sipfbm.control.lqr import PAPER_G, PAPER_Q, dlqr, lqr

__all__ = ["DESIGN_MARGIN", "GainSchedule", "MovingSetPoint", "ScheduleError", "ScheduledLQRController",
           "TrackingController", "design_schedule", "workspace_bounds"]

#: Singularity margin of the schedule's nodes (a quarter of that of references, so that nodes exist
#: around as much of the region references may use as a rectangular grid can reach).
DESIGN_MARGIN = 0.05
#: Default number of grid nodes per axis.
DEFAULT_GRID = 17
#: Format version of a saved schedule.
FORMAT_VERSION = 1
#: Largest schedule file, bytes.
MAX_NPZ_BYTES = 64 << 20


class ScheduleError(SettingsError):
    """A schedule that cannot be designed, read, or used for this rig or this point.

    Parameters
    ----------
    message : str
        One line saying what and where.
    settings : tuple of str
        The settings at fault (``("schedule",)``, ``("grid",)``, ``("bounds",)``).
    """


def workspace_bounds(params: Parameters) -> tuple[float, float, float, float]:
    """The box ``(x_min, x_max, y_min, y_max)``, m, of the upper (``yb >= 0``) reachable workspace.

    Parameters
    ----------
    params : Parameters
        Uses ``L``: the workspace of the five-bar is the lens of the disks of radius ``2 L`` about the
        base joints ``(0, 0)`` and ``(2 L, 0)``; its upper half spans ``x`` in ``[0, 2 L]`` and ``y``
        in ``[0, sqrt(3) L]``.
    """
    L = params.L
    return 0.0, 2.0 * L, 0.0, math.sqrt(3.0) * L


def _feasible(params: Parameters, x, y, mode: str, branch: int, margin: float) -> np.ndarray:
    """Whether each base position assembles in ``mode`` on ``branch`` with both singularity measures >= margin."""
    from sipfbm.model import kinematics as kin

    x, y = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float)))
    out = np.zeros(x.shape, dtype=bool)
    reach = np.asarray(kin.is_reachable(x, y, params)) & (np.hypot(x, y) > 1e-6) & (np.hypot(x - 2 * params.L, y) > 1e-6)
    if not reach.any():
        return out
    q1, q2 = kin.inverse(x[reach], y[reach], params, mode=mode)
    ok = np.zeros(q1.shape, dtype=bool)
    for k in range(q1.size):
        try:
            if kin.branch_of(q1[k], q2[k], x[reach][k], y[reach][k], params) != branch:
                continue
            sm = kin.singularity_measure(q1[k], q2[k], params, branch=branch)
        except KinematicsError:
            continue
        ok[k] = min(sm.serial, sm.parallel) >= margin
    out[reach] = ok
    return out


def _node_design(model, xb: float, yb: float, mode: str, dt, Q, G):
    """The LQR design at the upright equilibrium with the base at (xb, yb)."""
    from sipfbm.model import kinematics as kin

    q1, q2 = kin.inverse(xb, yb, model.params, mode=mode)
    z_eq = S.upright_state(q1, q2)
    A, B = model.linearize(z_eq)
    return lqr(A, B, Q, G, z_eq=z_eq) if dt is None else dlqr(A, B, dt, Q, G, z_eq=z_eq)


@dataclass(frozen=True, eq=False)
class GainSchedule:
    """LQR gains at upright equilibria over ``(xb, yb)``, interpolated smoothly (C1) between them.

    The nodes are those of a rectangular grid inside the workspace's margin. Each gain entry is
    interpolated by SciPy's ``CloughTocher2DInterpolator`` (piecewise cubic, continuously differentiable,
    exact at the nodes) on the Delaunay triangulation of the nodes; triangles with an edge longer than
    1.5 grid diagonals (bridging a gap of the workspace) are not used. Built by
    :func:`design_schedule` or :meth:`load`.

    Attributes
    ----------
    nodes : numpy.ndarray, shape (n, 2)
        Base positions of the designs, m.
    K : numpy.ndarray, shape (n, 2, 8)
        Gain of ``tau = -K (z - z_eq)`` at each node.
    spacing : tuple of 2 floats
        Spacing ``(dx, dy)`` of the grid the nodes came from, m.
    params : Parameters
        The rig the gains were designed for.
    Q : numpy.ndarray, shape (8, 8)
        State weight.
    G : numpy.ndarray, shape (2, 2)
        Input weight.
    dt : float or None
        Sampling period of discrete designs, s; None for continuous LQR.
    mode : str
        Working mode of the equilibria.
    branch : int
        Assembly branch of the model.
    margin : float
        Least singularity measure of a node.
    """

    nodes: np.ndarray
    K: np.ndarray
    spacing: tuple[float, float]
    params: Parameters
    Q: np.ndarray
    G: np.ndarray
    dt: float | None
    mode: str = "++"
    branch: int = 1
    margin: float = DESIGN_MARGIN

    def __post_init__(self) -> None:
        from scipy.interpolate import CloughTocher2DInterpolator
        from scipy.spatial import Delaunay

        tri = Delaunay(self.nodes)
        corners = self.nodes[tri.simplices]
        longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
        usable = longest <= 1.5 * math.hypot(*self.spacing)
        interp = CloughTocher2DInterpolator(tri, self.K.reshape(len(self.nodes), -1))
        object.__setattr__(self, "_interp", (tri, usable, interp))

    def covers(self, xb, yb) -> np.ndarray:
        """Whether each point lies in a usable triangle of the nodes (where :meth:`gain` answers).

        Parameters
        ----------
        xb, yb : array_like
            Base positions, m; broadcastable.
        """
        x, y = np.broadcast_arrays(np.asarray(xb, float), np.asarray(yb, float))
        tri, usable, _ = self._interp
        simplex = tri.find_simplex(np.column_stack([x.ravel(), y.ravel()]))
        return ((simplex >= 0) & usable[simplex]).reshape(x.shape)

    def gain(self, xb, yb) -> np.ndarray:
        """The interpolated gain at base position(s) ``(xb, yb)``.

        Parameters
        ----------
        xb, yb : float or array_like
            Base position(s), m; broadcastable.

        Returns
        -------
        numpy.ndarray, shape ``broadcast shape + (2, 8)``

        Raises
        ------
        ScheduleError
            A point outside the region the nodes cover (:meth:`covers`).
        """
        x, y = np.broadcast_arrays(np.asarray(xb, float), np.asarray(yb, float))
        ok = self.covers(x, y)
        if not np.all(ok):
            k = np.unravel_index(int(np.argmin(ok)), ok.shape) if ok.ndim else ()
            raise ScheduleError(f"the schedule has no design around the base position ({1e3 * x[k]:.1f}, "
                                f"{1e3 * y[k]:.1f}) mm (it covers the workspace where both singularity measures "
                                f"are >= {self.margin:g})", ("schedule",))
        values = self._interp[2](np.column_stack([x.ravel(), y.ravel()]))
        return values.reshape(x.shape + (S.N_INPUT, S.N_STATE))
    def design_at(self, xb: float, yb: float) -> np.ndarray:
        """The gain (2, 8) designed directly at the base position ``(xb, yb)``, as the nodes were.

        Parameters
        ----------
        xb, yb : float
            Base position, m.
        """
        from sipfbm.model.dynamics import SIPFBM

        return _node_design(SIPFBM(self.params, branch=self.branch), float(xb), float(yb), self.mode, self.dt,
                            self.Q, self.G).K

    def check_params(self, params: Parameters) -> None:
        """Refuse a rig other than the one the schedule was designed for.

        Parameters
        ----------
        params : Parameters
            The rig it is about to be used on.

        Raises
        ------
        ScheduleError
            Naming the first parameter that differs, with both values.
        """
        for name in PARAM_NAMES:
            mine, theirs = getattr(self.params, name), getattr(params, name)
            if mine != theirs:
                raise ScheduleError(f"the schedule was designed for another rig: {name} = {mine!r} there, "
                                    f"{theirs!r} here; design one for this rig (sipfbm gains --schedule)",
                                    ("schedule",))

    def save(self, path: str | Path) -> Path:
        """Write the schedule as a NumPy ``.npz`` file (through a temporary file and a rename).

        Parameters
        ----------
        path : str or pathlib.Path
            The file; ``.npz`` is not appended.

        Returns
        -------
        pathlib.Path
        """
        from sipfbm.core.outputs import Staged

        path = Path(path)
        arrays = {"format_version": np.array(FORMAT_VERSION), "nodes": self.nodes, "K": self.K,
                  "spacing": np.array(self.spacing), "Q": self.Q, "G": self.G,
                  "dt": np.array(np.nan if self.dt is None else self.dt), "mode": np.array(self.mode),
                  "branch": np.array(self.branch), "margin": np.array(self.margin),
                  "param_names": np.array(PARAM_NAMES), "param_values": self.params.as_array()}
        with Staged(path.parent if str(path.parent) else ".") as staged:
            staged.write(path.name, lambda fh: np.savez(fh, **arrays), binary=True)
            staged.commit()
        return path

    @classmethod
    def load(cls, path: str | Path, params: Parameters | None = None) -> "GainSchedule":
        """Read a schedule written by :meth:`save`; with ``params``, refuse it if designed for another rig.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.npz`` file.
        params : Parameters, optional
            The rig it will be used on (:meth:`check_params`).

        Raises
        ------
        ScheduleError
            Unreadable, not a schedule, another format version, or another rig's.
        """
        from sipfbm.core.files import npz_arrays, read_bytes

        raw = read_bytes(path, MAX_NPZ_BYTES, lambda m: ScheduleError(m, ("schedule",)), "schedule file")
        arrays = npz_arrays(raw, MAX_NPZ_BYTES, lambda why: ScheduleError(
            f"cannot read the schedule file {str(path)!r}: {why}", ("schedule",)))
        schedule = _from_arrays(arrays, str(path))
        if params is not None:
            schedule.check_params(params)
        return schedule


def _from_arrays(a: dict[str, np.ndarray], source: str) -> GainSchedule:
    def refuse(what: str) -> ScheduleError:
        return ScheduleError(f"{source} is not a sipfbm gain schedule: {what}", ("schedule",))

    need = ("format_version", "nodes", "K", "spacing", "Q", "G", "dt", "mode", "branch", "margin",
            "param_names", "param_values")
    missing = [k for k in need if k not in a]
    if missing:
        raise refuse(f"missing {', '.join(missing)}")
    if a["format_version"].shape != () or int(a["format_version"]) != FORMAT_VERSION:
        raise refuse(f"format version {a['format_version']!r}, this sipfbm reads {FORMAT_VERSION}")
    nodes, K, spacing = (np.asarray(a[k]) for k in ("nodes", "K", "spacing"))
    shapes_ok = (nodes.ndim == 2 and nodes.shape[1] == 2 and nodes.shape[0] >= 3
                 and K.shape == (nodes.shape[0], S.N_INPUT, S.N_STATE) and spacing.shape == (2,)
                 and np.asarray(a["Q"]).shape == (S.N_STATE, S.N_STATE) and np.asarray(a["G"]).shape == (2, 2))
    numeric = all(v.dtype.kind in "fi" for v in (nodes, K, spacing))
    if not (shapes_ok and numeric) or not all(np.all(np.isfinite(v)) for v in (nodes, K, spacing)) \
            or not np.all(spacing > 0):
        raise refuse("inconsistent nodes, gains or spacing")
    names = [str(n) for n in np.atleast_1d(a["param_names"])]
    if sorted(names) != sorted(PARAM_NAMES) or np.shape(a["param_values"]) != (len(names),):
        raise refuse("its parameters are not a full set of sipfbm.Parameters fields")
    try:
        values = dict(zip(names, [float(v) for v in a["param_values"]]))
        params = Parameters.from_dict(values, source=f"{source}: its parameters")
    except (ValueError, TypeError) as exc:
        raise refuse(str(exc)) from None
    dt = float(a["dt"])
    try:
        return GainSchedule(nodes.astype(float), K.astype(float), (float(spacing[0]), float(spacing[1])), params,
                            np.asarray(a["Q"], float), np.asarray(a["G"], float), None if math.isnan(dt) else dt,
                            str(a["mode"]), int(a["branch"]), float(a["margin"]))
    except Exception as exc:  # a degenerate triangulation (Qhull) of hand-made nodes
        raise refuse(f"its nodes cannot be triangulated ({type(exc).__name__})") from None


def design_schedule(params: Parameters, *, grid: int = DEFAULT_GRID, bounds=None, dt: float | None = None,
                    Q=None, G=None, mode: str = "++", branch: int = 1,
                    margin: float = DESIGN_MARGIN) -> GainSchedule:
    """LQR designs at a ``grid`` x ``grid`` of upright equilibria over ``bounds``.

    Parameters
    ----------
    params : Parameters
        The rig.
    grid : int
        Grid nodes per axis, at least 4.
    bounds : tuple of 4 floats, optional
        ``(x_min, x_max, y_min, y_max)``, m; default :func:`workspace_bounds`.
    dt : float, optional
        Sampling period, s, for discrete designs on the ZOH model; None: continuous LQR.
    Q : array_like, shape (8, 8), optional
        State weight; default the paper's.
    G : array_like, shape (2, 2), optional
        Input weight; default the paper's.
    mode : {"++", "+-", "-+", "--"}
        Working mode of the equilibria.
    branch : {1, -1}
        Assembly branch of the model.
    margin : float
        Least singularity measure of a designed node.

    Returns
    -------
    GainSchedule

    Raises
    ------
    ScheduleError
        A bad ``grid`` or ``bounds``, or fewer than three nodes inside the workspace.
    SettingsError
        Bad weights or ``dt`` (from the LQR design).
    """
    from sipfbm.model.dynamics import SIPFBM

    grid = real(grid, "grid", error=lambda n, d: ScheduleError(f"{n} {d}", ("grid",)), integer=True,
                minimum=4, maximum=201)
    bounds = workspace_bounds(params) if bounds is None else bounds
    try:
        x0, x1, y0, y1 = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ScheduleError(f"bounds must be (x_min, x_max, y_min, y_max) in m, got {bounds!r}", ("bounds",)) from None
    if not (all(math.isfinite(v) for v in (x0, x1, y0, y1)) and x1 > x0 and y1 > y0):
        raise ScheduleError(f"bounds must be finite with x_max > x_min and y_max > y_min, got {bounds!r}", ("bounds",))
    model = SIPFBM(params, branch=branch)
    Q = PAPER_Q if Q is None else np.asarray(Q, float)
    G = PAPER_G if G is None else np.asarray(G, float)
    xs, ys = np.linspace(x0, x1, grid), np.linspace(y0, y1, grid)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    inside = _feasible(params, X.ravel(), Y.ravel(), mode, branch, margin).reshape(X.shape)
    if inside.sum() < 3:
        raise ScheduleError(f"fewer than 3 nodes of the {grid} x {grid} grid over {bounds!r} m are in the "
                            f"workspace with margin {margin:g}", ("bounds",))
    nodes = np.array([(float(X[i, j]), float(Y[i, j])) for i, j in np.argwhere(inside)])
    K = np.array([_node_design(model, x, y, mode, dt, Q, G).K for x, y in nodes])
    return GainSchedule(nodes, K, (float(xs[1] - xs[0]), float(ys[1] - ys[0])), params, Q, G, dt, mode, branch,
                        margin)


# --------------------------------------------------------------------------- controllers
class MovingSetPoint:
    """The naive plan: the upright equilibrium under the reference's base, at rest, no feedforward torque.

    ``z_ref(t) = [q1(t), 0, 0, q2(t), 0, 0, 0, 0]`` by inverse kinematics of the reference, ``tau_ff = 0``:
    a regulator moved along the path (the baseline the feedforward is measured against).

    Parameters
    ----------
    reference : Reference
        The base path (:mod:`sipfbm.tracking.references`).
    params : Parameters
        The rig (``L``).
    mode : str
        Working mode of the inverse kinematics.
    """

    def __init__(self, reference, params: Parameters, mode: str = "++") -> None:
        self.reference, self.params, self.mode = reference, params, mode

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Set point (8,) and zero torque (2,) at ``t``.

        Parameters
        ----------
        t : float
            Time, s.
        """
        from sipfbm.model import kinematics as kin

        xb, yb = self.reference.position(float(t))
        q1, q2 = kin.inverse(xb, yb, self.params, mode=self.mode)
        return S.upright_state(q1, q2), np.zeros(S.N_INPUT)

    def __repr__(self) -> str:
        return f"MovingSetPoint({self.reference!r})"


def _plan_base(plan, t: float) -> tuple[float, float]:
    return tuple(float(v) for v in plan.reference.position(float(t)))


class TrackingController(BaseController):
    """``tau = tau_ff(t) - K (y - z_ref(t))``, clipped to ``+-tau_limit``: follow a plan.

    Parameters
    ----------
    plan : object
        ``plan.at(t) -> (z_ref (8,), tau_ff (2,))`` and ``plan.reference`` (its base path); a
        :class:`sipfbm.tracking.feedforward.Feedforward` or a :class:`MovingSetPoint`.
    gains : array_like of shape (2, 8), or GainSchedule
        A fixed gain, or a schedule evaluated at the reference's base position, precomputed along the
        plan's samples (every 5 ms of the reference when the plan has none) and interpolated in time.
        Where the reference passes beyond the schedule's outermost nodes (:meth:`GainSchedule.covers`),
        the gain there is designed directly (:meth:`GainSchedule.design_at`); ``direct_designs`` counts
        those samples.
    tau_limit : float or array_like of 2 floats, optional
        Torque limit, N m; None for none.
    """

    def __init__(self, plan, gains, tau_limit=None) -> None:
        if not callable(getattr(plan, "at", None)):
            raise SettingsError(f"plan must have at(t) -> (z_ref, tau_ff), got {plan!r}", ("plan",))
        self.plan = plan
        self.direct_designs = 0
        self.schedule = gains if isinstance(gains, GainSchedule) else None
        self.K = None if self.schedule else real_array(gains, "K", (S.N_INPUT, S.N_STATE))
        self.tau_limit = np.full(S.N_INPUT, np.inf) if tau_limit is None else \
            real_array(tau_limit, "tau_limit", (S.N_INPUT,), broadcast=True, allow_inf=True)
        if not np.all(self.tau_limit > 0):
            raise SettingsError(f"tau_limit must be positive (N m), got {tau_limit!r}", ("tau_limit",))
        self._gain_spline = self._precompute_gains()

    def _precompute_gains(self):
        """The scheduled gains along the plan's reference, as a spline in time (and how many points were
        beyond the schedule's nodes and designed directly)."""
        if self.schedule is None:
            return None
        from scipy.interpolate import CubicSpline

        ref = self.plan.reference
        ts = np.asarray(self.plan.t, float) if hasattr(self.plan, "t") else \
            np.linspace(ref.start, ref.end, max(2, int(math.ceil((ref.end - ref.start) / 5e-3)) + 1))
        if ts[-1] <= ts[0]:
            ts = np.array([ts[0], ts[0] + 1.0])
        base = ref.position(ts)
        Ks = np.empty((len(ts), S.N_INPUT, S.N_STATE))
        covered = self.schedule.covers(base[:, 0], base[:, 1])
        if covered.any():
            Ks[covered] = self.schedule.gain(base[covered, 0], base[covered, 1])
        self.direct_designs = int((~covered).sum())
        for k in np.flatnonzero(~covered):
            Ks[k] = self.schedule.design_at(*base[k])
        return CubicSpline(ts, Ks.reshape(len(ts), -1), axis=0)

    def gain_at(self, t: float) -> np.ndarray:
        """The gain (2, 8) used at time ``t``.

        Parameters
        ----------
        t : float
            Time, s.
        """
        if self.schedule is None:
            return self.K
        spline = self._gain_spline
        tt = min(max(float(t), float(spline.x[0])), float(spline.x[-1]))
        return spline(tt).reshape(S.N_INPUT, S.N_STATE)

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """``tau_ff(t) - K(t) (y - z_ref(t))``, N m, (2,), for the checked measurement ``y`` (8,) at ``t`` s.

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state.
        """
        z_ref, tau_ff = self.plan.at(t)
        return tau_ff - self.gain_at(t) @ (y - z_ref)

    def __repr__(self) -> str:
        gains = "schedule" if self.schedule is not None else "fixed K"
        return f"{type(self).__name__}(plan={self.plan!r}, gains={gains})"


class _Fixed:
    """A plan that stays at one set point with no feedforward."""

    def __init__(self, z_eq: np.ndarray, base: tuple[float, float]) -> None:
        from sipfbm.tracking.references import Hold

        self.z_eq, self.reference = z_eq, Hold(base)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.z_eq, np.zeros(S.N_INPUT)

    def __repr__(self) -> str:
        return f"set point {self.z_eq.tolist()}"


class ScheduledLQRController(TrackingController):
    """The scheduled LQR regulating to the set point ``z_eq``, or following a ``plan``.

    Parameters
    ----------
    schedule : GainSchedule
        The gains.
    z_eq : array_like, shape (8,), optional
        Set point (an upright equilibrium); default the paper's. Ignored with ``plan``.
    plan : object, optional
        As for :class:`TrackingController`; the gains follow the plan's base position.
    tau_limit : float or array_like of 2 floats, optional
        Torque limit, N m.
    """

    def __init__(self, schedule: GainSchedule, z_eq=None, plan=None, tau_limit=None) -> None:
        from sipfbm.model import kinematics as kin

        if not isinstance(schedule, GainSchedule):
            raise SettingsError(f"schedule must be a GainSchedule, got {type(schedule).__name__}", ("schedule",))
        if plan is None:
            z = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else real_array(z_eq, "z_eq", (S.N_STATE,))
            xb, yb = kin.direct(z[S.Q1], z[S.Q2], schedule.params, branch=schedule.branch)
            plan = _Fixed(z, (float(xb), float(yb)))
        super().__init__(plan, schedule, tau_limit)
        if isinstance(plan, _Fixed):
            base = _plan_base(plan, 0.0)
            self._fixed_gain = self.schedule.gain(*base) if self.schedule.covers(*base) else \
                self.schedule.design_at(*base)
        else:
            self._fixed_gain = None

    def gain_at(self, t: float) -> np.ndarray:
        """The gain (2, 8) used at time ``t``.

        Parameters
        ----------
        t : float
            Time, s.
        """
        return self._fixed_gain if self._fixed_gain is not None else super().gain_at(t)

    def as_lqr(self):
        """The same controller as a :class:`~sipfbm.control.LQRController`, for a fixed set point.

        Regulating to one set point, the schedule gives one gain: ``tau = -K(z_eq) (y - z_eq)``, the
        state feedback that :func:`sipfbm.sim.sweep.sweep`'s compiled loop runs.

        Returns
        -------
        LQRController
            With the scheduled gain at the set point, the set point and the torque limit.

        Raises
        ------
        SettingsError
            A controller that follows a plan (its gain changes along it).
        """
        from sipfbm.control.controllers import LQRController

        if self._fixed_gain is None:
            raise SettingsError("a scheduled controller that follows a plan has no single gain; only one regulating "
                                "to a set point is an LQRController", ("plan",))
        z_eq = self.plan.at(0.0)[0]
        return LQRController(self._fixed_gain, z_eq=z_eq,
                             tau_limit=None if np.all(np.isinf(self.tau_limit)) else self.tau_limit)


def describe(controller: Any) -> dict[str, Any]:
    """A JSON-ready description of a tracking controller (what its summary and log record).

    Parameters
    ----------
    controller : TrackingController
        The controller.
    """
    plan = controller.plan
    out = {"controller": type(controller).__name__, "gains": "schedule" if controller.schedule else "fixed",
           "feedforward": type(plan).__name__ == "Feedforward"}
    if hasattr(plan, "info"):
        out["feedforward_info"] = dict(plan.info)
    if controller.schedule is not None:
        s = controller.schedule
        out["schedule"] = {"nodes": int(len(s.nodes)), "spacing_mm": [1e3 * v for v in s.spacing],
                           "direct_designs": int(getattr(controller, "direct_designs", 0)),
                           "dt": s.dt, "margin": s.margin}
    return out
