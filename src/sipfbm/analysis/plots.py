"""Figures of a run in the style of the paper (Figs. 6-11) and the path of the base.

======================  ==========================================  ==================
key of :func:`figures`  content                                     paper
======================  ==========================================  ==================
``joint_errors``        position errors of q1, q2 vs time, deg      Fig. 6 (sim.), 8
``pendulum_errors``     position errors of phi, theta vs time, deg  Fig. 7 (sim.), 9
``torques``             applied torques tau1, tau2 vs time, N m     Figs. 10, 11
``base_path``           path of the pendulum base in the plane, mm  --
``tracking_path``       base path against the reference, mm         -- (tracking runs)
``tracking_error``      tracking error and tilt vs time, mm, deg    -- (tracking runs)
======================  ==========================================  ==================

A run with a ``reference`` attribute (n, 2) that is not None (a tracking run,
:attr:`sipfbm.sim.trajectory.Trajectory.reference`) gets the two tracking figures too
(:func:`figure_keys`). :func:`plot_workspace` draws a :class:`sipfbm.sim.workspace.WorkspaceMap`.

Errors are the paper's, desired minus actual (:attr:`sipfbm.sim.trajectory.Trajectory.errors`; any :class:`PlottableRun` can be plotted).
On the time plots, the event that stopped a run (``traj.t_event``) is drawn
as a vertical line, and knocks listed in ``traj.meta["knocks"]`` (dicts with
``"t"`` and ``"duration"``, s) are shaded.

Every ``plot_*`` function takes an optional matplotlib ``Axes`` and returns
the ``Axes`` it drew on; without one, it makes a new
:class:`matplotlib.figure.Figure` (no pyplot, no GUI backend, no global state).
Nothing here calls ``plt.show()`` or prints.

This module imports matplotlib where it draws; importing :mod:`sipfbm` does not import it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol

import numpy as np

if TYPE_CHECKING:  # matplotlib is imported where a figure is made, so that the keys and sizes cost nothing
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from sipfbm.model import kinematics
from sipfbm.core import state as S
from sipfbm.core.errors import KinematicsError, SettingsError
from sipfbm.core.params import Parameters

class PlottableRun(Protocol):
    """What the figures read from a run: a :class:`sipfbm.sim.trajectory.Trajectory` fits.

    A structural type, so that this module does not import :mod:`sipfbm.sim.trajectory`
    (whose ``Trajectory.plot`` imports this one): any object with these read-only
    attributes can be plotted.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Time, s.
    errors : numpy.ndarray, shape (n, 4)
        Position errors ``z_eq - z`` of q1, phi, theta, q2, rad.
    tau : numpy.ndarray, shape (n, 2)
        Applied torques, N m.
    base : numpy.ndarray, shape (n, 2)
        Pendulum base (xb, yb), m.
    z_eq : numpy.ndarray, shape (8,)
        The set point, see :mod:`sipfbm.core.state`.
    status : str
        Why the run ended, e.g. ``"completed"`` or ``"fell"``.
    t_event : float or None
        Time of the event that stopped the run, s.
    meta : Mapping
        Description of the run; ``meta["knocks"]`` is shaded on the time plots.
    """

    @property
    def t(self) -> np.ndarray: ...
    @property
    def errors(self) -> np.ndarray: ...
    @property
    def tau(self) -> np.ndarray: ...
    @property
    def base(self) -> np.ndarray: ...
    @property
    def z_eq(self) -> np.ndarray: ...
    @property
    def status(self) -> str: ...
    @property
    def t_event(self) -> float | None: ...
    @property
    def meta(self) -> Mapping[str, Any]: ...


#: Keys of the dict returned by :func:`figures`, in the order :func:`save` writes them.
FIGURE_KEYS: Final = ("joint_errors", "pendulum_errors", "torques", "base_path")
#: The figures a tracking run adds.
TRACKING_FIGURE_KEYS: Final = ("tracking_path", "tracking_error")
#: Every figure a run may have (an output directory's figures of an earlier run are among these).
ALL_FIGURE_KEYS: Final = FIGURE_KEYS + TRACKING_FIGURE_KEYS


def figure_keys(traj: Any) -> tuple[str, ...]:
    """The keys of the figures :func:`figures` draws for ``traj``.

    Parameters
    ----------
    traj : Trajectory
        The run; a ``reference`` that is not None adds :data:`TRACKING_FIGURE_KEYS`.
    """
    return ALL_FIGURE_KEYS if getattr(traj, "reference", None) is not None else FIGURE_KEYS

#: Size of the time plots, in.
TIME_FIGSIZE: Final = (7.0, 3.5)
#: Size of the base-path plot, in.
PATH_FIGSIZE: Final = (6.5, 4.5)
#: Resolution of the PNG files written by :func:`save`, dots per inch.
DPI: Final = 120

_TIME_LABEL = "time $t$ (s)"
# A knock lasts tens of ms: the outline keeps a short one visible on a 15 s axis.
_KNOCK_STYLE: Final = {"facecolor": "0.6", "edgecolor": "0.6", "alpha": 0.45, "linewidth": 1.0, "zorder": 0}
_EVENT_STYLE: Final = {"color": "tab:red", "linestyle": "--", "linewidth": 1.2, "zorder": 3}
_LEGEND_STYLE: Final = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0),
                        "borderaxespad": 0.0}


# --------------------------------------------------------------------------- helpers

def _axes(ax: Axes | None, figsize: tuple[float, float]) -> Axes:
    """``ax``, or the axes of a new constrained-layout figure of ``figsize`` (in)."""
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig.add_subplot()


def _error_deg(traj: PlottableRun, index: int) -> np.ndarray:
    """Position error of the coordinate at state index ``index``, deg, shape (n,)."""
    return np.degrees(traj.errors[:, index - S.POS.start])


def _knocks(traj: PlottableRun) -> list[tuple[float, float]]:
    """``(start, end)`` of each knock in ``traj.meta["knocks"]``, s.

    Raises
    ------
    SettingsError
        If ``meta["knocks"]`` is set but is not a list of mappings with numeric
        ``"t"`` and ``"duration"``.
    """
    knocks = traj.meta.get("knocks")
    if knocks is None:
        return []
    if not isinstance(knocks, (list, tuple)):
        raise SettingsError(f"meta['knocks'] must be a list of dicts with 't' and 'duration', "
                         f"got {type(knocks).__name__}")
    spans = []
    for i, knock in enumerate(knocks):
        try:
            if not isinstance(knock, Mapping):
                raise TypeError
            start = float(knock["t"])
            duration = float(knock["duration"])
        except (KeyError, TypeError, ValueError):
            raise SettingsError(f"meta['knocks'][{i}] must be a dict with numeric 't' and "
                             f"'duration' (s), got {knock!r}") from None
        spans.append((start, start + duration))
    return spans


def _marker(traj: PlottableRun) -> str | None:
    """A dot for a run of a single sample (a line through one point draws nothing)."""
    return "o" if len(traj.t) == 1 else None


def _decorate_time_axes(ax: Axes, traj: PlottableRun, ylabel: str) -> None:
    """Knock shading, event line, labels, grid and legend of a time plot."""
    for i, (start, end) in enumerate(_knocks(traj)):
        ax.axvspan(start, end, label="knock" if i == 0 else "_nolegend_", **_KNOCK_STYLE)
    if traj.t_event is not None:
        ax.axvline(traj.t_event, label=f"{traj.status}, $t$ = {traj.t_event:.3g} s",
                   **_EVENT_STYLE)
    if len(traj.t) and traj.t[-1] > traj.t[0]:  # (a one-row run keeps matplotlib's own limits)
        ax.set_xlim(float(traj.t[0]), float(traj.t[-1]))
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.4)
    ax.legend(**_LEGEND_STYLE)


def _compose_title(title: str | None, content: str) -> str:
    return f"{title}: {content}" if title else content[:1].upper() + content[1:]


# --------------------------------------------------------------------------- plots

def _plot_errors(traj: PlottableRun, ax: Axes | None,
                 lines: tuple[tuple[int, str, str], tuple[int, str, str]]) -> Axes:
    """Position errors in deg of two coordinates vs time, with the decorations of a time plot.

    ``lines`` holds ``(state index, label, colour)`` of each line, drawn in that order.
    """
    ax = _axes(ax, TIME_FIGSIZE)
    for index, label, color in lines:
        ax.plot(traj.t, _error_deg(traj, index), label=label, color=color, marker=_marker(traj))
    _decorate_time_axes(ax, traj, "position error (deg)")
    return ax


def plot_joint_errors(traj: PlottableRun, ax: Axes | None = None) -> Axes:
    """Position errors of the actuated joints vs time, as in Figs. 6 and 8 of the paper.

    Parameters
    ----------
    traj : Trajectory
        The run; uses ``t`` (n,), s, and ``errors`` (n, 4), rad.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 7 x 3.5 in figure.

    Returns
    -------
    matplotlib.axes.Axes
        Two lines, q1~ and q2~ (desired minus actual) in deg vs t in s, in
        that order, plus the event line and knock shading if the run has them.
    """
    return _plot_errors(traj, ax, ((S.Q1, r"$\tilde{q}_1$", "tab:blue"),
                                   (S.Q2, r"$\tilde{q}_2$", "tab:orange")))


def plot_pendulum_errors(traj: PlottableRun, ax: Axes | None = None) -> Axes:
    """Position errors of the pendulum angles vs time, as in Figs. 7 and 9 of the paper.

    Parameters
    ----------
    traj : Trajectory
        The run; uses ``t`` (n,), s, and ``errors`` (n, 4), rad.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 7 x 3.5 in figure.

    Returns
    -------
    matplotlib.axes.Axes
        Two lines, phi~ and theta~ (desired minus actual) in deg vs t in s,
        in that order, plus the event line and knock shading if set.
    """
    return _plot_errors(traj, ax, ((S.PHI, r"$\tilde{\phi}$", "tab:green"),
                                   (S.THETA, r"$\tilde{\theta}$", "tab:purple")))


def plot_torques(traj: PlottableRun, ax: Axes | None = None) -> Axes:
    """Applied torques vs time, as in Figs. 10 and 11 of the paper.

    The torque is drawn as steps (``drawstyle="steps-post"``): each sample is
    held until the next, as a zero-order hold applies it. For a continuous
    controller sampled densely, the steps are invisible.

    Parameters
    ----------
    traj : Trajectory
        The run; uses ``t`` (n,), s, and ``tau`` (n, 2), N m.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 7 x 3.5 in figure.

    Returns
    -------
    matplotlib.axes.Axes
        Two step lines, tau1 and tau2 in N m vs t in s, in that order, plus
        the event line and knock shading if set.
    """
    ax = _axes(ax, TIME_FIGSIZE)
    tau = np.asarray(traj.tau, dtype=float).reshape(len(traj.t), S.N_INPUT)
    ax.plot(traj.t, tau[:, 0], drawstyle="steps-post", label=r"$\tau_1$", color="tab:blue", marker=_marker(traj))
    ax.plot(traj.t, tau[:, 1], drawstyle="steps-post", label=r"$\tau_2$", color="tab:orange", marker=_marker(traj))
    _decorate_time_axes(ax, traj, "torque (N m)")
    return ax


def set_point_base(traj: PlottableRun, params: Parameters | None = None) -> tuple[float, float] | None:
    """The pendulum base at the set point ``traj.z_eq``, m; None if the five-bar cannot reach it.

    Parameters
    ----------
    traj : Trajectory
        Uses ``z_eq`` (8,) and its ``q1``, ``q2``, rad.
    params : Parameters, optional
        Rig geometry (``L``, m); default ``Parameters()`` (Table 1).

    Returns
    -------
    (xb, yb) : tuple of float or None
        Direct kinematics of ``(q1, q2)`` of the set point, m; ``(0.127, 0.127)``
        for the paper's equilibrium and Table 1.
    """
    params = Parameters() if params is None else params
    z_eq = np.asarray(traj.z_eq, dtype=float)
    try:
        xb, yb = kinematics.direct(float(z_eq[S.Q1]), float(z_eq[S.Q2]), params)
    except KinematicsError:
        return None
    return float(xb), float(yb)


def plot_base_path(traj: PlottableRun, ax: Axes | None = None, *,
                   params: Parameters | None = None) -> Axes:
    """Path of the pendulum base in the plane of the five-bar, mm, equal aspect.

    Parameters
    ----------
    traj : Trajectory
        The run; uses ``base`` (n, 2), m, and ``z_eq`` (8,).
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 6.5 x 4.5 in figure.
    params : Parameters, optional
        Geometry used to place the set point by direct kinematics of
        ``z_eq``; default ``Parameters()`` (Table 1).

    Returns
    -------
    matplotlib.axes.Axes
        One line, the path (xb, yb) in mm, then markers for its start, its end
        (labelled with the status if the run stopped on an event) and the set
        point (omitted if the set point is unreachable).
    """
    ax = _axes(ax, PATH_FIGSIZE)
    base_mm = 1e3 * np.asarray(traj.base, dtype=float).reshape(-1, 2)
    ax.plot(base_mm[:, 0], base_mm[:, 1], color="tab:blue", linewidth=1.0, label="base path")
    if len(base_mm):
        ax.plot(*base_mm[0], linestyle="none", marker="o", markersize=7, color="tab:green",
                label="start", zorder=4)
        end_label = "end" if traj.status == "completed" else f"end ({traj.status})"
        ax.plot(*base_mm[-1], linestyle="none", marker="s", markersize=6, color="tab:red",
                label=end_label, zorder=4)
    target = set_point_base(traj, params)
    if target is not None:
        ax.plot(1e3 * target[0], 1e3 * target[1], linestyle="none", marker="+", markersize=14,
                markeredgewidth=2, color="black", label="set point", zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("$x_b$ (mm)")
    ax.set_ylabel("$y_b$ (mm)")
    ax.grid(True, alpha=0.4)
    ax.legend(**_LEGEND_STYLE)
    return ax


# --------------------------------------------------------------------------- figures

def figures(traj: PlottableRun, title: str | None = None, *,
            params: Parameters | None = None, keys: tuple[str, ...] | None = None) -> dict[str, Figure]:
    """The four figures of a run, each on its own constrained-layout Figure.

    Parameters
    ----------
    traj : Trajectory
        The run.
    title : str, optional
        Name of the run (e.g. the scenario), put in front of each figure's
        title: ``"paper-simulation: position errors of q1, q2 (cf. Fig. 6/8)"``.
    params : Parameters, optional
        Geometry for the set point of the base path; default ``Parameters()``.
    keys : tuple of str, optional
        Only these of :func:`figure_keys` (e.g. to draw them in two processes); default all.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Keys :func:`figure_keys`, in that order.
    """
    contents = {
        "joint_errors": (plot_joint_errors, "position errors of q1, q2 (cf. Fig. 6/8)"),
        "pendulum_errors": (plot_pendulum_errors,
                            "position errors of phi, theta (cf. Fig. 7/9)"),
        "torques": (plot_torques, "applied torques tau1, tau2 (cf. Figs. 10/11)"),
        "base_path": (lambda tr, ax: plot_base_path(tr, ax, params=params),
                      "path of the pendulum base"),
    }
    contents.update({
        "tracking_path": (plot_tracking_path, "base path against the reference"),
        "tracking_error": (plot_tracking_error, "tracking error of the base and tilt"),
    })
    from matplotlib.figure import Figure

    figs: dict[str, Figure] = {}
    for key in figure_keys(traj):
        if keys is not None and key not in keys:
            continue
        plot, content = contents[key]
        size = PATH_FIGSIZE if key in ("base_path", "tracking_path") else TIME_FIGSIZE
        fig = Figure(figsize=size, layout="constrained")
        plot(traj, fig.add_subplot())
        fig.suptitle(_compose_title(title, content), fontsize="medium")
        figs[key] = fig
    return figs


# --------------------------------------------------------------------------- tracking

def plot_tracking_path(traj: Any, ax: Axes | None = None) -> Axes:
    """The base path of a tracking run against its reference, mm, equal aspect.

    Parameters
    ----------
    traj : Trajectory
        A run with ``reference`` (n, 2) and ``base`` (n, 2), m.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 6.5 x 4.5 in figure.

    Returns
    -------
    matplotlib.axes.Axes
        The reference (dashed black), the base path (blue), the start and the end.
    """
    ax = _axes(ax, PATH_FIGSIZE)
    ref = 1e3 * np.asarray(traj.reference, dtype=float).reshape(-1, 2)
    base = 1e3 * np.asarray(traj.base, dtype=float).reshape(-1, 2)
    ax.plot(ref[:, 0], ref[:, 1], color="black", linestyle="--", linewidth=1.2, label="reference", zorder=3)
    ax.plot(base[:, 0], base[:, 1], color="tab:blue", linewidth=1.0, label="base path")
    if len(base):
        ax.plot(*base[0], linestyle="none", marker="o", markersize=7, color="tab:green", label="start", zorder=4)
        end_label = "end" if traj.status == "completed" else f"end ({traj.status})"
        ax.plot(*base[-1], linestyle="none", marker="s", markersize=6, color="tab:red", label=end_label, zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("$x_b$ (mm)")
    ax.set_ylabel("$y_b$ (mm)")
    ax.grid(True, alpha=0.4)
    ax.legend(**_LEGEND_STYLE)
    return ax


def plot_tracking_error(traj: Any, ax: Axes | None = None) -> Axes:
    """The tracking error ``|base - reference|`` (mm, left axis) and the tilt (deg, right axis) vs time.

    Parameters
    ----------
    traj : Trajectory
        A run with ``reference`` (n, 2), ``base`` (n, 2) and ``tilt`` (n,).
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new 7 x 3.5 in figure.

    Returns
    -------
    matplotlib.axes.Axes
        The left axes (the error, and its x and y components); the tilt is on a twin axes.
    """
    ax = _axes(ax, TIME_FIGSIZE)
    err = 1e3 * (np.asarray(traj.base, float) - np.asarray(traj.reference, float))
    t = np.asarray(traj.t, float)
    ax.plot(t, np.hypot(err[:, 0], err[:, 1]), color="tab:blue", linewidth=1.2, label=r"$|e|$ (mm)")
    ax.plot(t, err[:, 0], color="tab:cyan", linewidth=0.8, label=r"$e_x$ (mm)")
    ax.plot(t, err[:, 1], color="tab:purple", linewidth=0.8, label=r"$e_y$ (mm)")
    twin = ax.twinx()
    tilt = np.degrees(np.maximum(np.abs(traj.z[:, S.PHI]), np.abs(traj.z[:, S.THETA])))
    twin.plot(t, tilt, color="tab:orange", linewidth=0.9, label="tilt (deg)")
    twin.set_ylabel("tilt max(|phi|, |theta|) (deg)", color="tab:orange")
    _decorate_time_axes(ax, traj, "tracking error base - reference (mm)")
    lines = ax.get_legend_handles_labels()
    extra = twin.get_legend_handles_labels()
    ax.legend(lines[0] + extra[0], lines[1] + extra[1], loc="upper left", bbox_to_anchor=(1.12, 1.0),
              borderaxespad=0.0)
    return ax


def save(figs: Mapping[str, Figure], outdir: str | Path, *, dpi: int = DPI) -> list[Path]:
    """Write each figure as ``<outdir>/<key>.png``.

    Parameters
    ----------
    figs : mapping of str to matplotlib.figure.Figure
        Typically the result of :func:`figures`; each key becomes a file name.
    outdir : str or pathlib.Path
        Directory, created with its parents if missing.
    dpi : int, optional
        Resolution, dots per inch; default 120.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of ``figs``.

    Raises
    ------
    SettingsError
        If a key is empty or is not a plain file name (contains a path separator).
    OSError
        If ``outdir`` cannot be created or a file cannot be written.
    """
    for key in figs:
        if not key or Path(key).name != key or key in (".", ".."):
            raise SettingsError(f"figure key {key!r} is not a plain file name")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, fig in figs.items():
        path = outdir / f"{key}.png"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- loop margins

def plot_margins(A, B, designs: Mapping[str, Any], fig: Figure | None = None) -> Figure:
    """Bode magnitude and phase, and the Nyquist curve, of the loops broken at each actuator.

    Parameters
    ----------
    A : array_like, shape (8, 8)
    B : array_like, shape (8, 2)
        Continuous-time linearization.
    designs : mapping of str to array_like, shape (2, 8)
        Gains by name (``tau = -K (z - z_eq)``), e.g. ``{"paper": PAPER_K, "lqr": K}``.
    fig : matplotlib.figure.Figure, optional
        Where to draw (three axes are added); default a new 12 x 4 in figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure as _Figure

    from sipfbm.control.margins import loop_at_input, response

    fig = fig or _Figure(figsize=(12.0, 4.0), layout="constrained")
    mag, phase, nyq = fig.subplots(1, 3)
    w = np.geomspace(0.1, 1e4, 2000)
    for name, K in designs.items():
        for i, style in ((0, "-"), (1, "--")):
            L = response(loop_at_input(A, B, K, i), w)
            label = f"{name}, broken at tau{i + 1}"
            mag.semilogx(w, 20 * np.log10(np.abs(L)), style, label=label)
            ph = np.degrees(np.unwrap(np.angle(L)))
            phase.semilogx(w, ph - 360.0 * np.ceil(ph.max() / 360.0), style, label=label)  # in (-360, 0]
            nyq.plot(L.real, L.imag, style, label=label)
    mag.axhline(0.0, color="0.5", lw=0.8)
    mag.set(xlabel="frequency [rad/s]", ylabel="|L(jw)| [dB]", title="loop gain at the plant input")
    phase.axhline(-180.0, color="0.5", lw=0.8)
    phase.set(xlabel="frequency [rad/s]", ylabel="phase of L(jw) [deg]",
              title="loop phase (crossing -180 deg: a gain margin)")
    nyq.plot([-1.0], [0.0], "k+", ms=12)
    nyq.set(xlim=(-3.0, 1.5), ylim=(-2.25, 2.25), xlabel="Re L(jw)", ylabel="Im L(jw)",
            title="Nyquist (the cross is -1)", aspect="equal")
    mag.legend(fontsize="small")
    return fig


