"""A :class:`~sipfbm.optimal.plan.Plan` as ``.npz``, written atomically through :mod:`sipfbm.outputs`."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .. import state as S
from ..errors import SettingsError
from ..outputs import Staged

#: Format tag stored in every plan file.
FORMAT = "sipfbm-plan-1"


def save(plan, path: Path) -> Path:
    """Write ``plan`` to ``path`` (temporary file, then rename); returns ``path``.

    Parameters
    ----------
    plan : Plan
    path : pathlib.Path
    """
    meta = {"format": FORMAT, "status": plan.status, "objective": plan.objective, "cost": plan.cost,
            "start": list(plan.start), "goal": list(plan.goal), "options": asdict(plan.options),
            "branch": plan.branch, "iterations": plan.iterations, "wall_time_s": plan.wall_time_s,
            "state_names": list(S.STATE_NAMES)}
    arrays = {"t": plan.t, "z": plan.z, "tau": plan.tau, "params": plan.params, "meta": np.array(json.dumps(meta))}
    with Staged(path.parent if str(path.parent) else ".") as staged:
        staged.write(path.name, lambda fh: np.savez(fh, **arrays), binary=True)
        staged.commit()
    return path


def load(cls, path: Path):
    """Read a plan file written by :func:`save`.

    Parameters
    ----------
    cls : type
        :class:`~sipfbm.optimal.plan.Plan`.
    path : pathlib.Path

    Raises
    ------
    SettingsError
        Not a readable plan file.
    """
    from .plan_options import PlanOptions

    try:
        with np.load(path, allow_pickle=False) as data:
            t, z, tau, params = (np.array(data[k], dtype=float) for k in ("t", "z", "tau", "params"))
            meta = json.loads(str(data["meta"]))
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise SettingsError(f"{str(path)!r} is not a sipfbm plan file ({exc})", ("plan",)) from None
    n = len(t) - 1
    ok = (meta.get("format") == FORMAT and n >= 1 and z.shape == (n + 1, S.N_STATE)
          and tau.shape == (n, S.N_INPUT) and params.shape == (18,)
          and all(np.all(np.isfinite(a)) for a in (t, z, tau, params)) and np.all(np.diff(t) > 0))
    if not ok:
        raise SettingsError(f"{str(path)!r} is not a valid sipfbm plan file (format, shapes or values)", ("plan",))
    return cls(t, z, tau, meta["status"], meta["objective"], float(meta["cost"]), tuple(meta["start"]),
               tuple(meta["goal"]), PlanOptions(**meta["options"]), int(meta["branch"]), params,
               int(meta["iterations"]), float(meta["wall_time_s"]))
