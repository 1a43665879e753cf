"""System identification of the SIP+FBM from logged runs.

The reduced dynamics (13) are linear in the standard parameters theta of
:mod:`sipfbm.symbolic.regressor` (masses, first moments, inertias, rotor inertias,
friction): ``[tau1, 0, 0, tau2] = Y(q, qd, qdd) theta``, one row per independent
coordinate (the passive rows phi, theta say that no torque acts there). Not every
column of Y is independent: the *base parameters* ``theta_b = K theta`` are the
combinations the data can determine (:func:`base_parameters`).

Pipeline (:func:`identify`): read the logs (``trajectory.csv`` of ``sipfbm
simulate`` or run logs of ``sipfbm run``), check them (uniform sampling, finite,
long enough, same columns), zero-phase filter the angles and torques
(Butterworth by ``scipy.signal.filtfilt``, optional), differentiate the angles
twice (Savitzky-Golay, symmetric: no lag), build Y on every sample, optionally
filter and decimate the equations, solve a weighted least-squares problem (each
actuated row weighted by the inverse of its residual's spread after an
unweighted first pass), and report each base parameter with its standard error
(Newey-West: the filtered residuals are correlated, :func:`hac_stderr`) and the
condition number. Logs recorded with a zero-order hold (a torque held from each
sample to the next) have their torque weighted by the derivative filter's own
kernel (:func:`zoh_kernels`), behind the actuator lag if there is one (given, or
estimated by variable projection, :func:`identify`'s ``lag="fit"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SipfbmError, StateError
from sipfbm.core.params import PARAM_NAMES, Parameters

#: Default smoothing rate of the Coulomb terms tanh(rhod / eps), rad/s.
DEFAULT_EPS = 0.05
#: Fewest samples a log must have (after trimming the filter's edges).
MIN_SAMPLES = 500
#: A scaled regressor with a larger condition number is "not identifiable".
MAX_CONDITION = 1e5
#: Friction estimates this close to zero (N m s or N m) are zero, whatever their standard error: a
#: frictionless rig's noise-free fit gives -1e-12 with a standard error of 2e-13.
_FRICTION_FLOOR = 1e-9
#: A negative friction whose term is below this fraction of the torques is written as zero.
NEGLIGIBLE_SHARE = 0.01
#: Samples kept per period of the equation filter's cut-off (the decimation after it).
_DECIMATION = 8
#: Order in which standard parameters are preferred as the representative of a base parameter.
_PRIORITY = ("zz1", "zz4", "mx2", "zz2", "mx3", "zz3", "mzp", "xxp", "zzp", "m2", "m3", "mp", "Jr1", "Jr2")

#: Which physical fields each standard parameter is made of (for "identifiable alone").
_FIELDS_OF = {"zz1": ("I1", "m1", "lc1"), "zz4": ("I4", "m4", "lc4"), "m2": ("m2",), "mx2": ("m2", "lc2"),
              "zz2": ("I2", "m2", "lc2"), "m3": ("m3",), "mx3": ("m3", "lc3"), "zz3": ("I3", "m3", "lc3"),
              "mp": ("mp",), "mzp": ("mp", "lcp"), "xxp": ("Ipx", "mp", "lcp"), "zzp": ("Ipz",)}


class IdentificationError(SipfbmError, ValueError):
    """The logs cannot determine the parameters asked for ("not identifiable: ..."), or a fit cannot be used."""


def standard_names() -> tuple[str, ...]:
    """The columns of the full regressor, :data:`sipfbm.symbolic.regressor.STANDARD_NAMES`, read from the
    generated module's header (no SymPy import).

    Returns
    -------
    tuple of str, length 26
    """
    return _STANDARD


def _read_standard() -> tuple[str, ...]:
    import ast

    path = Path(__file__).resolve().parent.parent / "model" / "regressor_generated.py"
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("# Columns of regressor_full: "):
            return tuple(ast.literal_eval(line.split(": ", 1)[1]))
    raise RuntimeError("model/regressor_generated.py has no column list")  # pragma: no cover


_STANDARD = _read_standard()


def standard_parameters(params: Parameters, **extra: float) -> np.ndarray:
    """theta of a rig: the standard parameters from its physical ones, shape (26,), SI.

    Parameters
    ----------
    params : Parameters
    **extra : float
        Rotor inertias and friction by standard name (``Jr1=...``, ``b_q1=...``); default those of
        ``params`` (its fields of the same names: zero in Table 1).

    Returns
    -------
    numpy.ndarray, shape (26,)
    """
    p = {n: getattr(params, n) for n in PARAM_NAMES}
    th = {"zz1": p["I1"] + p["m1"] * p["lc1"] ** 2, "zz4": p["I4"] + p["m4"] * p["lc4"] ** 2,
          "m2": p["m2"], "mx2": p["m2"] * p["lc2"], "zz2": p["I2"] + p["m2"] * p["lc2"] ** 2,
          "m3": p["m3"], "mx3": p["m3"] * p["lc3"], "zz3": p["I3"] + p["m3"] * p["lc3"] ** 2,
          "mp": p["mp"], "mzp": p["mp"] * p["lcp"], "xxp": p["Ipx"] + p["mp"] * p["lcp"] ** 2, "zzp": p["Ipz"]}
    unknown = sorted(set(extra) - set(_STANDARD))
    if unknown:
        raise IdentificationError(f"unknown standard parameter {unknown[0]!r}")
    th.update({n: getattr(params, n) for n in _STANDARD if n not in th and hasattr(params, n)})
    th.update(extra)
    return np.array([float(th.get(n, 0.0)) for n in _STANDARD])


# ------------------------------------------------------------------ the regressor
def regressor(q, qd, qdd, params: Parameters, *, eps: float = DEFAULT_EPS, branch: int = 1) -> np.ndarray:
    """Y of the reduced model: ``Y(q, qd, qdd) theta = [tau1, 0, 0, tau2]``, shape (N, 4, 26).

    Parameters
    ----------
    q, qd, qdd : array_like, shape (N, 4)
        Independent coordinates ``[q1, phi, theta, q2]`` (rad), rates (rad/s), accelerations (rad/s^2).
    params : Parameters
        Supplies the geometry L (m) and g (m/s^2); the inertial values are not used.
    eps : float
        Smoothing rate of the Coulomb columns, rad/s.
    branch : {1, -1}
        Assembly branch of the five-bar.

    Returns
    -------
    numpy.ndarray, shape (N, 4, 26)
        Rows in the order of q, columns in the order of :func:`standard_names`.
    """
    from sipfbm.model import regressor_generated as gen
    from sipfbm.model.kinematics import passive_angles

    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    n = q.shape[0]
    beta1, beta2 = passive_angles(q[:, S.Q1], q[:, S.Q2], params, branch)
    rho = np.empty((n, S.N_RHO))
    rho[:, list(S.RHO_OF_Q)] = q
    rho[:, S.RHO_BETA1], rho[:, S.RHO_BETA2] = beta1, beta2
    p = params.as_array()
    R = np.zeros((n, S.N_RHO, S.N_Q))
    gen.projection(rho, p, R)
    rhod = np.einsum("nij,nj->ni", R, qd)
    rdq = np.zeros((n, S.N_RHO, 1))
    gen.projection_rate_qd(rho, rhod, p, rdq)
    rhodd = np.einsum("nij,nj->ni", R, qdd) + rdq[:, :, 0]
    Yr = np.zeros((n, S.N_RHO, len(_STANDARD)))
    gen.regressor_full(rho, rhod, rhodd, float(eps), p, Yr)
    return np.einsum("nji,njk->nik", R, Yr)


# ------------------------------------------------------------------ base parameters
@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of the standard parameters: ``theta_b = K theta``.

    Attributes
    ----------
    names : tuple of str
        Each base parameter is named after its representative standard parameter.
    columns : tuple of int
        Columns of the full regressor kept (the representatives); ``Y_b = Y[..., columns]``.
    K : numpy.ndarray, shape (r, 26)
        ``theta_b = K theta``; ``K[:, columns]`` is the identity.
    absent : tuple of str
        Standard parameters that do not enter the dynamics at all (zero columns).
    """

    names: tuple[str, ...]
    columns: tuple[int, ...]
    K: np.ndarray
    absent: tuple[str, ...] = ()

    def describe(self) -> list[str]:
        """Each base parameter as a sum, e.g. ``zz1 + Jr1 + 0.016129 m2 + 0.016129 mp``."""
        out = []
        for i, name in enumerate(self.names):
            terms = [name] + [f"{_coef(c)}{_STANDARD[j]}" for j, c in enumerate(self.K[i])
                              if j != self.columns[i] and abs(c) > 1e-12]
            out.append(" + ".join(terms).replace("+ -", "- "))
        return out

    def alone(self) -> tuple[str, ...]:
        """Standard parameters that are base parameters by themselves (nothing grouped with them)."""
        return tuple(n for i, n in enumerate(self.names)
                     if np.count_nonzero(np.abs(self.K[i]) > 1e-12) == 1 and not self._in_other(i))

    def _in_other(self, i: int) -> bool:
        col = self.columns[i]
        return any(abs(self.K[k, col]) > 1e-12 for k in range(len(self.names)) if k != i)

    def physical_alone(self) -> tuple[str, ...]:
        """Fields of :class:`~sipfbm.core.params.Parameters` the data determine alone (L, g are known, not listed).

        A field is determined when a standard parameter that is a base parameter by itself is made of
        it and of fields already determined (e.g. ``Ipz`` from ``zzp``; ``lcp`` would need ``mp``).
        """
        alone = [s for s in self.alone() if s in _FIELDS_OF]
        known: set[str] = set()
        changed = True
        while changed:
            changed = False
            for s in alone:
                left = set(_FIELDS_OF[s]) - known
                if len(left) == 1:
                    known |= left
                    changed = True
        return tuple(f for f in PARAM_NAMES if f in known)


