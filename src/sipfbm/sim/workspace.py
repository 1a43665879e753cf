"""A map of the base workspace: where the five-bar reaches, its singularities, and where LQR gains stabilize.

:func:`workspace_map` samples the box of the upper workspace (:func:`sipfbm.control.schedule.workspace_bounds`)
and records at each point whether the five-bar assembles there in the working mode on the model's
branch, both singularity measures (:func:`sipfbm.model.kinematics.singularity_measure`), whether a
reference may pass (both measures at least ``margin``), and the stability margin -- the largest real
part of the closed-loop poles, 1/s, of the linearization there (exact,
:func:`sipfbm.model.linearization.linearize`) -- of the paper's fixed gain and of a gain schedule.
:func:`sipfbm.analysis.plots.plot_workspace` draws it; ``sipfbm workspace`` writes the figure and a summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import KinematicsError
from sipfbm.core.params import Parameters
from sipfbm.tracking.references import DEFAULT_MARGIN

__all__ = ["WorkspaceMap", "workspace_map"]


@dataclass(frozen=True)
class WorkspaceMap:
    """The workspace sampled on a grid; arrays of shape ``(len(xs), len(ys))``, NaN where not reachable.

    Attributes
    ----------
    xs : numpy.ndarray, shape (nx,)
        ``xb`` of the grid, m.
    ys : numpy.ndarray, shape (ny,)
        ``yb`` of the grid, m.
    reachable : numpy.ndarray of bool
        The five-bar assembles there in ``mode`` on ``branch``.
    serial : numpy.ndarray
        Serial singularity measure (0 at a stretched or folded leg).
    parallel : numpy.ndarray
        Parallel singularity measure (0 with links 2 and 3 collinear).
    admissible : numpy.ndarray of bool
        Both measures at least ``margin``: where references may go.
    paper_margin : numpy.ndarray
        Largest real part of the eigenvalues of ``A - B K_paper``, 1/s (negative: stable).
    schedule_margin : numpy.ndarray
        The same with the schedule's interpolated gain; NaN where the schedule does not cover.
    margin : float
        The references' singularity margin.
    params : Parameters
        The rig.
    """

    xs: np.ndarray
    ys: np.ndarray
    reachable: np.ndarray
    serial: np.ndarray
    parallel: np.ndarray
    admissible: np.ndarray
    paper_margin: np.ndarray
    schedule_margin: np.ndarray
    margin: float
    params: Parameters

    def summary(self) -> dict[str, Any]:
        """Where the paper's K stops stabilizing, and how the schedule does, as a JSON-ready dict (mm, 1/s)."""
        L = self.params.L
        adm = self.admissible
        stable_paper = adm & (self.paper_margin < 0)
        X, Y = np.meshgrid(self.xs, self.ys, indexing="ij")
        unstable = adm & (self.paper_margin >= 0)
        dist = np.hypot(X - L, Y - L)
        nearest = None
        if unstable.any():
            k = np.unravel_index(int(np.argmin(np.where(unstable, dist, np.inf))), dist.shape)
            nearest = {"xb_mm": 1e3 * float(X[k]), "yb_mm": 1e3 * float(Y[k]), "distance_mm": 1e3 * float(dist[k]),
                       "largest_real_part": float(self.paper_margin[k])}
        covered = adm & np.isfinite(self.schedule_margin)
        return {
            "grid": [len(self.xs), len(self.ys)], "margin": self.margin,
            "admissible_points": int(adm.sum()),
            "paper_K_stable_fraction": float(stable_paper.sum() / max(1, adm.sum())),
            "paper_K_nearest_unstable_point": nearest,
            "paper_K_stable_within_mm_of_square": None if nearest is None else nearest["distance_mm"],
            "schedule_covered_fraction": float(covered.sum() / max(1, adm.sum())),
            "schedule_stable_fraction_of_covered": float((covered & (self.schedule_margin < 0)).sum()
                                                         / max(1, covered.sum())),
            "schedule_worst_real_part": float(np.max(self.schedule_margin[covered])) if covered.any() else None,
        }


def _point(model, x: float, y: float, mode: str, schedule, paper_K):
    """(serial, parallel, paper margin, schedule margin) at one base position, or None if it does not assemble."""
    from sipfbm.model import kinematics as kin

    try:
        q1, q2 = kin.inverse(x, y, model.params, mode=mode)
        if kin.branch_of(q1, q2, x, y, model.params) != model.branch:
            return None
        sm = kin.singularity_measure(q1, q2, model.params, branch=model.branch)
        A, B = model.linearize(S.upright_state(q1, q2))
    except KinematicsError:
        return None
    paper = float(np.linalg.eigvals(A - B @ paper_K).real.max())
    sched = math.nan
    if schedule is not None and schedule.covers(x, y):
        sched = float(np.linalg.eigvals(A - B @ schedule.gain(x, y)).real.max())
    return float(sm.serial), float(sm.parallel), paper, sched


def workspace_map(params: Parameters, *, resolution: int = 41, schedule=None, margin: float = DEFAULT_MARGIN,
                  mode: str = "++", branch: int = 1) -> WorkspaceMap:
    """Sample the workspace on a ``resolution`` x ``resolution`` grid (see the module docstring).

    Parameters
    ----------
    params : Parameters
        The rig.
    resolution : int
        Points per axis.
    schedule : GainSchedule, optional
        The schedule to map; default one designed for ``params`` (continuous LQR, the default grid).
    margin : float
        The references' singularity margin.
    mode : str
        Working mode.
    branch : int
        Assembly branch of the model.

    Returns
    -------
    WorkspaceMap
    """
    from sipfbm.core.checks import real
    from sipfbm.control.lqr import PAPER_K
    from sipfbm.control.schedule import design_schedule, workspace_bounds
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.core.errors import SettingsError

    resolution = real(resolution, "resolution", error=SettingsError, integer=True, minimum=5, maximum=401)
    schedule = design_schedule(params, mode=mode, branch=branch) if schedule is None else schedule
    schedule.check_params(params)
    model = SIPFBM(params, branch=branch)
    x0, x1, y0, y1 = workspace_bounds(params)
    xs, ys = np.linspace(x0, x1, resolution), np.linspace(y0, y1, resolution)
    out = np.full((4, resolution, resolution), np.nan)
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            values = _point(model, float(x), float(y), mode, schedule, PAPER_K)
            if values is not None:
                out[:, i, j] = values
    reachable = np.isfinite(out[0])
    admissible = reachable & (np.nan_to_num(np.minimum(out[0], out[1]), nan=-1.0) >= margin)
    return WorkspaceMap(xs, ys, reachable, out[0], out[1], admissible, out[2], out[3], float(margin), params)