# --------------------------------------------------------------------------- workspace

#: Size of the workspace map, in.
WORKSPACE_FIGSIZE: Final = (11.0, 5.0)
#: Colour scale of the stability margin on the workspace map, 1/s (clipped beyond).
WORKSPACE_SCALE: Final = 10.0


def plot_workspace(wmap: Any, fig: Figure | None = None) -> Figure:
    """The workspace map: stability margin of the paper's K (left) and of the schedule (right), mm.

    Parameters
    ----------
    wmap : WorkspaceMap
        From :func:`sipfbm.sim.workspace.workspace_map`.
    fig : matplotlib.figure.Figure, optional
        Where to draw (two axes are added); default a new 11 x 5 in figure.

    Returns
    -------
    matplotlib.figure.Figure
        On each panel: the largest real part of the closed-loop poles as a heatmap (blue stable, red
        unstable, clipped at +-10 1/s), its zero contour (black: where the gain stops stabilizing), the
        reach of the five-bar (grey), the serial (purple) and parallel (orange) singularity curves, the
        references' margin (green, dashed), and the paper's square (+).
    """
    from matplotlib.colors import TwoSlopeNorm

    from matplotlib.figure import Figure

    fig = Figure(figsize=WORKSPACE_FIGSIZE, layout="constrained") if fig is None else fig
    axes = fig.subplots(1, 2, sharey=True)
    X, Y = np.meshgrid(1e3 * wmap.xs, 1e3 * wmap.ys, indexing="ij")
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-WORKSPACE_SCALE, vmax=WORKSPACE_SCALE)
    mesh = None
    for ax, values, name in ((axes[0], wmap.paper_margin, "the paper's fixed K"),
                             (axes[1], wmap.schedule_margin, "the gain schedule")):
        data = np.clip(values, -WORKSPACE_SCALE, WORKSPACE_SCALE)
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(data), cmap="RdBu_r", norm=norm, shading="nearest")
        finite = np.nan_to_num(values, nan=-WORKSPACE_SCALE)
        if np.nanmax(values) > 0 > np.nanmin(values):
            ax.contour(X, Y, finite, levels=[0.0], colors="black", linewidths=1.6)
        _workspace_curves(ax, wmap, X, Y)
        L = 1e3 * wmap.params.L
        ax.plot(L, L, marker="+", markersize=14, markeredgewidth=2, color="black", linestyle="none")
        ax.set_title(f"largest closed-loop real part, {name}", fontsize="medium")
        ax.set_aspect("equal")
        ax.set_xlabel("$x_b$ (mm)")
    axes[0].set_ylabel("$y_b$ (mm)")
    fig.colorbar(mesh, ax=list(axes), label="max Re(eig(A - B K)) (1/s), clipped at +-10", shrink=0.8)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, linestyle=s, linewidth=w) for c, s, w in
               (("black", "-", 1.6), ("0.4", "-", 1.0), ("tab:purple", "-", 1.0), ("tab:orange", "-", 1.0),
                ("tab:green", "--", 1.2))]
    labels = ["stability boundary (0)", "reach", "serial singularity", "parallel singularity",
              f"references' margin ({wmap.margin:g})"]
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize="small")
    return fig


def _workspace_curves(ax: Axes, wmap: Any, X: np.ndarray, Y: np.ndarray) -> None:
    """Reach, singularity curves and the references' margin on a workspace panel."""
    reach = wmap.reachable.astype(float)
    if 0 < reach.mean() < 1:
        ax.contour(X, Y, reach, levels=[0.5], colors="0.4", linewidths=1.0)
    for values, colour in ((wmap.serial, "tab:purple"), (wmap.parallel, "tab:orange")):
        filled = np.nan_to_num(values, nan=1.0)
        if filled.min() < 0.03:
            ax.contour(X, Y, filled, levels=[0.03], colors=colour, linewidths=1.0)
    adm = wmap.admissible.astype(float)
    if 0 < adm.mean() < 1:
        ax.contour(X, Y, adm, levels=[0.5], colors="tab:green", linestyles="--", linewidths=1.2)
