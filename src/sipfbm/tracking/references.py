"""Base references: where the pendulum base should be, and its time derivatives.

A reference is a path of the pendulum base ``(xb, yb)`` in the plane of the
five-bar (m) as a function of time (s). Every reference gives its position and
its first three time derivatives, vectorized over ``t``::

    ref = Circle(center=(0.127, 0.127), radius=0.03, period=4.0, cycles=2)
    s = ref.evaluate(t)          # ReferenceSample: position, velocity, acceleration, jerk, each t.shape + (2,)

========================  ====================================================================
class                     path
========================  ====================================================================
:class:`Hold`             stay at one point
:class:`Step`             minimum-jerk move to another point in a given time
:class:`Line`             along a segment at constant speed, with smooth speed-up and slow-down
:class:`Circle`           ``cycles`` turns of a circle of given period, spun up and down smoothly
:class:`FigureEight`      a Lissajous figure-eight ``(sin p, sin 2p)``, spun up and down smoothly
:class:`SplinePath`       a user's ``t, xb, yb`` samples (:func:`read_csv`), quintic spline
========================  ====================================================================

Every reference starts at rest at ``t = start`` (it holds its first point before
that), ends at rest at ``end`` and holds its last point afterwards, so that a
run can start with the pendulum balanced at ``ref.evaluate(0).position``.
Position, velocity and acceleration are continuous everywhere; the jerk is
continuous except where a :class:`Step` starts and ends.

Feasibility (:func:`check_reference`): every point must be reachable in the
working mode, on the model's assembly branch, at least ``margin`` away from both
kinds of singularity (the dimensionless measures of
:func:`sipfbm.model.kinematics.singularity_measure`), and the lean it needs, estimated
as ``atan(|a| / g)`` (the quasi-static lean of a point mass), must stay below a
limit. A reference that fails is refused with :class:`InfeasibleReferenceError`
saying what, where and when.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from sipfbm.core.checks import real
from sipfbm.core.errors import KinematicsError, SettingsError
from sipfbm.core.params import Parameters

__all__ = [
    "Circle", "DEFAULT_LEAN_LIMIT", "DEFAULT_MARGIN", "FigureEight", "Hold", "InfeasibleReferenceError", "Line",
    "Reference", "ReferenceSample", "SplinePath", "Step", "Tabulated", "check_reference", "read_csv",
]

#: Default distance from both kinds of singularity a reference must keep (dimensionless, see
#: :func:`sipfbm.model.kinematics.singularity_measure`): 0.2 is about 11.5 deg of a leg from stretched
#: or folded, and of links 2, 3 from collinear.
DEFAULT_MARGIN = 0.2
#: Default largest lean a reference may need, rad (10 deg).
DEFAULT_LEAN_LIMIT = math.radians(10.0)
#: Fewest rows of a reference file (a quintic spline needs six).
MIN_CSV_ROWS = 6
#: Largest reference file, bytes.
MAX_CSV_BYTES = 64 << 20
#: Header of a reference file.
CSV_HEADER = ("t", "xb", "yb")


class InfeasibleReferenceError(SettingsError):
    """A reference the rig cannot follow: out of reach, too near a singularity, or needing too much lean.

    Parameters
    ----------
    message : str
        One line saying what, where (m) and when (s).
    reason : str
        ``"unreachable"``, ``"branch"``, ``"serial"``, ``"parallel"`` or ``"lean"``.
    t : float
        The first time the reference fails, s.
    position : tuple of float
        The base position there, m.
    """

    def __init__(self, message: str, reason: str, t: float, position: tuple[float, float]) -> None:
        super().__init__(message, ("reference",))
        self.reason = reason
        self.t = t
        self.position = position


class ReferenceSample(NamedTuple):
    """A reference and its time derivatives at some times; each field has shape ``t.shape + (2,)``.

    Attributes
    ----------
    position : numpy.ndarray
        ``(xb, yb)``, m.
    velocity : numpy.ndarray
        m/s.
    acceleration : numpy.ndarray
        m/s^2.
    jerk : numpy.ndarray
        m/s^3.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


