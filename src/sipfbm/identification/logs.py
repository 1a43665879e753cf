"""The logs identification reads: the ``Log`` record, its checks, the uniform grid and its pieces, ``read_logs``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import StateError
from sipfbm.core.params import Parameters
from sipfbm.identification.filters import MIN_CUTOFF_HZ, _equation_trim

#: Fewest samples a log must have (after trimming the filter's edges).
MIN_SAMPLES = 500


@dataclass
class Log:
    """Samples of one run: what identification uses.

    Attributes
    ----------
    name : str
        Where it came from (a file name), for messages.
    t : numpy.ndarray, shape (n,)
        Time, s, uniformly spaced.
    q : numpy.ndarray, shape (n, 4)
        Measured independent coordinates, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques, N m; with ``zoh``, ``tau[k]`` was held from ``t[k]`` to ``t[k+1]``.
    zoh : bool
        Whether the torque was held (sampled control) rather than continuous.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    zoh: bool = True

    def __post_init__(self) -> None:
        check_log(self)

    def split(self, fraction: float) -> tuple["Log", "Log"]:
        """The first ``fraction`` of the samples and the rest, as two logs.

        Parameters
        ----------
        fraction : float
            Share of the samples in the first log, in (0, 1).

        Returns
        -------
        (Log, Log)
        """
        k = int(round(len(self.t) * fraction))
        part = lambda sl, tag: Log(f"{self.name} ({tag})", self.t[sl], self.q[sl], self.tau[sl], self.zoh)
        return part(slice(0, k), f"first {fraction:.0%}"), part(slice(k, None), f"last {1 - fraction:.0%}")


def check_log(log: Log) -> None:
    """Refuse a log identification cannot use: NaN, a gap or uneven sampling, too few samples.

    Parameters
    ----------
    log : Log

    Raises
    ------
    StateError
        Naming the log, the column or row, and the value.
    """
    n = len(log.t)
    if log.q.shape != (n, S.N_Q) or log.tau.shape != (n, S.N_INPUT):
        raise StateError(f"{log.name}: expected q (n, 4) and tau (n, 2) for n = {n} times, "
                         f"got {log.q.shape} and {log.tau.shape}")
    if n < MIN_SAMPLES:
        raise StateError(f"{log.name}: {n} samples, too short to identify from (at least {MIN_SAMPLES})")
    cols = [("t", log.t[:, None])] + [(S.Q_NAMES[i], log.q[:, i:i + 1]) for i in range(4)] + \
        [(S.INPUT_NAMES[i], log.tau[:, i:i + 1]) for i in range(2)]
    for name, col in cols:
        bad = np.flatnonzero(~np.isfinite(col[:, 0]))
        if bad.size:
            raise StateError(f"{log.name}: {name} is {float(col[bad[0], 0])!r} at row {bad[0] + 1} "
                             f"(t = {float(log.t[bad[0]])!r} s); identification needs every sample")
    dt = np.diff(log.t)
    step = float(np.median(dt))
    if not step > 0:
        raise StateError(f"{log.name}: times do not increase (median step {step!r} s)")
    off = np.flatnonzero(np.abs(dt - step) > 0.01 * step)
    if off.size:
        k = off[0]
        raise StateError(f"{log.name}: a gap or uneven sampling at t = {log.t[k]:.6g} s: step {dt[k]:.6g} s "
                         f"where the log samples every {step:.6g} s")


#: A log whose steps differ from its median step by more than this share is put on a uniform grid
#: (:func:`on_uniform_grid`); within it, it is taken as it is, bit for bit.
UNIFORM_SHARE = 0.01
#: Longest step, in median steps, bridged by interpolation: deadlines a real loop skipped after an
#: overrun (the command held meanwhile, so the torque is exact; the angles are interpolated). At a
#: longer gap a log is split (:func:`uniform_pieces`). A 12 s run log of a loaded machine had 20
#: gaps of 5 ms: cut at 3.5 periods no piece was long enough for the equation filter; bridged, it
#: identified with validation R^2 0.990 and 0.994.
MAX_GAP_STEPS = 10.0