def _coef(c: float) -> str:
    return "" if abs(c - 1) < 1e-12 else ("-" if abs(c + 1) < 1e-12 else f"{c:.6g} ")


def _random_states(params: Parameters, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    from sipfbm.model.kinematics import inverse

    L = params.L
    xb = L + rng.uniform(-0.3, 0.3, n) * L
    yb = L + rng.uniform(-0.3, 0.3, n) * L
    q1, q2 = inverse(xb, yb, params)
    q = np.column_stack([q1, rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n), q2])
    return q, rng.normal(size=(n, 4)) * 2.0, rng.normal(size=(n, 4)) * 10.0


def base_parameters(params: Parameters, *, eps: float = DEFAULT_EPS, include: Sequence[str] | None = None,
                    seed: int = 0, n_states: int = 300) -> BaseParameters:
    """Find the base parameters numerically, from Y stacked over random states (SVD rank, greedy columns).

    Columns are taken in a fixed order of preference (:data:`_PRIORITY`, then friction) and kept
    when they add to the rank of those kept before; a dropped column is written as a combination of
    the kept ones by least squares, which gives ``K``. Numerically rather than symbolically because
    the closed chain adds dependencies no per-body grouping rule knows (a point mass at the tip of
    link 3 is one at the tip of link 2), and a rank test finds them all.

    Parameters
    ----------
    params : Parameters
        Geometry (L, g): the coefficients of ``K`` depend on L.
    eps : float
        Coulomb smoothing rate, rad/s.
    include : sequence of str, optional
        Standard parameters to consider (default all 26); the others are taken as zero.
    seed : int
        Seed of the random states.
    n_states : int
        Number of random states.

    Returns
    -------
    BaseParameters
    """
    rng = np.random.default_rng(seed)
    q, qd, qdd = _random_states(params, n_states, rng)
    Y = regressor(q, qd, qdd, params, eps=eps).reshape(-1, len(_STANDARD))
    use = [i for i, n in enumerate(_STANDARD) if include is None or n in include]
    norms = np.linalg.norm(Y, axis=0)
    absent = tuple(_STANDARD[i] for i in use if norms[i] <= 1e-12 * max(norms.max(), 1.0))
    order = [_STANDARD.index(n) for n in _PRIORITY] + [i for i in range(len(_STANDARD))
                                                        if _STANDARD[i] not in _PRIORITY]
    order = [i for i in order if i in use and _STANDARD[i] not in absent]
    Ys = Y / np.where(norms > 0, norms, 1.0)
    kept: list[int] = []
    for i in order:
        trial = Ys[:, kept + [i]]
        s = np.linalg.svd(trial, compute_uv=False)
        if s[-1] > 1e-8 * s[0]:
            kept.append(i)
    K = np.zeros((len(kept), len(_STANDARD)))
    K[np.arange(len(kept)), kept] = 1.0
    dropped = [i for i in order if i not in kept]
    if dropped:
        coef, *_ = np.linalg.lstsq(Y[:, kept], Y[:, dropped], rcond=None)
        coef[np.abs(coef) < 1e-9 * np.abs(coef).max()] = 0.0
        K[:, dropped] = coef
    return BaseParameters(tuple(_STANDARD[i] for i in kept), tuple(kept), K, absent)