# ------------------------------------------------------------------------- argument checks
def _point(value: Any, name: str) -> np.ndarray:
    try:
        ok = len(value) == 2
    except TypeError:
        ok = False
    if not ok:
        raise SettingsError(f"{name} must be a point (xb, yb) in m, got {value!r}", (name,))
    return np.array([real(v, f"{name}[{i}]", error=SettingsError, unit="m", minimum=-1e3, maximum=1e3)
                     for i, v in enumerate(value)], dtype=float)


#: Shortest time of a reference (a duration, period or ramp), s; a ramp may also be 0. Shorter ones only
#: overflow (1e-320 s) and no rig follows them.
MIN_TIME = 1e-6


def _time(value: Any, name: str, *, positive: bool = True) -> float:
    value = real(value, name, error=SettingsError, unit="s", positive=positive, minimum=None if positive else 0.0,
                 maximum=1e6)
    if 0.0 < value < MIN_TIME or (positive and value < MIN_TIME):
        raise SettingsError(f"{name} must be {'' if positive else '0 or '}at least {MIN_TIME:g} s, got {value!r}",
                            (name,))
    return value


def _times(t: npt.ArrayLike) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"reference times must be finite, got {arr!r}"[:200], ("t",))
    return arr


# ------------------------------------------------------------------------- timing laws
def _smoothstep(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """Quintic ``S = 10 tau^3 - 15 tau^4 + 6 tau^5`` on [0, 1] and its first three derivatives, tau clipped."""
    x = np.clip(tau, 0.0, 1.0)
    return (x**3 * (10 - 15 * x + 6 * x**2), 30 * x**2 * (1 - x) ** 2, 60 * x * (1 - x) * (1 - 2 * x),
            60 * (1 - 6 * x + 6 * x**2) * ((tau >= 0) & (tau <= 1)))


def _minimum_jerk(t: np.ndarray, t0: float, duration: float) -> tuple[np.ndarray, ...]:
    """Progress ``s`` from 0 to 1 between ``t0`` and ``t0 + duration`` and its time derivatives 1-3."""
    S, S1, S2, S3 = _smoothstep((t - t0) / duration)
    inside = (t > t0) & (t < t0 + duration)
    return S, S1 * inside / duration, S2 * inside / duration**2, S3 * inside / duration**3


def _cruise(t: np.ndarray, t0: float, distance: float, speed: float, ramp: float) -> tuple[np.ndarray, ...]:
    """Distance ``s`` covered at ``speed`` with quintic speed-up and slow-down ramps of ``ramp`` s.

    The speed is ``speed * S(t / ramp)`` on the first ramp (``S`` the quintic smoothstep), ``speed``
    in between, mirrored on the last ramp; the total is ``distance``, the total time
    ``distance / speed + ramp``. Position, speed and acceleration are continuous, the jerk too.
    """
    total = distance / speed + ramp
    u = t - t0
    s, v, a, j = (np.zeros_like(u) for _ in range(4))
    cruise = (u >= ramp) & (u <= total - ramp)
    s[cruise] = speed * (ramp / 2 + (u[cruise] - ramp))
    v[cruise] = speed
    if ramp > 0:
        for part, tau, sign in (((u > 0) & (u < ramp), u / ramp, 1.0),
                                ((u > total - ramp) & (u < total), (total - u) / ramp, -1.0)):
            x = tau[part]
            S, S1, S2, _ = _smoothstep(x)
            integral = ramp * x**4 * (2.5 - 3 * x + x**2)  # int_0^x S, times ramp
            s[part] = speed * integral if sign > 0 else distance - speed * integral
            v[part] = speed * S
            a[part] = sign * speed * S1 / ramp
            j[part] = speed * S2 / ramp**2
    s[u >= total] = distance
    return s, v, a, j


def _chain(f: tuple[np.ndarray, ...], p: tuple[np.ndarray, ...]) -> ReferenceSample:
    """Time derivatives of ``f(p(t))`` from ``f^(k)(p)`` (shape (..., 2)) and ``p^(k)(t)`` (shape (...)), k <= 3."""
    f0, f1, f2, f3 = f
    _, p1, p2, p3 = (x[..., None] for x in p)
    return ReferenceSample(f0, f1 * p1, f2 * p1**2 + f1 * p2, f3 * p1**3 + 3 * f2 * p1 * p2 + f1 * p3)


# ------------------------------------------------------------------------- references
class Reference:
    """Base class: a path of the pendulum base with its time derivatives (see the module docstring).

    Subclasses set :attr:`start` and :attr:`end` (s) and implement :meth:`evaluate`.
    """

    #: First time the reference moves, s.
    start: float = 0.0
    #: Last time the reference moves, s; it holds still afterwards.
    end: float = 0.0
    #: Name of the kind, as in a scenario's ``[reference]`` table.
    kind: str = "reference"

    def evaluate(self, t: npt.ArrayLike) -> ReferenceSample:
        """Position and time derivatives at ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.

        Returns
        -------
        ReferenceSample
            Each field of shape ``numpy.shape(t) + (2,)``.
        """
        raise NotImplementedError

    def position(self, t: npt.ArrayLike) -> np.ndarray:
        """``(xb, yb)`` at ``t``, m, shape ``numpy.shape(t) + (2,)``.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.
        """
        return self.evaluate(t).position

    def describe(self) -> dict[str, Any]:
        """The reference as a JSON-ready dict (kind, its settings in SI units, start and end times)."""
        out = {"kind": self.kind, "start_s": self.start, "end_s": self.end}
        out.update({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self._settings().items()})
        return out

    def _settings(self) -> dict[str, Any]:
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={(v.tolist() if isinstance(v, np.ndarray) else v)!r}"
                         for k, v in self._settings().items())
        return f"{type(self).__name__}({args})"