def on_uniform_grid(t: np.ndarray, q: np.ndarray, tau: np.ndarray,
                    step: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A log's samples on a uniform grid (of ``step``, default its median step), when the loop's jitter put
    them off it.

    A real loop (``sipfbm run``, a rig's own) samples each cycle a little early or late: 8-25 % of
    its steps are more than 1 % off the period. The angles are interpolated linearly onto the grid
    ``t[0] + k step``; the torque at a grid time is the command held then (the last one sent at or
    before it), as a zero-order hold. A log already uniform (every step within
    :data:`UNIFORM_SHARE` of the median) is returned as it is.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times, s, increasing (a time repeated, the same reading logged twice, is one sample
        with the later row's command; a time before an earlier row's, a late reading, is left out),
        no step over :data:`MAX_GAP_STEPS` median steps.
    q : numpy.ndarray, shape (n, 4)
        Angles, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques, N m (``tau[k]`` held from ``t[k]``).
    step : float, optional
        The grid's step, s (logs identified together need one); default the median step.

    Returns
    -------
    t, q, tau : numpy.ndarray
        On the grid; unchanged where no step needs it, or where the times cannot be put on a grid
        (not increasing: :func:`check_log` then refuses them).
    """
    if len(t) < 3:
        return t, q, tau
    dt = np.diff(t)
    if np.any(dt <= 0):
        # a reading older than one already logged (a late packet) is stale: left out; a reading seen
        # twice (no new one in time) is one sample, the later row's command held from it
        fresh = np.append(True, t[1:] >= np.maximum.accumulate(t)[:-1])
        t, q, tau = t[fresh], q[fresh], tau[fresh]
        keep = np.append(np.diff(t) != 0, True)
        t, q, tau = t[keep], q[keep], tau[keep]
        dt = np.diff(t)
    step = float(np.median(dt)) if step is None else float(step)
    if not (step > 0 and np.all(dt > 0)) or np.all(np.abs(dt - step) <= UNIFORM_SHARE * step):
        return t, q, tau
    grid = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    q_grid = np.column_stack([np.interp(grid, t, q[:, i]) for i in range(q.shape[1])])
    held = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    return grid, q_grid, tau[held]


def samples_needed(equation_cutoff_hz: float | None, dt: float) -> int:
    """Fewest samples a log needs for identification with the equation filter at ``equation_cutoff_hz``.

    Parameters
    ----------
    equation_cutoff_hz : float or None
        See :func:`identify` (None: no equation filter).
    dt : float
        Sampling period, s.

    Returns
    -------
    int
        At least :data:`MIN_SAMPLES`; with the filter, the samples it trims at both ends and ten decimated ones.
    """
    if equation_cutoff_hz is None or not (isinstance(equation_cutoff_hz, (int, float))
                                          and MIN_CUTOFF_HZ <= equation_cutoff_hz < 0.5 / dt):
        return MIN_SAMPLES  # a cut-off out of range is refused by identify, naming it
    cut, step = _equation_trim(equation_cutoff_hz, dt)
    return max(MIN_SAMPLES, 2 * cut + 10 * step + 1)


def uniform_pieces(t: np.ndarray, q: np.ndarray, tau: np.ndarray, step: float | None = None, *,
                   min_samples: int = MIN_SAMPLES) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A sampled log cut at its gaps (steps over :data:`MAX_GAP_STEPS` median steps), each piece on a
    uniform grid (:func:`on_uniform_grid`); pieces under ``min_samples`` samples are left out.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times, s.
    q : numpy.ndarray, shape (n, 4)
        Angles, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques, N m.
    step : float, optional
        The grid's step, s; default the log's median step.
    min_samples : int
        Shortest piece kept (:func:`samples_needed`).

    Returns
    -------
    list of (t, q, tau)
        The whole log, unchanged, when it has no gap and no jitter (or times that do not increase,
        which :func:`check_log` refuses).
    """
    if len(t) > 1 and np.all(np.diff(t) >= 0):  # two readings of one state (a rig's tick): the later row's command
        last = np.r_[np.diff(t) > 0, True]
        t, q, tau = t[last], q[last], tau[last]
    dt = np.diff(t)
    step = (float(np.median(dt)) if len(dt) else 0.0) if step is None else float(step)
    if not (step > 0 and np.all(dt > 0)):
        return [(t, q, tau)]
    cuts = np.flatnonzero(dt > MAX_GAP_STEPS * step) + 1
    pieces = [(t[a:b], q[a:b], tau[a:b]) for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)])]
    kept = [on_uniform_grid(*piece, step=step) for piece in pieces if len(piece[0]) >= min_samples]
    if not kept and len(cuts):
        raise StateError(f"the log is cut at {len(cuts)} gaps of more than {MAX_GAP_STEPS:g} periods (deadlines "
                         f"missed) and its longest piece has {max(len(p[0]) for p in pieces)} samples, fewer than the "
                         f"{min_samples} identification needs here; log a longer run, or one with fewer missed "
                         "deadlines (--rt-priority, a quieter machine), or lower --equation-cutoff-hz")
    return kept or [on_uniform_grid(t, q, tau, step=step)]


