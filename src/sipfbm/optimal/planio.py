"""A :class:`~sipfbm.optimal.plan.Plan` as ``.npz``, written atomically through :mod:`sipfbm.core.outputs`.

Read back safely: a regular file of bounded size, read once, its arrays without pickles
(:mod:`sipfbm.core.files`); any other file is one :class:`~sipfbm.core.errors.SettingsError` naming it.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.files import npz_arrays, read_bytes
from sipfbm.core.errors import SettingsError
from sipfbm.core.outputs import Staged
from sipfbm.model.casadi_form import N_EXTENDED, N_TABLE

#: Format tag stored in every plan file.
FORMAT = "sipfbm-plan-1"
#: Largest plan file, bytes (a plan of 2000 intervals, the most :class:`PlanOptions` allows, is about 200 kB).
MAX_PLAN_BYTES = 16 << 20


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


def read(path: Path) -> bytes:
    """The bytes of the plan file at ``path``: a regular file of at most :data:`MAX_PLAN_BYTES`.

    Parameters
    ----------
    path : pathlib.Path

    Raises
    ------
    SettingsError
        Naming ``plan``: missing, a directory, a FIFO, a device, or too large.
    """
    return read_bytes(path, MAX_PLAN_BYTES, _refusal(repr(str(path))), "file")


def load(cls, source: Path | bytes, name: str | None = None):
    """Read a plan file written by :func:`save`, from its path or its bytes.

    Parameters
    ----------
    cls : type
        :class:`~sipfbm.optimal.plan.Plan`.
    source : pathlib.Path or bytes
        The file (:func:`read`), or its content.
    name : str, optional
        How the messages name ``source`` (default: its path).

    Raises
    ------
    SettingsError
        Naming ``plan``: not a readable plan file (as :func:`read`; not an ``.npz`` of plain arrays, arrays
        of the wrong kind or shape, non-finite values, a description that is not a plan's).
    """
    where = repr(str(source) if name is None else name)
    refuse = _refusal(where)
    raw = source if isinstance(source, bytes) else read(source)
    arrays = npz_arrays(raw, MAX_PLAN_BYTES, refuse)
    missing = [k for k in ("t", "z", "tau", "params", "meta") if k not in arrays]
    if missing:
        raise refuse(f"KeyError: {missing[0]!r}")
    numeric = [arrays[k] for k in ("t", "z", "tau", "params")]
    if not all(a.dtype.kind in "fi" for a in numeric) or arrays["meta"].dtype.kind != "U":
        raise refuse("arrays of the wrong kind")
    try:
        t, z, tau, params = (np.array(a, dtype=float) for a in numeric)
        meta = json.loads(str(arrays["meta"]))
    except (KeyError, ValueError, TypeError) as exc:
        raise refuse(f"{type(exc).__name__}: {exc}") from None
    except RecursionError:
        raise refuse("its description is nested too deeply") from None
    n = len(t) - 1 if t.ndim == 1 else 0
    ok = (isinstance(meta, dict) and meta.get("format") == FORMAT and n >= 1 and z.shape == (n + 1, S.N_STATE)
          and tau.shape == (n, S.N_INPUT) and params.shape in ((N_TABLE,), (N_EXTENDED,))
          and all(np.all(np.isfinite(a)) for a in (t, z, tau, params)) and np.all(np.diff(t) > 0))
    if not ok:
        raise SettingsError(f"{where} is not a valid sipfbm plan file (format, shapes or values)", ("plan",))
    return _plan(cls, t, z, tau, params, meta, where)


def _plan(cls, t, z, tau, params, meta: dict, where: str):
    """The plan of checked arrays and a description (its entries checked by the plan's constructor)."""
    from sipfbm.optimal.plan_options import PlanOptions

    try:
        return cls(t, z, tau, meta["status"], meta["objective"], float(meta["cost"]), tuple(meta["start"]),
                   tuple(meta["goal"]), PlanOptions(**meta["options"]), int(meta["branch"]), params,
                   int(meta["iterations"]), float(meta["wall_time_s"]))
    except SettingsError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:  # arrays right, description not
        raise SettingsError(f"{where} is not a valid sipfbm plan file ({type(exc).__name__}: {exc})",
                            ("plan",)) from None


def _refusal(where: str):
    """``reason -> SettingsError`` for the plan file named ``where``."""
    def refuse(reason: str) -> SettingsError:
        return SettingsError(f"{where} is not a sipfbm plan file ({reason})", ("plan",))

    return refuse