class Hold(Reference):
    """Stay at ``point``.

    Parameters
    ----------
    point : tuple of 2 floats
        ``(xb, yb)``, m.
    """

    kind = "hold"

    def __init__(self, point) -> None:
        self.point = _point(point, "point")

    def evaluate(self, t: npt.ArrayLike) -> ReferenceSample:
        """See :meth:`Reference.evaluate`.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.
        """
        shape = _times(t).shape + (2,)
        zero = np.zeros(shape)
        return ReferenceSample(np.broadcast_to(self.point, shape).copy(), zero, zero.copy(), zero.copy())

    def _settings(self) -> dict[str, Any]:
        return {"point": self.point}


class _Straight(Reference):
    """A move along the segment ``a -> b`` with a timing law ``s(t)`` from 0 to 1."""

    def __init__(self, a, b, start: float) -> None:
        self.a = _point(a, "start_point")
        self.b = _point(b, "end_point")
        self.start = _time(start, "start", positive=False)

    def _law(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def evaluate(self, t: npt.ArrayLike) -> ReferenceSample:
        """See :meth:`Reference.evaluate`.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.
        """
        t = _times(t)
        d = self.b - self.a
        s, s1, s2, s3 = (x[..., None] for x in self._law(t))
        return ReferenceSample(self.a + s * d, s1 * d, s2 * d, s3 * d)


class Step(_Straight):
    """A minimum-jerk move from ``start_point`` to ``end_point`` in ``duration`` s, beginning at ``start`` s.

    ``p(t) = a + (b - a) S((t - start) / duration)``, ``S(x) = 10 x^3 - 15 x^4 + 6 x^5``: the move of
    least integrated squared jerk between two rests. Peak acceleration ``5.77 |b - a| / duration^2``.

    Parameters
    ----------
    start_point : tuple of 2 floats
        Where it holds before the move, m.
    end_point : tuple of 2 floats
        Where it holds after, m.
    duration : float
        Length of the move, s.
    start : float
        When the move begins, s.
    """

    kind = "step"

    def __init__(self, start_point, end_point, duration: float, start: float = 0.0) -> None:
        super().__init__(start_point, end_point, start)
        self.duration = _time(duration, "duration")
        self.end = self.start + self.duration

    def _law(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        return _minimum_jerk(t, self.start, self.duration)

    def _settings(self) -> dict[str, Any]:
        return {"start_point": self.a, "end_point": self.b, "duration": self.duration, "start": self.start}


class Line(_Straight):
    """Along the segment ``start_point -> end_point`` at constant speed, with smooth speed-up and slow-down.

    The speed rises from 0 over ``ramp`` s (quintic smoothstep), stays constant, and falls back to 0 over
    the last ``ramp`` s; the move takes ``duration`` s in all.

    Parameters
    ----------
    start_point : tuple of 2 floats
        m.
    end_point : tuple of 2 floats
        m.
    duration : float
        Total time of the move, s.
    ramp : float, optional
        Speed-up (and slow-down) time, s, at most ``duration / 2``; default ``duration / 4``.
    start : float
        When the move begins, s.
    """

    kind = "line"

    def __init__(self, start_point, end_point, duration: float, ramp: float | None = None,
                 start: float = 0.0) -> None:
        super().__init__(start_point, end_point, start)
        self.duration = _time(duration, "duration")
        self.ramp = self.duration / 4 if ramp is None else _time(ramp, "ramp", positive=False)
        if self.ramp > self.duration / 2:
            raise SettingsError(f"ramp = {self.ramp!r} s must be at most half the duration ({self.duration!r} s)",
                                ("ramp",))
        self.end = self.start + self.duration

    def _law(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        return _cruise(t, self.start, 1.0, 1.0 / (self.duration - self.ramp), self.ramp)

    def _settings(self) -> dict[str, Any]:
        return {"start_point": self.a, "end_point": self.b, "duration": self.duration, "ramp": self.ramp,
                "start": self.start}


class _Periodic(Reference):
    """A closed path ``f(p)`` of period ``2 pi`` in the phase ``p``, driven by a cruise law."""

    def __init__(self, center, period: float, cycles: float, ramp: float | None, start: float) -> None:
        self.center = _point(center, "center")
        self.period = _time(period, "period")
        self.cycles = real(cycles, "cycles", error=SettingsError, positive=True, maximum=1e6)
        self.ramp = self.period if ramp is None else _time(ramp, "ramp", positive=False)
        self.start = _time(start, "start", positive=False)
        self.end = self.start + self.cycles * self.period + self.ramp

    def _shape(self, p: np.ndarray) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def evaluate(self, t: npt.ArrayLike) -> ReferenceSample:
        """See :meth:`Reference.evaluate`.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.
        """
        t = _times(t)
        law = _cruise(t, self.start, 2 * math.pi * self.cycles, 2 * math.pi / self.period, self.ramp)
        f = self._shape(law[0])
        return _chain((self.center + f[0],) + f[1:], law)


class Circle(_Periodic):
    """``cycles`` turns of the circle of ``radius`` about ``center``, one turn per ``period`` s, counter-clockwise.

    The angular rate rises smoothly from 0 to ``2 pi / period`` over ``ramp`` s and falls back to 0
    over the last ``ramp`` s (the run lasts ``cycles * period + ramp`` s). Starts at the angle
    ``phase`` (rad) from the +x axis. At cruise the acceleration is ``radius (2 pi / period)^2``.

    Parameters
    ----------
    center : tuple of 2 floats
        m.
    radius : float
        m.
    period : float
        Time of one turn at cruise, s.
    cycles : float
        Number of turns (need not be whole).
    ramp : float, optional
        Spin-up (and spin-down) time, s; default one period.
    phase : float
        Starting angle, rad.
    start : float
        When it starts moving, s.
    """

    kind = "circle"

    def __init__(self, center, radius: float, period: float, cycles: float = 1.0, ramp: float | None = None,
                 phase: float = 0.0, start: float = 0.0) -> None:
        super().__init__(center, period, cycles, ramp, start)
        self.radius = real(radius, "radius", error=SettingsError, unit="m", positive=True, maximum=1e3)
        self.phase = real(phase, "phase", error=SettingsError, unit="rad", minimum=-1e3, maximum=1e3)

    def _shape(self, p: np.ndarray) -> tuple[np.ndarray, ...]:
        c, s = np.cos(p + self.phase)[..., None], np.sin(p + self.phase)[..., None]
        r = self.radius
        return (r * np.concatenate([c, s], -1), r * np.concatenate([-s, c], -1),
                r * np.concatenate([-c, -s], -1), r * np.concatenate([s, -c], -1))

    def _settings(self) -> dict[str, Any]:
        return {"center": self.center, "radius": self.radius, "period": self.period, "cycles": self.cycles,
                "ramp": self.ramp, "phase": self.phase, "start": self.start}


class FigureEight(_Periodic):
    """The Lissajous figure-eight ``center + (ax sin p, ay sin 2p)``, one loop of ``p`` per ``period`` s.

    Timing as :class:`Circle`. Starts at the centre (the crossing point), heading up and right.

    Parameters
    ----------
    center : tuple of 2 floats
        The crossing point, m.
    amplitude : tuple of 2 floats
        Half-widths ``(ax, ay)`` of the figure, m.
    period : float
        Time of one whole figure at cruise, s.
    cycles : float
        Number of figures.
    ramp : float, optional
        Spin-up (and spin-down) time, s; default one period.
    start : float
        When it starts moving, s.
    """

    kind = "figure-eight"

    def __init__(self, center, amplitude, period: float, cycles: float = 1.0, ramp: float | None = None,
                 start: float = 0.0) -> None:
        super().__init__(center, period, cycles, ramp, start)
        self.amplitude = _point(amplitude, "amplitude")
        if not np.all(self.amplitude > 0):
            raise SettingsError(f"amplitude must be positive (m), got {self.amplitude.tolist()}", ("amplitude",))

    def _shape(self, p: np.ndarray) -> tuple[np.ndarray, ...]:
        ax, ay = self.amplitude
        s1, c1, s2, c2 = np.sin(p), np.cos(p), np.sin(2 * p), np.cos(2 * p)
        return tuple(np.stack(pair, -1) for pair in (
            (ax * s1, ay * s2), (ax * c1, 2 * ay * c2), (-ax * s1, -4 * ay * s2), (-ax * c1, -8 * ay * c2)))

    def _settings(self) -> dict[str, Any]:
        return {"center": self.center, "amplitude": self.amplitude, "period": self.period, "cycles": self.cycles,
                "ramp": self.ramp, "start": self.start}


class SplinePath(Reference):
    """A user's samples ``t, (xb, yb)`` interpolated by a quintic spline that starts and ends at rest.

    The spline (SciPy's ``make_interp_spline``, degree 5) passes through every sample and has zero
    velocity and acceleration at the first and last sample, so it joins the holds before and after
    smoothly; its jerk is continuous in between.

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing times, s, ``n >= 6``.
    xy : array_like, shape (n, 2)
        Base positions, m.
    source : str
        Where the samples came from (for messages).
    path : str or pathlib.Path, optional
        The file they were read from (:func:`read_csv`), kept so that a run's description can name it.
    """

    kind = "file"

    def __init__(self, t, xy, source: str = "samples", path: str | Path | None = None) -> None:
        from scipy.interpolate import make_interp_spline

        t = np.asarray(t, dtype=float)
        xy = np.asarray(xy, dtype=float)
        if t.ndim != 1 or xy.shape != (t.size, 2) or t.size < MIN_CSV_ROWS:
            raise SettingsError(f"{source}: a path needs at least {MIN_CSV_ROWS} samples of t, xb, yb, "
                                f"got t of shape {t.shape} and xy of shape {xy.shape}", ("reference",))
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise SettingsError(f"{source}: times and positions must be finite", ("reference",))
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            i = int(bad[0])
            raise SettingsError(f"{source}: t must increase strictly, but sample {i + 2} (t = {t[i + 1]!r} s) "
                                f"does not follow sample {i + 1} (t = {t[i]!r} s)", ("reference",))
        rest = [(1, np.zeros(2)), (2, np.zeros(2))]
        self._spline = make_interp_spline(t, xy, k=5, bc_type=(rest, rest))
        self._derivs = [self._spline.derivative(k) for k in (1, 2, 3)]
        self.t_samples, self.xy_samples, self.source = t, xy, source
        self.path = None if path is None else Path(path)
        self.start, self.end = float(t[0]), float(t[-1])

    def evaluate(self, t: npt.ArrayLike) -> ReferenceSample:
        """See :meth:`Reference.evaluate`.

        Parameters
        ----------
        t : float or array_like
            Time(s), s.
        """
        t = _times(t)
        tc = np.clip(t, self.start, self.end)
        moving = ((t > self.start) & (t < self.end))[..., None]
        out = [self._spline(tc)] + [d(tc) * moving for d in self._derivs]
        return ReferenceSample(*out)

    def _settings(self) -> dict[str, Any]:
        return {"path": self.source, "samples": int(self.t_samples.size)}


def read_csv(path: str | Path) -> SplinePath:
    """A reference from a CSV file with the header ``t,xb,yb`` (s, m, m) and at least six rows.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    SplinePath

    Raises
    ------
    SettingsError
        Unreadable, not a regular file, another header, a row that is not three finite numbers (the
        message names its line), fewer than six rows, or times that do not increase strictly.
        ``exc.settings == ("reference",)``.
    """
    from sipfbm.core.files import read_text

    def refuse(message: str) -> SettingsError:
        return SettingsError(f"reference file {str(path)!r}: {message}", ("reference",))

    text = read_text(path, MAX_CSV_BYTES, lambda m: SettingsError(m, ("reference",)), "reference file")
    try:
        rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    except csv.Error as exc:
        raise refuse(f"not CSV ({exc})") from None
    if not rows or tuple(c.strip() for c in rows[0]) != CSV_HEADER:
        got = ",".join(rows[0])[:60] if rows else "an empty file"
        raise refuse(f"the first line must be the header t,xb,yb, got {got!r}")
    values = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != 3:
            raise refuse(f"line {line} has {len(row)} values, expected 3 (t, xb, yb)")
        try:
            numbers = [float(c) for c in row]
        except ValueError:
            raise refuse(f"line {line}: {','.join(row)[:40]!r} is not three numbers") from None
        if not all(math.isfinite(v) and abs(v) <= 1e6 for v in numbers):
            raise refuse(f"line {line}: {','.join(row)[:40]!r} has a value that is not finite or beyond 1e6")
        values.append(numbers)
    if len(values) < MIN_CSV_ROWS:
        raise refuse(f"{len(values)} rows; a path needs at least {MIN_CSV_ROWS}")
    data = np.array(values)
    return SplinePath(data[:, 0], data[:, 1:], source=f"reference file {str(path)!r}", path=path)


# ------------------------------------------------------------------------- feasibility
#: A reference is checked at this many samples at least, however short its move: a move shorter than the
#: check's step (50 mm in 1 ms) must not slip between two samples.
MIN_CHECK_SAMPLES = 200


def sample_times(reference: Reference, step: float = 1e-3) -> np.ndarray:
    """Times at which a reference is checked: ``start`` to ``end`` every ``step`` s (at least
    :data:`MIN_CHECK_SAMPLES` intervals), both ends included.

    Parameters
    ----------
    reference : Reference
        The reference.
    step : float
        Spacing, s.

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    span = reference.end - reference.start
    n = max(MIN_CHECK_SAMPLES if span > 0 else 1, int(math.ceil(span / step)))
    return np.linspace(reference.start, reference.end, n + 1)


def check_reference(reference: Reference, params: Parameters, *, margin: float = DEFAULT_MARGIN,
                    lean_limit: float = DEFAULT_LEAN_LIMIT, mode: str = "++", branch: int = 1,
                    step: float = 1e-3) -> None:
    """Refuse a reference the rig cannot follow, naming the first time and place it fails.

    Checked every ``step`` s from ``reference.start`` to ``reference.end``: reachable in working mode
    ``mode``; the inverse kinematics lands on the assembly ``branch`` (that of the model); serial and
    parallel singularity measures at least ``margin``; quasi-static point-mass lean
    ``atan(|a| / g) <= lean_limit`` (the model's lean is checked by :func:`sipfbm.tracking.feedforward.feedforward`).

    Parameters
    ----------
    reference : Reference
        The path.
    params : Parameters
        The rig (``L`` and ``g``).
    margin : float
        Least singularity measure, dimensionless, in [0, 1).
    lean_limit : float
        Largest lean, rad.
    mode : {"++", "+-", "-+", "--"}
        Working mode of the inverse kinematics.
    branch : {1, -1}
        The model's assembly branch.
    step : float
        Sampling period of the check, s.

    Raises
    ------
    InfeasibleReferenceError
        With ``reason``, ``t`` and ``position`` of the first failure.
    SettingsError
        A bad ``margin``, ``lean_limit`` or ``step``.
    """
    margin = real(margin, "margin", error=SettingsError, minimum=0.0, maximum=0.99)
    lean_limit = real(lean_limit, "lean_limit", error=SettingsError, unit="rad", positive=True, maximum=math.pi / 2)
    step = real(step, "step", error=SettingsError, unit="s", positive=True)
    t = sample_times(reference, step)
    s = reference.evaluate(t)
    x, y = s.position[:, 0], s.position[:, 1]
    fail = _first_failure(t, x, y, s.acceleration, params, margin, lean_limit, mode, branch)
    if fail is not None:
        reason, i, detail = fail
        where = f"({1e3 * x[i]:.1f}, {1e3 * y[i]:.1f}) mm"
        raise InfeasibleReferenceError(f"reference {reference!r} is infeasible at t = {t[i]:.3f} s, base {where}: "
                                       f"{detail}", reason, float(t[i]), (float(x[i]), float(y[i])))


def _first_failure(t, x, y, acc, params, margin, lean_limit, mode, branch):
    """(reason, index, detail) of the first failing sample, or None."""
    from sipfbm.model import kinematics as kin

    ok = np.asarray(kin.is_reachable(x, y, params))
    if not ok.all():
        return "unreachable", int(np.argmin(ok)), f"out of reach of the five-bar (mode {mode})"
    try:
        q1, q2 = kin.inverse(x, y, params, mode=mode)
    except KinematicsError as exc:
        return "serial", _index_in(str(exc), len(t)), "a leg folded onto its base joint (serial singularity)"
    try:
        b = np.atleast_1d(kin.branch_of(q1, q2, x, y, params))
    except KinematicsError as exc:
        return "parallel", _index_in(str(exc), len(t)), "links 2 and 3 collinear (parallel singularity)"
    if np.any(b != branch):
        i = int(np.argmax(b != branch))
        return "branch", i, (f"the inverse kinematics in mode {mode} assembles on branch {int(b[i]):+d}, "
                             f"not the model's {branch:+d} (links 2 and 3 have crossed over)")
    sm = kin.singularity_measure(q1, q2, params, branch=branch)
    for reason, measure in (("serial", np.atleast_1d(sm.serial)), ("parallel", np.atleast_1d(sm.parallel))):
        if np.any(measure < margin):
            i = int(np.argmax(measure < margin))
            kind = "a leg stretched or folded" if reason == "serial" else "links 2 and 3 collinear"
            return reason, i, (f"{reason} singularity measure {measure[i]:.3f} < margin {margin:g} "
                               f"(near {kind})")
    lean = np.arctan(np.hypot(acc[:, 0], acc[:, 1]) / params.g)
    if np.any(lean > lean_limit):
        i = int(np.argmax(lean > lean_limit))
        return "lean", i, (f"acceleration {np.hypot(*acc[i]):.3g} m/s^2 needs a lean of about "
                           f"{math.degrees(lean[i]):.1f} deg, beyond the limit {math.degrees(lean_limit):.1f} deg")
    return None


def _index_in(message: str, n: int) -> int:
    """The first index named ``[i]`` in a kinematics message (0 if none)."""
    import re

    m = re.search(r"index \((\d+)", message)
    return min(int(m.group(1)), n - 1) if m else 0


# ------------------------------------------------------------------------- for the real-time loop
#: Most points a :class:`Tabulated` holds.
MAX_TABLE_POINTS = 200_001

class Tabulated:
    """A reference's base position sampled every ``step`` s and read back by linear interpolation.

    What the real-time loop evaluates every cycle (the supervisor's tracking bound, the log's
    ``xb_ref, yb_ref``): a lookup of a few microseconds that allocates nothing, where
    :meth:`Reference.evaluate` builds arrays. The interpolation error is at most
    ``|a|max step^2 / 8`` (1e-8 m for the 30 mm, 4 s circle at 1 ms). Before ``start`` and after
    ``end`` the reference holds still, and so does the table; between the last tabulated time
    (``until``) and ``end`` it is evaluated exactly. A table has at most :data:`MAX_TABLE_POINTS`
    points (3.2 MB): a longer span is sampled more coarsely (an hour's circle every 18 ms, within
    3e-6 m).

    Parameters
    ----------
    reference : Reference
        The path.
    step : float
        Sampling period of the table, s.
    until : float, optional
        Last time to tabulate, s (default ``reference.end``; a run shorter than its reference
        tabulates only what it runs through).

    Attributes
    ----------
    reference : Reference
        The path.
    """

    def __init__(self, reference: Reference, step: float = 1e-3, until: float | None = None) -> None:
        if not isinstance(reference, Reference):
            raise SettingsError(f"reference must be a sipfbm Reference, got {type(reference).__name__}",
                                ("reference",))
        step = real(step, "step", error=SettingsError, unit="s", positive=True, maximum=1.0)
        last = reference.end if until is None else min(reference.end, max(reference.start,
                                                                           _time(until, "until", positive=False)))
        n = min(MAX_TABLE_POINTS - 1, max(1, int(math.ceil((last - reference.start) / step))))
        self.reference = reference
        self._t0, self._n = float(reference.start), n
        self._h = (last - reference.start) / n if last > reference.start else step
        xy = reference.position(self._t0 + self._h * np.arange(n + 1))
        self._x, self._y = xy[:, 0].copy(), xy[:, 1].copy()
        end = reference.position(reference.end)
        self._end = (float(end[0]), float(end[1]))

    def at(self, t: float) -> tuple[float, float]:
        """``(xb, yb)`` of the reference at ``t``, m (NaN for a time that is not finite).

        Parameters
        ----------
        t : float
            Time, s.
        """
        if not math.isfinite(t):
            return math.nan, math.nan
        u = (t - self._t0) / self._h
        if u <= 0.0:
            return float(self._x[0]), float(self._y[0])
        if u >= self._n:
            if t < self.reference.end:  # beyond the table, before the reference ends: exactly
                x, y = self.reference.position(t)
                return float(x), float(y)
            return self._end
        i = int(u)
        f = u - i
        x0, y0 = self._x[i], self._y[i]
        return float(x0 + f * (self._x[i + 1] - x0)), float(y0 + f * (self._y[i + 1] - y0))