def read_logs(paths: Sequence[str | Path], params: Parameters | None = None, *,
              equation_cutoff_hz: float | None = None) -> list[Log]:
    """Read ``trajectory.csv`` files of ``sipfbm simulate`` or run logs of ``sipfbm run``.

    A ``trajectory.csv`` with a ``summary.json`` beside it saying ``"dt": null`` is a
    continuous-control run; any other is taken as sampled with a zero-order hold. A log whose
    loop jittered (a run log) is put on the uniform grid of its median step first, and cut
    into pieces at its gaps (:func:`uniform_pieces`: each piece is one log, named with its times).

    Parameters
    ----------
    paths : sequence of str or Path
    params : Parameters, optional
        For run logs that do not record their rig (see :func:`sipfbm.analysis.readers.read_run`).
    equation_cutoff_hz : float, optional
        The equation filter the logs will be identified with: pieces of a cut log too short for it
        are left out (:func:`samples_needed`).

    Returns
    -------
    list of Log

    Raises
    ------
    StateError
        A file cannot be read, has another header, or fails :func:`check_log`.
    """
    import json

    from sipfbm.core.outputs import check_manifest
    from sipfbm.analysis.readers import read_run

    read = []
    for path in paths:
        path = Path(path)
        traj = read_run(path, params=params)
        zoh = True
        summary = path.with_name("summary.json")
        if path.name == "trajectory.csv" and summary.is_file():
            for part in (path, summary):  # the summary's dt is taken for the CSV: both must be the same run's
                check_manifest(part, StateError)
            try:
                zoh = json.loads(summary.read_text(encoding="utf-8")).get("dt", 1) is not None
            except (OSError, ValueError):
                pass
        read.append((path, np.asarray(traj.t, float), np.asarray(traj.z[:, S.POS], float),
                     np.asarray(traj.tau, float), zoh))
    steps = [np.diff(t) for _, t, _, _, zoh in read if zoh and len(t) > 1]
    step = float(np.median(np.concatenate(steps))) if steps else None  # one grid for every log
    logs = []
    for path, t, q, tau, zoh in read:
        needed = samples_needed(equation_cutoff_hz, step) if step else MIN_SAMPLES
        pieces = uniform_pieces(t, q, tau, step, min_samples=needed) if zoh else [(t, q, tau)]
        for t, q, tau in pieces:
            name = str(path) if len(pieces) == 1 else f"{path} ({t[0]:.3f}-{t[-1]:.3f} s)"
            logs.append(Log(name, t, q, tau, zoh))
    return logs