# ------------------------------------------------------------------ logs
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


def _equation_trim(cutoff_hz: float, dt: float) -> tuple[int, int]:
    """The equation filter's trim at each end (three periods of the cut-off) and its decimation step, samples."""
    return int(3.0 / (cutoff_hz * dt)), max(1, int(1.0 / (_DECIMATION * cutoff_hz * dt)))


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


#: Lowest cut-off frequency of identification's filters, Hz (a filter slower than 100 s has no use on a log).
MIN_CUTOFF_HZ = 0.01


def _check_cutoff(name: str, cutoff_hz: float, dt: float) -> None:
    """Refuse a cut-off frequency that is not a finite number in [MIN_CUTOFF_HZ, Nyquist) Hz (NaN included)."""
    if not (isinstance(cutoff_hz, (int, float)) and MIN_CUTOFF_HZ <= cutoff_hz < 0.5 / dt):
        raise IdentificationError(f"{name} must be in [{MIN_CUTOFF_HZ:g}, {0.5 / dt:g}) Hz (up to the Nyquist rate), "
                                  f"got {cutoff_hz!r}")


def _filtered(x: np.ndarray, dt: float, cutoff_hz: float | None) -> np.ndarray:
    if cutoff_hz is None:
        return x
    from scipy.signal import butter, filtfilt

    _check_cutoff("cutoff_hz", cutoff_hz, dt)
    b, a = butter(4, cutoff_hz * 2 * dt)
    return filtfilt(b, a, x, axis=0)


