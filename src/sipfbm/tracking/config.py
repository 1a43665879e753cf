"""Tracking runs: a scenario's ``[reference]`` table, and the controller that follows it.

The ``[reference]`` table of a scenario (positions in mm, times in s, angles in deg)::

    [reference]
    kind = "circle"              # "hold" | "step" | "line" | "circle" | "figure-eight" | "file"
    center_mm = [127.0, 127.0]   # circle, figure-eight
    radius_mm = 30.0             # circle
    amplitude_mm = [90.0, 50.0]  # figure-eight: half-widths in x and y
    period = 4.0                 # circle, figure-eight: s per turn (figure) at cruise
    cycles = 2                   # circle, figure-eight
    ramp = 4.0                   # circle, figure-eight, line: spin-up and slow-down time, s
    phase_deg = 0.0              # circle: starting angle
    from_mm = [60.0, 60.0]       # step, line (default: the base at z0)
    to_mm = [200.0, 100.0]       # step, line
    at_mm = [127.0, 127.0]       # hold (default: the base at z0)
    duration = 3.0               # step, line
    start = 0.5                  # when it starts moving, s
    path = "path.csv"            # file: t,xb,yb in s, m, m (relative to the scenario file)
    feedforward = true           # the model's lean and torques (sipfbm.tracking.feedforward), or none
    schedule = true              # gains scheduled over the workspace, or the scenario's fixed gains
    schedule_file = "s.npz"      # a saved schedule (sipfbm gains --schedule) instead of designing one
    grid = 17                    # nodes per axis of a designed schedule
    margin = 0.2                 # least singularity measure along the reference
    lean_limit_deg = 10.0        # largest lean the reference may need

Without ``z0_deg`` a tracking scenario starts balanced at rest where the reference starts; without
``t_final`` it lasts until the reference ends, plus 1 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core.checks import is_real, real
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.tracking.references import (
    DEFAULT_LEAN_LIMIT,
    DEFAULT_MARGIN,
    Circle,
    FigureEight,
    Hold,
    Line,
    Reference,
    Step,
    read_csv,
)

__all__ = ["DERIVED_KEYS", "KINDS", "ReferenceSpec", "build_controller", "spec_from_description", "spec_from_table",
           "to_table"]

#: The kinds of reference a ``[reference]`` table can name.
KINDS = ("hold", "step", "line", "circle", "figure-eight", "file")
#: Keys each kind takes (besides the control keys).
_KIND_KEYS = {
    "hold": {"at_mm"},
    "step": {"from_mm", "to_mm", "duration", "start"},
    "line": {"from_mm", "to_mm", "duration", "ramp", "start"},
    "circle": {"center_mm", "radius_mm", "period", "cycles", "ramp", "phase_deg", "start"},
    "figure-eight": {"center_mm", "amplitude_mm", "period", "cycles", "ramp", "start"},
    "file": {"path"},
}
_CONTROL_KEYS = {"kind", "feedforward", "schedule", "schedule_file", "grid", "margin", "lean_limit_deg"}
#: Extra time a tracking scenario without ``t_final`` runs after its reference ends, s.
SETTLE_TIME = 1.0
#: Keys :meth:`ReferenceSpec.describe` adds to the ``[reference]`` table (when the reference moves, s); not
#: settings: :func:`spec_from_description` checks them against the rebuilt reference.
DERIVED_KEYS = ("start_s", "end_s")


@dataclass(frozen=True)
class ReferenceSpec:
    """A scenario's ``[reference]`` table, checked.

    Attributes
    ----------
    reference : Reference
        The base path.
    feedforward : bool
        Use the model's feedforward (else regulate to the moving set point).
    schedule : bool
        Schedule the gains over the workspace (else the scenario's fixed gains).
    schedule_file : pathlib.Path or None
        A saved schedule to use instead of designing one.
    grid : int
        Nodes per axis of a designed schedule.
    margin : float
        Least singularity measure along the reference.
    lean_limit : float
        Largest lean, rad.
    """

    reference: Reference
    feedforward: bool = True
    schedule: bool = True
    schedule_file: Path | None = None
    grid: int = 17
    margin: float = DEFAULT_MARGIN
    lean_limit: float = DEFAULT_LEAN_LIMIT

    def describe(self) -> dict[str, Any]:
        """The spec as a JSON-ready dict: its ``[reference]`` table (:func:`to_table`) and :data:`DERIVED_KEYS`.

        What a run's description (``LOG.json``) and a simulation's summary record;
        :func:`spec_from_description` rebuilds the spec from it.
        """
        return {**to_table(self), "start_s": float(self.reference.start), "end_s": float(self.reference.end)}


def _to_mm(point) -> list[float]:
    return [1e3 * float(v) for v in point]


def _reference_table(ref: Reference) -> dict[str, Any]:
    """The kind's keys of a ``[reference]`` table that rebuild ``ref`` (every default resolved)."""
    if isinstance(ref, Hold):
        return {"kind": "hold", "at_mm": _to_mm(ref.point)}
    if isinstance(ref, (Step, Line)):
        out = {"kind": ref.kind, "from_mm": _to_mm(ref.a), "to_mm": _to_mm(ref.b), "duration": ref.duration,
               "start": ref.start}
        return {**out, "ramp": ref.ramp} if isinstance(ref, Line) else out
    if isinstance(ref, (Circle, FigureEight)):
        out = {"kind": ref.kind, "center_mm": _to_mm(ref.center), "period": ref.period, "cycles": ref.cycles,
               "ramp": ref.ramp, "start": ref.start}
        if isinstance(ref, Circle):
            return {**out, "radius_mm": 1e3 * ref.radius, "phase_deg": math.degrees(ref.phase)}
        return {**out, "amplitude_mm": _to_mm(ref.amplitude)}
    path = getattr(ref, "path", None)
    if ref.kind != "file" or path is None:
        raise SettingsError(f"{ref!r} cannot be written as a [reference] table (only the shipped kinds and a "
                            "reference file can)", ("reference",))
    return {"kind": "file", "path": str(Path(path).absolute())}


def to_table(spec: ReferenceSpec) -> dict[str, Any]:
    """The ``[reference]`` table of a spec: what a scenario file would say (mm, deg, s), every default resolved.

    The one serialised form of a reference: :func:`spec_from_table` rebuilds the same spec from it,
    whatever the scenario's start (a file's path is written absolute).

    Parameters
    ----------
    spec : ReferenceSpec
        The spec.

    Returns
    -------
    dict
        JSON- and TOML-ready.

    Raises
    ------
    SettingsError
        A reference that is none of :data:`KINDS` (e.g. a :class:`~sipfbm.tracking.references.SplinePath` made from
        samples in memory, with no file).
    """
    out = _reference_table(spec.reference)
    out.update({"feedforward": spec.feedforward, "schedule": spec.schedule, "grid": spec.grid,
                "margin": spec.margin, "lean_limit_deg": math.degrees(spec.lean_limit)})
    if spec.schedule_file is not None:
        out["schedule_file"] = str(Path(spec.schedule_file).absolute())
    return out


def spec_from_description(described: Any, where: str, *, error: type[Exception] = SettingsError) -> ReferenceSpec:
    """Rebuild a spec from :meth:`ReferenceSpec.describe` (a ``[reference]`` table and :data:`DERIVED_KEYS`).

    Parameters
    ----------
    described : dict
        The description (e.g. ``LOG.json``'s ``run.reference``).
    where : str
        Where it came from, in front of every message.
    error : exception class
        What to raise.

    Returns
    -------
    ReferenceSpec

    Raises
    ------
    exception
        ``error``: as :func:`spec_from_table`, or derived times that disagree with the rebuilt reference.
    """
    if not isinstance(described, dict):
        raise error(f"{where} must be a table")
    spec = spec_from_table({k: v for k, v in described.items() if k not in DERIVED_KEYS}, where, error=error)
    for key, value in zip(DERIVED_KEYS, (spec.reference.start, spec.reference.end)):
        recorded = described.get(key, value)
        if not (is_real(recorded) and abs(recorded - value) <= 1e-9 * (1 + abs(value))):
            raise error(f"{where}: key {key!r} = {described[key]!r} is not the rebuilt reference's {value!r} s"[:300])
    return spec


def _mm(table: dict, key: str, where: str, error, default=None) -> np.ndarray | None:
    if key not in table:
        if default is None:
            raise error(f"{where}: missing key {key!r} (a point [x, y] in mm)")
        return default
    v = table[key]
    if not isinstance(v, list) or len(v) != 2:
        raise error(f"{where}: key {key!r} must be a list of 2 numbers (mm), got {str(v)[:60]}")
    return 1e-3 * np.array([real(x, f"{where}: key {key!r}[{i}]", error=error, unit="mm", minimum=-1e6,
                                 maximum=1e6) for i, x in enumerate(v)])


def _flag(table: dict, key: str, where: str, error, default: bool) -> bool:
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise error(f"{where}: key {key!r} must be true or false, got {v!r}"[:200])
    return v


def _make_reference(kind: str, table: dict, where: str, error, start_base, base_dir: Path | None) -> Reference:
    def num(key, default=None, **kw):
        if key not in table:
            if default is None:
                raise error(f"{where}: missing key {key!r}")
            return default
        return real(table[key], f"{where}: key {key!r}", error=error, **kw)

    if kind == "hold":
        return Hold(_mm(table, "at_mm", where, error, start_base))
    if kind in ("step", "line"):
        a, b = _mm(table, "from_mm", where, error, start_base), _mm(table, "to_mm", where, error)
        duration = num("duration", positive=True, maximum=1e5)
        if kind == "step":
            return Step(a, b, duration, start=num("start", 0.0, minimum=0.0, maximum=1e5))
        return Line(a, b, duration, ramp=num("ramp", duration / 4, minimum=0.0, maximum=1e5),
                    start=num("start", 0.0, minimum=0.0, maximum=1e5))
    if kind in ("circle", "figure-eight"):
        common = dict(period=num("period", positive=True, maximum=1e5), cycles=num("cycles", 1.0, positive=True,
                                                                                 maximum=1e4),
                      ramp=num("ramp", -1.0, minimum=0.0, maximum=1e5) if "ramp" in table else None,
                      start=num("start", 0.0, minimum=0.0, maximum=1e5))
        center = _mm(table, "center_mm", where, error)
        if kind == "circle":
            return Circle(center, 1e-3 * num("radius_mm", positive=True, maximum=1e6),
                          phase=math.radians(num("phase_deg", 0.0, minimum=-1e4, maximum=1e4)), **common)
        return FigureEight(center, _mm(table, "amplitude_mm", where, error), **common)
    path = table.get("path")
    if not isinstance(path, str) or not path:
        raise error(f"{where}: key 'path' must be the name of a CSV file t,xb,yb")
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return read_csv(p)


def spec_from_table(table: Any, where: str, *, error: type[Exception] = SettingsError, start_base=None,
                    base_dir: Path | None = None) -> ReferenceSpec:
    """A :class:`ReferenceSpec` from a parsed ``[reference]`` table (see the module docstring).

    Parameters
    ----------
    table : dict
        The table.
    where : str
        Where it came from, in front of every message (``"scenario.toml: [reference]"``).
    error : exception class
        What to raise, with a one-line message naming the key.
    start_base : array_like of 2 floats, optional
        The base at the scenario's start, m: the default of ``at_mm`` and ``from_mm``.
    base_dir : pathlib.Path, optional
        Directory a relative ``path`` is taken from.

    Returns
    -------
    ReferenceSpec

    Raises
    ------
    exception
        ``error``, for an unknown kind or key, a missing or invalid value, or an unreadable file.
    """
    if not isinstance(table, dict):
        raise error(f"{where} must be a table")
    kind = table.get("kind")
    if kind not in KINDS:
        raise error(f"{where}: key 'kind' must be one of {', '.join(KINDS)}, got {kind!r}"[:300])
    allowed = _KIND_KEYS[kind] | _CONTROL_KEYS
    extra = sorted(set(table) - allowed)
    if extra:
        raise error(f"{where}: unknown key {extra[0]!r} for kind {kind!r} (known: {', '.join(sorted(allowed))})")
    try:
        reference = _make_reference(kind, table, where, error, None if start_base is None else
                                    np.asarray(start_base, float), base_dir)
    except SettingsError as exc:
        if isinstance(exc, error):
            raise
        raise error(f"{where}: {exc}") from None
    sched_file = table.get("schedule_file")
    if sched_file is not None and not (isinstance(sched_file, str) and sched_file):
        raise error(f"{where}: key 'schedule_file' must be the name of a .npz file")
    if sched_file is not None and not Path(sched_file).is_absolute() and base_dir is not None:
        sched_file = str(base_dir / sched_file)
    return ReferenceSpec(
        reference=reference, feedforward=_flag(table, "feedforward", where, error, True),
        schedule=_flag(table, "schedule", where, error, True) or sched_file is not None,
        schedule_file=None if sched_file is None else Path(sched_file),
        grid=real(table.get("grid", 17), f"{where}: key 'grid'", error=error, integer=True, minimum=4, maximum=101),
        margin=real(table.get("margin", DEFAULT_MARGIN), f"{where}: key 'margin'", error=error, minimum=0.0,
                    maximum=0.99),
        lean_limit=math.radians(real(table.get("lean_limit_deg", math.degrees(DEFAULT_LEAN_LIMIT)),
                                     f"{where}: key 'lean_limit_deg'", error=error, positive=True, maximum=90.0)))


def build_controller(spec: ReferenceSpec, params: Parameters, *, gains: str = "paper", dt: float | None = None,
                     tau_limit: float | None = None, schedule=None):
    """The tracking controller of a reference spec for the rig ``params``; refuses an infeasible reference.

    Parameters
    ----------
    spec : ReferenceSpec
        What to follow and how.
    params : Parameters
        The rig.
    gains : {"paper", "lqr", "dlqr", "zero"}
        The fixed gains when ``spec.schedule`` is false (:func:`sipfbm.control.design_controller`); with a
        schedule, ``dlqr`` designs it on the ZOH model at ``dt``, anything else by continuous LQR.
    dt : float or None
        Sampling period, s.
    tau_limit : float, optional
        Torque limit, N m.
    schedule : GainSchedule, optional
        A schedule already designed for this rig (else one is read from ``spec.schedule_file`` or designed).

    Returns
    -------
    TrackingController

    Raises
    ------
    InfeasibleReferenceError
        The reference leaves the workspace or its margin, or needs too much lean (where and when).
    ScheduleError
        A schedule file for another rig, or unreadable.
    """
    from sipfbm.control.design import design_controller
    from sipfbm.control.schedule import GainSchedule, MovingSetPoint, TrackingController, design_schedule
    from sipfbm.tracking.feedforward import feedforward
    from sipfbm.tracking.references import check_reference

    ref = spec.reference
    check_reference(ref, params, margin=spec.margin, lean_limit=spec.lean_limit)
    if spec.feedforward:
        plan = feedforward(ref, params, margin=spec.margin, lean_limit=spec.lean_limit)
    else:
        plan = MovingSetPoint(ref, params)
    if not spec.schedule:
        return TrackingController(plan, design_controller(gains, params, dt).K, tau_limit)
    if schedule is None and spec.schedule_file is not None:
        schedule = GainSchedule.load(spec.schedule_file, params)
    if schedule is None:
        schedule = design_schedule(params, grid=spec.grid, dt=dt if gains == "dlqr" else None)
    schedule.check_params(params)
    return TrackingController(plan, schedule, tau_limit)

