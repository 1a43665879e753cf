"""A planned move in a benchmark: the plan file as plain data, its TVLQR, and the base's end distance to its goal.

``sipfbm benchmark --plan plan.npz`` scores the TVLQR along a plan written by
``sipfbm plan`` (:mod:`sipfbm.optimal.execute`). The benchmark's
:class:`~sipfbm.benchmark.plan.Plan` carries the plan file itself (its bytes,
base64, with its name and SHA-256), so that a chunk stays a pure function of
plain data (a Dask worker needs no file) and a resume with another plan file is
refused. Every run starts at the plan's start state (plus the criterion's
initial tilt), runs the criterion's perturbations while the TVLQR, designed on
the nominal rig, follows the plan, and succeeds only if, besides the usual
balance rule, the base ends within :data:`GOAL_TOLERANCE` of the plan's goal.

Decoding a plan needs NumPy only; building its TVLQR needs CasADi.
"""

from __future__ import annotations

import base64
import hashlib
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters

#: The controller spec of the plan's own TVLQR (valid only in a benchmark with a plan).
TVLQR_SPEC = "tvlqr"
#: The base must end within this distance of the plan's goal, m (:data:`sipfbm.optimal.execute.GOAL_TOLERANCE`).
GOAL_TOLERANCE = 1e-3
#: Default settling time after the plan's end, s (the run lasts the plan plus this).
SETTLE_S = 3.0


def move_data(path: str | Path, params: Parameters) -> dict:
    """The plan file at ``path`` as a benchmark's ``move``: ``{"file", "sha256", "npz"}`` (base64 bytes).

    Parameters
    ----------
    path : str or Path
        A ``.npz`` written by ``sipfbm plan``.
    params : Parameters
        The nominal rig: the plan must be for it (:func:`sipfbm.optimal.execute.check_plan`).

    Returns
    -------
    dict

    Raises
    ------
    SettingsError
        Naming ``plan``: unreadable (missing, a directory, a FIFO, a device, over
        :data:`sipfbm.optimal.planio.MAX_PLAN_BYTES`), not a plan, or a plan for other parameters or
        the other branch. The file is read once: the bytes checked are the bytes carried.
    """
    from sipfbm.optimal import planio
    from sipfbm.optimal.execute import check_plan
    from sipfbm.optimal.plan import Plan

    path = Path(path)
    raw = planio.read(path)
    check_plan(planio.load(Plan, raw, str(path)), params, repr(str(path)))
    return {"file": path.name, "sha256": hashlib.sha256(raw).hexdigest(), "npz": base64.b64encode(raw).decode()}


def decode(move: dict):
    """The :class:`sipfbm.optimal.plan.Plan` of a ``move`` (checked against its SHA-256; cached by it).

    Parameters
    ----------
    move : dict
        :func:`move_data`'s form.

    Returns
    -------
    sipfbm.optimal.plan.Plan

    Raises
    ------
    SettingsError
        Naming ``plan``: keys missing, bytes that do not match the hash, or not a plan.
    """
    if not (isinstance(move, dict) and {"file", "sha256", "npz"} <= set(move)):
        raise SettingsError("a benchmark's plan must have the keys file, sha256 and npz", ("plan",))
    return _decode(str(move["file"]), str(move["sha256"]), str(move["npz"]))


@lru_cache(maxsize=8)
def _decode(name: str, sha256: str, npz: str):
    from sipfbm.optimal import planio
    from sipfbm.optimal.plan import Plan

    try:
        raw = base64.b64decode(npz.encode(), validate=True)
    except ValueError:
        raise SettingsError(f"the plan {name!r} in the benchmark is not base64", ("plan",)) from None
    if hashlib.sha256(raw).hexdigest() != sha256:
        raise SettingsError(f"the plan {name!r} in the benchmark does not match its sha256", ("plan",))
    return planio.load(Plan, raw, name)


def describe(move: dict) -> dict:
    """What a report says of a ``move``: file, sha256, start and goal (mm), duration (s); no bytes.

    Parameters
    ----------
    move : dict
    """
    p = decode(move)
    return {"file": move["file"], "sha256": move["sha256"], "start_mm": [1e3 * v for v in p.start],
            "goal_mm": [1e3 * v for v in p.goal], "duration_s": p.duration}


def start_state(move: dict) -> np.ndarray:
    """The plan's start state, shape (8,).

    Parameters
    ----------
    move : dict
        :func:`move_data`'s form.
    """
    return np.array(decode(move).z[0], dtype=float)


def controller_of(spec: str, params: Parameters, dt: float, move: dict | None):
    """The controller of ``spec``: the plan's TVLQR for :data:`TVLQR_SPEC`, else the registry's.

    Parameters
    ----------
    spec : str
    params : Parameters
        The nominal rig (the design).
    dt : float
        s.
    move : dict or None
        The benchmark's plan.

    Raises
    ------
    ControllerError
        ``tvlqr`` without a plan, or as :func:`sipfbm.scenario.controllers.build`.
    OptionalDependencyError
        ``tvlqr`` without CasADi.
    """
    from sipfbm.scenario.controllers import ControllerError, build

    if spec != TVLQR_SPEC:
        return build(spec, params, dt)
    if move is None:
        raise ControllerError("the controller 'tvlqr' follows a plan: give --plan plan.npz", ("controller",))
    return _tvlqr(move["sha256"], move["npz"], move["file"], float(dt))


@lru_cache(maxsize=4)
def _tvlqr(sha256: str, npz: str, name: str, dt: float):
    from sipfbm.optimal.execute import plan_controller

    return plan_controller(_decode(name, sha256, npz), dt)


def goal_distance(z_end: np.ndarray, move: dict, params: Parameters) -> float:
    """Distance of the base at the state ``z_end`` from the plan's goal, m (the nominal rig's kinematics).

    Parameters
    ----------
    z_end : numpy.ndarray, shape (8,)
    move : dict
    params : Parameters
        The rig whose kinematics place the base (the run's plant).

    Returns
    -------
    float
        NaN for a non-finite state.
    """
    if not np.all(np.isfinite(z_end)):
        return math.nan
    p = decode(move)
    x, y = kin.direct(z_end[S.Q1], z_end[S.Q2], params, branch=p.branch)
    return float(math.hypot(x - p.goal[0], y - p.goal[1]))