def zoh_kernels(window: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights on the intervals' torque moments that match a Savitzky-Golay second derivative.

    The filter's second derivative at sample k is ``sum_j c_j q_{k+j}`` (``c_j`` its coefficients).
    By Taylor's formula with integral remainder it is exactly ``sum_a int W_a(s) qdd(t_k + s) ds``
    over the window's intervals ``a = -m .. m-1``, where on ``[a, a+1)`` (in samples) the kernel is
    linear: ``sum_j c_j (j - s)`` over ``j > a >= 0`` and ``sum_j c_j (s - j)`` over ``j <= a < 0``.
    So it takes two numbers per interval: its mean ``M0_a = int qdd`` and first moment
    ``M1_a = int (s - a) qdd``, with weights ``P_a`` and ``Q_a``:
    ``sum_a P_a M0_a + Q_a M1_a``. The same weights on the applied torque's moments give the
    torque that this acceleration estimate belongs to.

    Parameters
    ----------
    window, order : int
        The Savitzky-Golay window (odd) and order.

    Returns
    -------
    P, Q : numpy.ndarray, shape (window - 1,)
        For ``a = -m .. m - 1``.
    """
    from scipy.signal import savgol_coeffs

    m = window // 2
    c = savgol_coeffs(window, order, deriv=2, delta=1.0, use="dot")
    P, Q = np.zeros(2 * m), np.zeros(2 * m)
    for j, cj in zip(range(-m, m + 1), c):
        for a in range(-m, m):
            if 0 <= a < j:
                P[a + m] += cj * (j - a)
                Q[a + m] -= cj
            elif j <= a < 0:
                P[a + m] += cj * (a - j)
                Q[a + m] += cj
    return P, Q


def zoh_weights(window: int, order: int) -> np.ndarray:
    """Weights on held torques (constant over each interval) matching a Savitzky-Golay second derivative.

    A held value ``u`` has moments ``M0 = u``, ``M1 = u / 2``, so the weight is ``P_a + Q_a / 2``
    (:func:`zoh_kernels`).

    Parameters
    ----------
    window, order : int
        The Savitzky-Golay window (odd) and order.

    Returns
    -------
    numpy.ndarray, shape (window - 1,)
        ``W_a`` for ``a = -m .. m - 1``; they sum to 1.
    """
    P, Q = zoh_kernels(window, order)
    return P + 0.5 * Q


def lag_moments(u: np.ndarray, T: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and first moment over each held interval of the torque applied behind a first-order lag.

    The command ``u[k]`` is held over ``[t_k, t_k+1)``; the applied torque follows
    ``T da/dt = u - a`` from ``a = 0`` at the log's start (as the simulator's), so over an interval
    ``a(s) = u + (a_k - u) exp(-s / T)``. In units of the sample period, with ``r = T / dt``:
    ``M0 = u + (a_k - u) r (1 - e)`` and ``M1 = u / 2 + (a_k - u) (r^2 (1 - e) - r e)``,
    ``e = exp(-1 / r)``.

    Parameters
    ----------
    u : numpy.ndarray, shape (n, 2)
        Commanded torques, N m.
    T : float
        Time constant, s (0: the held command itself).
    dt : float
        Sample period, s.

    Returns
    -------
    M0, M1 : numpy.ndarray, shape (n, 2)
        N m (the first moment per sample period).
    """
    if T == 0.0:
        return u.copy(), 0.5 * u
    from scipy.signal import lfilter

    r = T / dt
    one_minus_e = -math.expm1(-1.0 / r)
    e = 1.0 - one_minus_e
    start = lfilter([0.0, one_minus_e], [1.0, -e], u, axis=0)   # a_k: a_{k+1} = e a_k + (1 - e) u_k
    d = start - u
    return u + d * (r * one_minus_e), 0.5 * u + d * (r * r * one_minus_e - r * e)


def zoh_torque(tau: np.ndarray, window: int, order: int, T_act: float = 0.0, dt: float = 1.0) -> np.ndarray:
    """The applied torque each sample's acceleration estimate belongs to, shape (n, 2), N m.

    Held commands (``tau[k]`` over ``[t_k, t_k+1)``), behind a first-order lag of ``T_act`` s if
    given, weighted over each window by :func:`zoh_kernels`.

    Parameters
    ----------
    tau : numpy.ndarray, shape (n, 2)
        Commanded torques, N m.
    window, order : int
    T_act : float
        Actuator lag, s (0: none).
    dt : float
        Sample period, s (used only with ``T_act``).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Edges (``window // 2`` samples) keep the mid-interval value; they are trimmed anyway.
    """
    P, Q = zoh_kernels(window, order)
    M0, M1 = lag_moments(tau, T_act, dt)
    m = window // 2
    out = M0.copy()
    out[1:] = 0.5 * (M0[1:] + M0[:-1])
    for c in range(tau.shape[1]):
        # out[k] = sum_a P[a + m] M0[k + a] + Q[a + m] M1[k + a], a = -m .. m-1
        full = np.correlate(M0[:, c], P, mode="valid") + np.correlate(M1[:, c], Q, mode="valid")
        out[m:m + len(full), c] = full
    return out


def derivatives(log: Log, *, cutoff_hz: float | None = None, window: int = 9,
                order: int = 6, T_act: float = 0.0) -> tuple[np.ndarray, ...]:
    """Zero-phase filtered angles, rates, accelerations and torques of a log, its edges trimmed.

    Parameters
    ----------
    log : Log
    cutoff_hz : float, optional
        Butterworth (4th order, run forward and backward) cut-off applied to q and tau alike, Hz;
        None: unfiltered (clean logs).
    window, order : int
        Savitzky-Golay window (samples, odd) and polynomial order of the derivatives.
    T_act : float
        Actuator lag, s: ``tau`` is then the torque applied behind it (held logs only).

    Returns
    -------
    t (m,), q (m, 4), qd (m, 4), qdd (m, 4), tau (m, 2)
        In s, rad, rad/s, rad/s^2, N m.
    """
    q, qd, qdd = _angle_derivatives(log, cutoff_hz, window, order)
    tau = applied_torque(log, cutoff_hz=cutoff_hz, window=window, order=order, T_act=T_act)
    return log.t[_kept(log, cutoff_hz, window)], q, qd, qdd, tau


def _angle_derivatives(log: Log, cutoff_hz: float | None, window: int, order: int) -> tuple[np.ndarray, ...]:
    """The angles, rates and accelerations of :func:`derivatives` (rad, rad/s, rad/s^2), edges trimmed."""
    from scipy.signal import savgol_filter

    dt = _dt(log)
    q = _filtered(np.unwrap(log.q, axis=0), dt, cutoff_hz)
    qd = savgol_filter(q, window, order, deriv=1, delta=dt, axis=0)
    qdd = savgol_filter(q, window, order, deriv=2, delta=dt, axis=0)
    keep = _kept(log, cutoff_hz, window)
    return q[keep], qd[keep], qdd[keep]


def _dt(log: Log) -> float:
    return float(np.median(np.diff(log.t)))


def _kept(log: Log, cutoff_hz: float | None, window: int) -> slice:
    """The samples :func:`derivatives` keeps: the filters' edges trimmed."""
    cut = window + (0 if cutoff_hz is None else int(3.0 / (cutoff_hz * _dt(log))))
    return slice(cut, len(log.t) - cut)


def applied_torque(log: Log, *, cutoff_hz: float | None = None, window: int = 9, order: int = 6,
                   T_act: float = 0.0) -> np.ndarray:
    """The torques of :func:`derivatives` (its edges trimmed), shape (m, 2), N m.

    Parameters
    ----------
    log : Log
    cutoff_hz : float, optional
        Zero-phase low-pass, Hz (as in :func:`derivatives`).
    window : int
        Savitzky-Golay window, samples.
    order : int
        Savitzky-Golay order.
    T_act : float
        Actuator lag, s (0: none).

    Raises
    ------
    IdentificationError
        An actuator lag on a log whose torque was not held (continuous control).
    """
    dt = _dt(log)
    if log.zoh:
        tau = zoh_torque(log.tau, window, order, T_act, dt)
    elif T_act > 0:
        raise IdentificationError(f"{log.name}: an actuator lag needs a sampled log (torques held per sample); "
                                  f"this one is continuous")
    else:
        tau = log.tau.copy()
    return _filtered(tau, dt, cutoff_hz)[_kept(log, cutoff_hz, window)]


# ------------------------------------------------------------------ the fit
FRICTION = {"none": (), "viscous": ("b_",), "coulomb": ("Fc_",), "both": ("b_", "Fc_")}


def _include(friction: str, rotors: bool) -> tuple[str, ...]:
    if friction not in FRICTION:
        raise IdentificationError(f"friction must be one of {', '.join(FRICTION)}, got {friction!r}")
    from_friction = [n for n in _STANDARD if any(n.startswith(p) for p in FRICTION[friction])]
    inertial = [n for n in _STANDARD if n in _FIELDS_OF or (rotors and n.startswith("Jr"))]
    return tuple(inertial + from_friction)


@dataclass
class Identification:
    """An identified rig: base parameters, their standard errors and the quality of the fit.

    Attributes
    ----------
    base : BaseParameters
    estimate, stderr : numpy.ndarray, shape (r,)
        Base parameters and their standard errors, SI (see :meth:`BaseParameters.describe`).
    condition : float
        Condition number of the weighted regressor with unit-norm columns.
    row_rms : numpy.ndarray, shape (4,)
        RMS residual of each equation (q1, phi, theta, q2 rows), N m.
    n_samples : int
        Samples used (all logs, after trimming).
    params : Parameters
        Geometry used (L, g) and the prior for what the data cannot split.
    settings : dict
        eps, cutoff_hz, friction, window, order.
    share : numpy.ndarray, shape (r,)
        Size of each base parameter's term in the fitted equations: ``|estimate|`` times its column's
        RMS (the norm over the four equations of a sample), over the RMS of the measured torques'
        norm. A friction estimate below zero matters only where its share does.
    lag : (float, float) or None
        The fitted actuator lag and its standard error, s (None: the lag was given, ``settings["T_act"]``).
    offsets : (numpy.ndarray, numpy.ndarray) or None
        The fitted zeros of the pendulum's encoders (phi, theta) and their standard errors, shape (2,),
        rad: the true angle is the logged one plus the offset (None: not fitted).
    """

    base: BaseParameters
    estimate: np.ndarray
    stderr: np.ndarray
    condition: float
    row_rms: np.ndarray
    n_samples: int
    params: Parameters
    settings: dict = field(default_factory=dict)
    share: np.ndarray | None = None
    lag: tuple[float, float] | None = None
    offsets: tuple[np.ndarray, np.ndarray] | None = None

    def table(self) -> list[dict]:
        """One row per base parameter: name, what it is, value, standard error, relative error."""
        return [{"name": n, "combination": d, "value": float(v), "stderr": float(s),
                 "relative_stderr": float(s / abs(v)) if v != 0 else math.inf}
                for n, d, v, s in zip(self.base.names, self.base.describe(), self.estimate, self.stderr)]

    def predict(self, log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured and predicted torques of a log: ``t (m,), tau (m, 2), tau_hat (m, 2)``, s and N m.

        Parameters
        ----------
        log : Log
            Filtered and differentiated with this fit's settings.
        """
        t, q, qd, qdd, tau = derivatives(log, **_deriv_settings(self.settings), T_act=self.settings["T_act"])
        q = q + np.asarray(self.settings["offset"])
        Y = regressor(q, qd, qdd, self.params, eps=self.settings["eps"])[:, :, list(self.base.columns)]
        hat = Y @ self.estimate
        return t, tau, hat[:, [0, 3]]

    def r2(self, log: Log) -> np.ndarray:
        """Coefficient of determination of tau1, tau2 on a log, shape (2,).

        Parameters
        ----------
        log : Log
        """
        _, tau, hat = self.predict(log)
        return 1.0 - ((tau - hat) ** 2).sum(axis=0) / ((tau - tau.mean(axis=0)) ** 2).sum(axis=0)

    def to_parameters(self) -> Parameters:
        """A parameter file's worth: Table-1 fields that reproduce the identified base parameters.

        Each base parameter's representative standard parameter takes what the others grouped with it
        (from the prior, ``self.params``) leave; the physical fields are then solved from the standard
        ones, the split between fields (e.g. I1 against m1 lc1^2, or a rotor against I1) kept from the
        prior. Each friction coefficient fitted is identified alone and written to its field (``b_*``,
        ``Fc_*``, with ``v_s`` the fit's smoothing rate ``eps``). A negative estimate is written as 0
        when it is within three standard errors (plus 1e-9) of zero or when its term is under 1 % of
        the torques (:attr:`share`: zero friction within what the data can tell); otherwise it is refused.

        Returns
        -------
        Parameters

        Raises
        ------
        IdentificationError
            If the identified values give no valid rig (a negative inertia, a centre of mass off its link).
        """
        th = standard_parameters(self.params)
        for i, col in enumerate(self.base.columns):
            others = self.base.K[i].copy()
            others[col] = 0.0
            th[col] = self.estimate[i] - others @ th
        v = dict(zip(_STANDARD, th))
        p = self.params
        lc2, lc3, lcp = v["mx2"] / v["m2"], v["mx3"] / v["m3"], v["mzp"] / v["mp"]
        fields = {"I1": v["zz1"] - p.m1 * p.lc1 ** 2, "I4": v["zz4"] - p.m4 * p.lc4 ** 2,
                  "m2": v["m2"], "lc2": lc2, "I2": v["zz2"] - v["m2"] * lc2 ** 2,
                  "m3": v["m3"], "lc3": lc3, "I3": v["zz3"] - v["m3"] * lc3 ** 2,
                  "mp": v["mp"], "lcp": lcp, "Ipx": v["xxp"] - v["mp"] * lcp ** 2, "Ipz": v["zzp"],
                  "T_act": self.settings["T_act"], **self._friction_fields()}
        try:
            return p.replace(**fields)
        except SipfbmError as exc:
            raise IdentificationError(f"the identified rig cannot be written as a parameter file: {exc}") from None

    def _friction_fields(self) -> dict[str, float]:
        """The fitted friction coefficients as parameter fields (module docstring of :meth:`to_parameters`)."""
        out = {}
        share = dict(zip(self.base.names, self.share if self.share is not None else np.full(len(self.base.names), np.inf)))
        for name, (value, err) in self.friction().items():
            if value < -3.0 * err - _FRICTION_FLOOR and share[name] > NEGLIGIBLE_SHARE:
                raise IdentificationError(
                    f"the identified friction {name} = {value:.3g} is negative beyond its standard error "
                    f"{err:.2g} and {100 * share[name]:.2g} % of the torques: the model does not fit the logs "
                    f"(try --friction none or viscous)")
            out[name] = max(value, 0.0)
        if any(n.startswith("Fc_") for n in out):
            out["v_s"] = float(self.settings["eps"])
        return out

    def friction(self) -> dict[str, tuple[float, float]]:
        """Identified friction coefficients: ``{name: (value, stderr)}``, N m s or N m."""
        return {n: (float(v), float(s)) for n, v, s in zip(self.base.names, self.estimate, self.stderr)
                if n.startswith(("b_", "Fc_"))}


def _deriv_settings(settings: dict) -> dict:
    return {k: settings[k] for k in ("cutoff_hz", "window", "order")}


@dataclass
class _Equations:
    """The logs' equations ``A theta = rhs``, stacked; the torques recomputable for another lag.

    Attributes
    ----------
    A : numpy.ndarray, shape (n, 4, r)
        The regressor's base columns on each (filtered, decimated) sample.
    known : numpy.ndarray, shape (n, 4)
        The fixed parameters' terms (moved to the right-hand side).
    lengths : list of int
        Samples per log.
    logs : sequence of Log
        The logs, for the torques (:meth:`rhs`).
    settings : dict
        The fit's settings (filters, derivative).
    """

    A: np.ndarray
    known: np.ndarray
    lengths: list
    logs: Sequence[Log]
    settings: dict

    def rhs(self, T_act: float) -> np.ndarray:
        """The right-hand side with the torques applied behind a lag of ``T_act`` s, shape (n, 4)."""
        parts = []
        for log in self.logs:
            tau = applied_torque(log, **_deriv_settings(self.settings), T_act=T_act)
            rows = np.zeros((len(tau), S.N_Q))
            rows[:, S.Q1], rows[:, S.Q2] = tau[:, 0], tau[:, 1]
            parts.append(_equation_filter(rows, self.settings["equation_cutoff_hz"], _dt(log)))
        return np.concatenate(parts) - self.known


def _motions(logs: Sequence[Log], settings: dict) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each log's filtered angles, rates and accelerations ``(q, qd, qdd)``, edges trimmed."""
    out = []
    for log in logs:
        q, qd, qdd = _angle_derivatives(log, **_deriv_settings(settings))
        if len(q) < MIN_SAMPLES // 2:
            raise StateError(f"{log.name}: {len(q)} samples left after trimming the filter's edges "
                             f"(at least {MIN_SAMPLES // 2}); use a longer log or a higher cutoff")
        out.append((q, qd, qdd))
    return out


def _stack(logs: Sequence[Log], params: Parameters, base: BaseParameters, settings: dict,
           motions: list | None = None, offset: np.ndarray | None = None) -> _Equations:
    """The logs' equations; ``offset`` (4,) rad is added to the logged angles (encoder zeros)."""
    fixed = [_STANDARD.index(n) for n in settings["fixed"]]
    prior = standard_parameters(params)[fixed]
    A, known = [], []
    for log, (q, qd, qdd) in zip(logs, motions if motions is not None else _motions(logs, settings)):
        Y = regressor(q if offset is None else q + offset, qd, qdd, params, eps=settings["eps"])
        # known parameters: their terms move to the right-hand side
        terms = Y[:, :, fixed] @ prior if fixed else np.zeros((len(q), S.N_Q))
        A.append(_equation_filter(Y[:, :, list(base.columns)], settings["equation_cutoff_hz"], _dt(log)))
        known.append(_equation_filter(terms, settings["equation_cutoff_hz"], _dt(log)))
    return _Equations(np.concatenate(A), np.concatenate(known), [len(a) for a in A], logs, settings)


#: The encoder zeros ``identify(..., offsets=True)`` fits: the pendulum's two angles.
OFFSET_ANGLES = (S.PHI, S.THETA)
#: Largest encoder offset accepted, rad (beyond it the fit is refused as not identifiable).
OFFSET_BOUND = math.radians(10.0)


def _lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-scaled least squares of the stacked equations ``A (n, 4, r) x = b (n, 4)``."""
    Af = A.reshape(-1, A.shape[2])
    scale = np.linalg.norm(Af, axis=0)
    scale[scale == 0] = 1.0
    return np.linalg.lstsq(Af / scale, b.reshape(-1), rcond=None)[0] / scale


def _offset_jacobian(logs, params, base, settings, motions, offset, theta) -> np.ndarray:
    """d(A theta + known) / d offset of the pendulum's angles, shape (n, 4, 2), N m / rad.

    Differenced on the raw samples (central, 1e-6 rad), then through the equation filter: the
    filter is linear, so only the (n, 4) products are filtered, not every column of Y.
    """
    h = 1e-6
    fixed = [_STANDARD.index(n) for n in settings["fixed"]]
    full = np.zeros(len(_STANDARD))
    full[list(base.columns)] = theta
    full[fixed] = standard_parameters(params)[fixed]
    out = []
    for log, (q, qd, qdd) in zip(logs, motions):
        cols = []
        for j in OFFSET_ANGLES:
            step = np.zeros(S.N_Q)
            step[j] = h
            up = regressor(q + offset + step, qd, qdd, params, eps=settings["eps"]) @ full
            down = regressor(q + offset - step, qd, qdd, params, eps=settings["eps"]) @ full
            cols.append(_equation_filter((up - down) / (2 * h), settings["equation_cutoff_hz"], _dt(log)))
        out.append(np.stack(cols, axis=2))
    return np.concatenate(out)


def _fit_offsets(logs, params, base, settings, motions, lag) -> np.ndarray:
    """The pendulum's encoder offsets by Gauss-Newton on the joint problem (with the lag's search inside).

    The angles enter the regressor nonlinearly (``mzp g sin(phi + delta)``): each iteration solves the
    equations linearized in the offsets together with the base parameters, until the step is below
    1e-9 rad (two or three iterations). Returns the offsets (4,), rad (zero but for phi and theta).
    """
    offset, theta = np.zeros(S.N_Q), None
    for _ in range(12):
        eq = _stack(logs, params, base, settings, motions, offset)
        b = eq.rhs(_fit_lag(eq)[0] if lag == "fit" else lag)
        if theta is None:
            theta = _lstsq(eq.A, b)
        # the base parameters of the last joint step: with those of the current offsets alone (biased
        # by the offsets' error) the step would be short and the iteration only linear
        J = _offset_jacobian(logs, params, base, settings, motions, offset, theta)
        sol = _lstsq(np.concatenate([eq.A, J], axis=2), b)
        theta, step = sol[:-len(OFFSET_ANGLES)], sol[-len(OFFSET_ANGLES):]
        offset[list(OFFSET_ANGLES)] += step
        if not np.abs(offset).max() <= OFFSET_BOUND:
            raise IdentificationError(f"not identifiable: the encoder offsets ran beyond {math.degrees(OFFSET_BOUND):g} "
                                      f"deg (check the logs' angles, or fit without offsets)")
        if np.abs(step).max() < 1e-9:
            break
    return offset


def _equation_filter(x: np.ndarray, cutoff_hz: float | None, dt: float) -> np.ndarray:
    """A zero-phase low-pass on the samples of one side of the equations, then decimation.

    Applied alike to every column of Y and to the torques: ``Y theta = tau`` holds sample by
    sample, so it holds exactly after any linear filter applied to both sides. This filters the
    noise of the accelerations out of Y without the bias of filtering the angles that much before
    the (nonlinear) regressor. Decimated to ``_DECIMATION`` samples per period of the cut-off.
    """
    if cutoff_hz is None:
        return x
    _check_cutoff("equation_cutoff_hz", cutoff_hz, dt)
    cut, step = _equation_trim(cutoff_hz, dt)
    if len(x) <= 2 * cut + 10 * step:
        raise StateError(f"a log of {len(x)} samples is too short for equation_cutoff_hz = {cutoff_hz:g} Hz "
                         f"(it trims {cut} samples at each end)")
    return _filtered(x, dt, cutoff_hz)[cut:-cut:step]


def _weighted_fit(A: np.ndarray, b: np.ndarray):
    """Two-pass least squares: unweighted, then each equation weighted by 1/its residual RMS."""
    n, rows, r = A.shape
    w = np.ones(rows)
    for _ in range(2):
        Aw = (A * w[None, :, None]).reshape(-1, r)
        bw = (b * w[None, :]).reshape(-1)
        scale = np.linalg.norm(Aw, axis=0)
        scale[scale == 0] = 1.0
        sol, *_ = np.linalg.lstsq(Aw / scale, bw, rcond=None)
        x = sol / scale
        res = b - A @ x
        rms = np.sqrt((res ** 2).mean(axis=0))
        # The passive rows (no torque) are homogeneous in the pendulum's parameters: weighted by
        # their (small) residual they would pull those parameters to zero when Y is noisy. They
        # keep the weight of the actuated rows; the two actuated rows are weighted by their residual.
        act = np.maximum(rms[list(S.ACTUATED)], 1e-12 * max(rms.max(), 1e-300))
        w = np.full(rows, 1.0 / act.mean())
        w[list(S.ACTUATED)] = 1.0 / act
    return x, Aw / scale, scale, bw, rms


def identify(logs: Sequence[Log], params: Parameters | None = None, *, friction: str = "both",
             rotors: bool = True, eps: float = DEFAULT_EPS, cutoff_hz: float | None = None,
             equation_cutoff_hz: float | None = None, window: int = 9, order: int = 6,
             fixed: Sequence[str] = ("zzp",), max_condition: float = MAX_CONDITION,
             lag: float | str | None = None, offsets: bool = False) -> Identification:
    """Estimate the base parameters from one or more logs by weighted least squares.

    Parameters
    ----------
    logs : sequence of Log
        Their equations are stacked.
    params : Parameters, optional
        Geometry (L, g) and the prior for what cannot be split (default Table 1).
    friction : {"both", "viscous", "coulomb", "none"}
        Which friction columns to fit.
    rotors : bool
        Fit rotor inertias (they group with link 1 and link 4: the sums are what is identified).
    eps : float
        Coulomb smoothing rate, rad/s.
    cutoff_hz : float, optional
        Zero-phase low-pass on angles and torques before differentiating, Hz (None: clean logs).
        Keep it well above the motion's band (it filters before the nonlinear regressor).
    equation_cutoff_hz : float, optional
        Zero-phase low-pass on the equations (every column of Y and the torques), then decimation,
        Hz (None: none). Exact for any value; for quantized encoders at 1 kHz, 20 and 3 Hz did well.
    window, order : int
        Savitzky-Golay derivative settings (see :func:`derivatives`).
    fixed : sequence of str
        Standard parameters taken as known (from ``params``) rather than fitted. Default ``zzp``
        (Ipz, 3e-6 kg m^2 in Table 1): at the tilts of a balancing run its column is within
        O(tilt^2) of link 2's ``zz2`` column, and a small bias of the filtered data then moves
        both by far more than their size.
    max_condition : float
        Largest accepted condition number of the scaled regressor.
    lag : float or "fit", optional
        The actuator lag between the logged (commanded) torques and the applied ones, s: known
        (a number), estimated (``"fit"``: a bounded scalar search on the residual of the fit of the
        rest, then one joint Gauss-Newton step that gives its standard error), or None: ``params.T_act``.
    offsets : bool
        Also fit the zeros of the pendulum's encoders (phi, theta): the true angle is the logged one
        plus the offset, rad. Half a degree left out puts mzp 40 % off.

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        ``not identifiable: ...`` when the logs do not excite every base parameter.
    StateError
        A log is unusable (see :func:`check_log`).
    """
    params = params or Parameters()
    if not logs:
        raise StateError("no log to identify from")
    steps = {round(float(np.median(np.diff(lg.t))), 12) for lg in logs}
    if len(steps) > 1:
        raise StateError(f"the logs are sampled at different periods {sorted(steps)} s; resample them alike")
    settings = {"eps": float(eps), "cutoff_hz": cutoff_hz, "equation_cutoff_hz": equation_cutoff_hz,
                "window": int(window), "order": int(order), "friction": friction, "rotors": bool(rotors),
                "fixed": tuple(fixed), "lag": _lag_setting(lag, params), "offset": [0.0] * S.N_Q}
    unknown = sorted(set(fixed) - set(_STANDARD))
    if unknown:
        raise IdentificationError(f"cannot fix {unknown[0]!r}: not a standard parameter ({', '.join(_STANDARD)})")
    include = tuple(n for n in _include(friction, rotors) if n not in fixed)
    base = base_parameters(params, eps=eps, include=include)
    motions = _motions(logs, settings)
    offset = _fit_offsets(logs, params, base, settings, motions, settings["lag"]) if offsets else np.zeros(S.N_Q)
    eq = _stack(logs, params, base, settings, motions, offset)
    T, J = (_fit_lag(eq, LAG_BOUND) if settings["lag"] == "fit" else (settings["lag"], None))
    b = eq.rhs(T)
    extra, names = [], list(base.names)
    if J is not None:                                  # unknowns: theta, dT, d offsets
        extra.append(-J[:, :, None])
        names.append("T_act")
    if offsets:
        extra.append(_offset_jacobian(logs, params, base, settings, motions, offset, _lstsq(eq.A, b)))
        names += [f"{S.Q_NAMES[j]} offset" for j in OFFSET_ANGLES]
    A = np.concatenate([eq.A, *extra], axis=2)
    x, As, scale, bw, rms = _weighted_fit(A, b)
    s = np.linalg.svd(As, compute_uv=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not condition <= max_condition:
        raise IdentificationError(_not_identifiable(As, names, condition, max_condition))
    lags = _correlation_lags(settings, _dt(logs[0]))
    stderr = hac_stderr(As, bw - As @ (x * scale), A.shape[1], eq.lengths, lags) / scale
    share = np.abs(x) * np.sqrt((A ** 2).sum(axis=1).mean(axis=0)) / max(math.sqrt((b ** 2).sum(axis=1).mean()), 1e-300)
    r = len(base.names)
    lag_fit = None if J is None else (float(T + x[r]), float(stderr[r]))
    settings["T_act"] = float(T) if lag_fit is None else max(lag_fit[0], 0.0)
    offset_fit = None
    if offsets:
        k = len(OFFSET_ANGLES)
        offset[list(OFFSET_ANGLES)] += x[-k:]
        offset_fit = (offset[list(OFFSET_ANGLES)].copy(), stderr[-k:].copy())
    settings["offset"] = [float(v) for v in offset]
    return Identification(base, x[:r], stderr[:r], condition, rms, A.shape[0], params, settings, share[:r], lag_fit,
                          offset_fit)


#: The longest actuator lag ``identify(..., lag="fit")`` looks for, s.
LAG_BOUND = 0.05


def _lag_setting(lag, params: Parameters):
    if lag is None:
        return float(params.T_act)
    if isinstance(lag, str):
        if lag != "fit":
            raise IdentificationError(f"lag must be a time constant in s or 'fit', got {lag!r}")
        return lag
    if not (isinstance(lag, (int, float)) and math.isfinite(lag) and 0 <= lag <= LAG_BOUND):
        raise IdentificationError(f"lag must be a time constant in [0, {LAG_BOUND:g}] s or 'fit', got {lag!r}")
    return float(lag)


def _fit_lag(eq: _Equations, bound: float = LAG_BOUND) -> tuple[float, np.ndarray]:
    """The actuator lag that best explains the logs, and the equations' derivative with respect to it.

    The equations are linear in the base parameters for a given lag, so the lag is found by a
    bounded scalar search (Brent, ``scipy.optimize.minimize_scalar``) on the residual of the least-
    squares fit over the other parameters (variable projection): only the torques are recomputed.
    The derivative (central differences) lets the caller solve for a last correction together with
    the other parameters and report the lag's standard error with theirs.

    Parameters
    ----------
    eq : _Equations
    bound : float
        Longest lag searched, s.

    Returns
    -------
    T : float
        s.
    J : numpy.ndarray, shape (n, 4)
        d rhs / d T, N m / s.

    Raises
    ------
    IdentificationError
        If the best lag is at the bound (the logs ask for a longer one, or do not tell it).
    """
    from scipy.optimize import minimize_scalar

    n, rows, r = eq.A.shape
    A = eq.A.reshape(-1, r)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    Qm, _ = np.linalg.qr(A / scale)

    def residual(T: float) -> float:
        b = eq.rhs(T).reshape(-1)
        return float(b @ b - np.sum((Qm.T @ b) ** 2))

    best = minimize_scalar(residual, bounds=(0.0, bound), method="bounded", options={"xatol": 1e-8})
    T = float(best.x)
    if T > 0.99 * bound:
        raise IdentificationError(f"not identifiable: the actuator lag fit reached its bound {bound:g} s "
                                  f"(give the lag, or check the logs' torques)")
    h = max(1e-6, 1e-3 * T)
    lo = max(T - h, 0.0)
    J = (eq.rhs(T + h) - eq.rhs(lo)) / (T + h - lo)
    return T, J


def _correlation_lags(settings: dict, dt: float) -> int:
    """Samples over which the fit's residuals are correlated: two periods of the last filter's cut-off."""
    if settings["equation_cutoff_hz"] is not None:
        return 2 * _DECIMATION
    angle = 0 if settings["cutoff_hz"] is None else int(2.0 / (settings["cutoff_hz"] * dt))
    return settings["window"] + angle


def hac_stderr(X: np.ndarray, e: np.ndarray, rows: int, lengths: Sequence[int], lags: int) -> np.ndarray:
    """Standard errors of a least-squares fit whose residuals are correlated in time (Newey-West).

    ``cov = (X^T X)^-1 S (X^T X)^-1`` with ``S`` the sum over each log of the products of the
    per-sample scores ``s_t = X_t^T e_t`` (the ``rows`` equations of one sample together) at lags up to
    ``lags``, Bartlett-weighted ``1 - l / (lags + 1)`` (Newey & West 1987): after the equation filter
    neighbouring samples are not independent, and the usual ``sigma^2 (X^T X)^-1`` understates the
    errors. With ``lags = 0`` it is the heteroskedasticity-consistent (White) estimate.

    Parameters
    ----------
    X : numpy.ndarray, shape (n rows, p)
        The (weighted, scaled) regressor, samples' equations consecutive.
    e : numpy.ndarray, shape (n rows,)
        Residuals of the fit.
    rows : int
        Equations per sample.
    lengths : sequence of int
        Samples per log (lags do not cross logs).
    lags : int
        Largest lag, samples.

    Returns
    -------
    numpy.ndarray, shape (p,)
    """
    p = X.shape[1]
    scores = (X * e[:, None]).reshape(-1, rows, p).sum(axis=1)
    S = np.zeros((p, p))
    start = 0
    for n in lengths:
        g = scores[start:start + n]
        start += n
        S += g.T @ g
        for lag in range(1, min(lags, n - 1) + 1):
            c = g[lag:].T @ g[:-lag]
            S += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    inv = np.linalg.inv(X.T @ X)
    dof = X.shape[0] / max(X.shape[0] - p, 1)
    return np.sqrt(np.clip(np.diag(inv @ S @ inv) * dof, 0.0, None))


def _not_identifiable(As: np.ndarray, names: Sequence[str], condition: float, limit: float) -> str:
    _, s, vt = np.linalg.svd(As, full_matrices=False)
    weak = np.argsort(-np.abs(vt[-1]))[:3]
    names = ", ".join(names[i] for i in weak if abs(vt[-1][i]) > 0.2) or names[weak[0]]
    return (f"not identifiable: the logs do not excite every base parameter (condition number {condition:.3g} "
            f"> {limit:.3g}; weakest direction mostly {names}); excite more (larger amplitude, a wider band, "
            f"longer or more logs) or fit fewer parameters (--friction)")
