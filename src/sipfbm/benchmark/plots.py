"""Figures of the benchmark: controllers compared criterion by criterion, and region-of-attraction slices.

Each function takes an optional matplotlib ``Axes`` and returns the one it drew on
(no pyplot, no GUI); matplotlib is imported here only.
"""

from __future__ import annotations

import numpy as np

from sipfbm.benchmark.criteria import CRITERIA


def _axes(ax, size=(9.0, 4.0)):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained").add_subplot()


def plot_comparison(result, ax=None):
    """Grouped bars: the success fraction of each controller on each criterion, and overall.

    Parameters
    ----------
    result : sipfbm.benchmark.score.BenchmarkResult
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    crit = list(result.plan.criteria)
    names = [CRITERIA[k].label for k in crit] + ["overall"]
    ctrls = list(result.plan.controllers)
    width = 0.8 / len(ctrls)
    x = np.arange(len(names))
    for i, c in enumerate(ctrls):
        vals = [result.score(c, k) for k in crit] + [result.score(c)]
        ax.bar(x - 0.4 + (i + 0.5) * width, vals, width, label=c)
    ax.set_xticks(x, names, rotation=20, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success fraction")
    move = ""
    if result.plan.move is not None:
        from sipfbm.benchmark.move import describe

        m = describe(result.plan.move)
        move = (f"\nplan {m['file']}: base ({m['start_mm'][0]:.0f}, {m['start_mm'][1]:.0f}) -> "
                f"({m['goal_mm'][0]:.0f}, {m['goal_mm'][1]:.0f}) mm in {m['duration_s']:g} s, "
                "success within 1 mm of the goal")
    ax.set_title(f"robustness benchmark: {result.plan.runs_per_criterion} runs per criterion and controller, "
                 f"{result.plan.t_final:g} s each{move}", fontsize="medium")
    ax.legend(fontsize="small", ncols=min(4, len(ctrls)))
    ax.grid(axis="y", alpha=0.3)
    return ax


def plot_roa_slice(slice_result, ax=None):
    """One region-of-attraction slice: the success map as an image, the Lyapunov level set as a contour.

    Parameters
    ----------
    slice_result : sipfbm.benchmark.roa.SliceResult
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax, (4.0, 3.6))
    s = slice_result
    extent = (s.x[0], s.x[-1], s.y[0], s.y[-1])
    ax.imshow(s.success.T.astype(float), origin="lower", extent=extent, aspect="auto", cmap="Greens",
              vmin=-0.3, vmax=1.3, interpolation="nearest")
    if s.level is not None and np.isfinite(s.level):
        ax.contour(s.x, s.y, s.V.T, levels=[s.level], colors="C3", linewidths=1.5)
    ax.set_xlabel(f"{s.names[0]} [{s.units[0]}]")
    ax.set_ylabel(f"{s.names[1]} [{s.units[1]}]")
    ax.set_title(f"{s.names[0]}, {s.names[1]}: balanced (green), V < rho (red)", fontsize="small")
    return ax


def plot_roa(result):
    """The four slices of a :class:`sipfbm.benchmark.roa.RoaResult` on one figure.

    Parameters
    ----------
    result : RoaResult

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 8.0), layout="constrained")
    for ax, s in zip(fig.subplots(2, 2).flat, result.slices.values()):
        plot_roa_slice(s, ax)
    fig.suptitle(f"region of attraction of {result.controller}: balanced starts and the Lyapunov level set",
                 fontsize="medium")
    return fig
