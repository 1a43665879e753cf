"""Many closed-loop runs at once: a Monte Carlo sweep over initial tilts (both cores).

Each run is the sampled-data LQR loop of :func:`sipfbm.engine.simloop.run_linear`
(ideal sensors, one RK4 step per sample); the runs are advanced side by side in
SIMD lanes by :func:`sipfbm.engine.lockstep.sweep_linear`, in chunks spread over
threads by the benchmark's engine (:class:`sipfbm.benchmark.engine.LocalExecutor`),
with the same outcomes as running each alone (``tests/test_lockstep.py``).

A rig with model extensions (friction, rotor inertia, actuator lag: :meth:`sipfbm.Parameters.extensions`)
runs the loop of :func:`sipfbm.engine.simloop.run_linear_ext` instead, by
:func:`sipfbm.engine.lockstep.sweep_linear_ext` (the drives start at rest); Table 1's rig never does
(``tests/test_sweep_extended.py``).
"""

from __future__ import annotations

import math
import numbers
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import is_real
from sipfbm.control.controllers import LQRController
from sipfbm.model.dynamics import SIPFBM
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.model.dynamics import check_start
from sipfbm.sim.simulation import FALL_LIMIT, SINGULARITY_LIMIT, check_settings
from sipfbm.core.stops import StopCode
from sipfbm.sim.trajectory import SETTLING_BAND


#: Runs per compiled call (between two calls of ``progress``): two blocks of SIMD lanes, so that a
#: thread that finishes early (or a core taken by another job) leaves little work to the others.
_CHUNK = 64


#: Most runs in one sweep (each keeps a few numbers; the runs' states are made up front).
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class SweepResult:
    """Per-run outcomes of a sweep (arrays of length ``runs``).

    Attributes
    ----------
    z0 : numpy.ndarray, shape (runs, 8)
        Initial states, rad and rad/s (:mod:`sipfbm.core.state`).
    code : numpy.ndarray of int, shape (runs,)
        A :class:`~sipfbm.core.stops.StopCode` per run (0: completed).
    t_end : numpy.ndarray, shape (runs,)
        Time the run ended, s.
    settling_time : numpy.ndarray, shape (runs,)
        First time from which the tilt stays within 0.5 deg to the end of the run
        (:func:`sipfbm.sim.trajectory.settling_index`), s; NaN if it never settled.
    peak_tilt : numpy.ndarray, shape (runs,)
        Largest tilt ``max(|phi|, |theta|)`` of the run, rad.
    peak_torque : numpy.ndarray, shape (runs,)
        Largest ``|tau_i|`` commanded in the run, N m.
    wall_time_s : float
        Wall-clock time of the whole sweep, s.
    workers : int
        Threads asked for (the engine's threads run the chunks of runs, one numba thread each).
    """

    z0: np.ndarray  #: (runs, 8) initial states
    code: np.ndarray  #: (runs,) a :class:`~sipfbm.core.stops.StopCode` per run (0: completed)
    t_end: np.ndarray  #: (runs,) time the run ended, s
    settling_time: np.ndarray  #: (runs,) s; NaN if it never settled within 0.5 deg
    peak_tilt: np.ndarray  #: (runs,) rad
    peak_torque: np.ndarray  #: (runs,) N m
    wall_time_s: float
    workers: int

    @property
    def balanced(self) -> np.ndarray:
        """Runs that completed and ended within the settling band."""
        return (self.code == StopCode.OK) & np.isfinite(self.settling_time)

    def stops(self) -> dict[str, int]:
        """How many runs stopped early, by kind (the member names of :class:`~sipfbm.core.stops.StopCode`).

        Returns
        -------
        dict of str to int
            ``{"FELL": 5, "NEAR_SINGULAR": 1}``: every kind that stopped a run, none that did not.
        """
        codes, counts = np.unique(self.code[self.code != StopCode.OK], return_counts=True)
        return {StopCode(int(c)).name: int(n) for c, n in zip(codes, counts)}

    def summary(self) -> dict:
        """JSON-ready figures of the sweep.

        Returns
        -------
        dict
            ``runs``, ``balanced``, ``fell``, ``stops`` (:meth:`stops`), settling-time median and
            95th percentile (s, of the balanced runs), peak tilt (deg), peak torque (N m), wall time (s),
            runs per second and the workers.
        """
        st = self.settling_time[self.balanced]
        return {
            "runs": int(len(self.code)),
            "balanced": int(self.balanced.sum()),
            "fell": int((self.code == StopCode.FELL).sum()),
            "stops": self.stops(),
            "settling_time_median_s": float(np.median(st)) if st.size else None,
            "settling_time_p95_s": float(np.percentile(st, 95)) if st.size else None,
            "peak_tilt_max_deg": float(np.degrees(self.peak_tilt.max())),
            "peak_torque_max_Nm": float(self.peak_torque.max()),
            "wall_time_s": self.wall_time_s,
            "runs_per_s": len(self.code) / self.wall_time_s if self.wall_time_s else None,
            "workers": self.workers,
        }


def _chunk(lo, z0, p, branch, dt, n, K, z_eq, tau_limit, fall_limit, x=None) -> dict:
    """The records of the runs from ``z0`` (rows ``lo`` on of the sweep).

    :func:`sipfbm.engine.lockstep.sweep_linear` for Table 1's model (``x`` None), else
    :func:`sipfbm.engine.lockstep.sweep_linear_ext` with the extensions ``x`` (16,).
    """
    from sipfbm.engine import lockstep as _lockstep

    m = len(z0)
    rec = {"code": np.zeros(m, np.int64), "done": np.zeros(m, np.int64), "peak_tilt": np.zeros(m),
           "peak_tau": np.zeros(m), "last_out": np.zeros(m, np.int64)}
    if x is None:
        _lockstep.sweep_linear(z0, p, branch, dt, n, K, z_eq, tau_limit, fall_limit, SINGULARITY_LIMIT,
                               SETTLING_BAND, rec["code"], rec["done"], rec["peak_tilt"], rec["peak_tau"],
                               rec["last_out"])
    else:
        _lockstep.sweep_linear_ext(z0, p, x, branch, dt, n, (K, z_eq, tau_limit),
                                   (float(fall_limit), SINGULARITY_LIMIT, SETTLING_BAND),
                                   tuple(rec[name] for name in ("code", "done", "peak_tilt", "peak_tau", "last_out")))
    return rec


def random_tilts(runs: int, max_tilt: float, seed: int = 0, z_eq=None) -> np.ndarray:
    """``runs`` initial states at ``z_eq`` (default the paper's) with phi, theta uniform in
    [-max_tilt, max_tilt] rad, drawn with ``seed``; shape (runs, 8).

    Parameters
    ----------
    runs : int
        Number of states, in ``[1, MAX_RUNS]``.
    max_tilt : float
        Largest initial ``|phi|``, ``|theta|``, rad, in ``(0, pi/2]``.
    seed : int
        Seed of :func:`numpy.random.default_rng`, in ``[0, 2**63)``.
    z_eq : array_like, shape (8,), optional
        The state the tilts are added to; default
        :data:`sipfbm.core.state.PAPER_EQUILIBRIUM`.

    Returns
    -------
    numpy.ndarray, shape (runs, 8)

    Raises
    ------
    SettingsError
        ``runs``, ``max_tilt`` or ``seed`` out of range, named in ``exc.settings``.
    """
    if not (isinstance(runs, numbers.Integral) and not isinstance(runs, bool) and 1 <= runs <= MAX_RUNS):
        raise SettingsError(f"runs must be an integer in [1, {MAX_RUNS:.0e}], got {runs!r}", ("runs",))
    if not (is_real(max_tilt) and 0 < max_tilt <= math.pi / 2):
        raise SettingsError(f"max_tilt must be a tilt in (0, pi/2] rad, got {max_tilt!r}", ("max_tilt",))
    if not (isinstance(seed, numbers.Integral) and not isinstance(seed, bool) and 0 <= seed < 2**63):
        raise SettingsError(f"seed must be an integer in [0, 2**63), got {seed!r}", ("seed",))
    rng = np.random.default_rng(seed)
    z0 = np.tile(S.PAPER_EQUILIBRIUM if z_eq is None else np.asarray(z_eq, float), (runs, 1))
    z0[:, S.PHI] = rng.uniform(-max_tilt, max_tilt, runs)
    z0[:, S.THETA] = rng.uniform(-max_tilt, max_tilt, runs)
    return z0


def sweep(model: SIPFBM, controller: LQRController, z0s, t_final: float = 10.0, dt: float = 1e-3, *,
          workers: int | None = None, fall_limit: float = FALL_LIMIT,
          progress: Callable[[int], None] | None = None, dry_run: bool = False) -> SweepResult | None:
    """Run the sampled LQR loop from each initial state in ``z0s``.

    Parameters
    ----------
    model : SIPFBM
        The plant; with model extensions (friction, rotor inertia, actuator lag) each run is
        :func:`sipfbm.simulate`'s of that rig (sampled, method ``"fast"``), the drives starting at rest.
    controller : LQRController
        A linear state feedback (its K, z_eq and torque limit are used).
    z0s : array_like, shape (runs, 8)
    t_final, dt : float
        Duration and sampling period, s.
    workers : int, optional
        Threads (each runs chunks of runs with one numba thread); default the number of CPUs.
    fall_limit : float
        A run stops when ``|phi|`` or ``|theta|`` exceeds this, rad.
    progress : callable, optional
        Called with the number of runs finished since the last call.
    dry_run : bool
        Check every argument (and that the starts assemble), run nothing, return None.

    Raises
    ------
    SettingsError
        A bad setting, named in ``exc.settings``.
    StateError, KinematicsError
        Bad or unassemblable initial states.
    """
    from sipfbm.benchmark.engine import LocalExecutor

    if not isinstance(model, SIPFBM):
        raise SettingsError(f"model must be a sipfbm.SIPFBM, got {type(model).__name__}", ("model",))
    if not isinstance(controller, LQRController):
        raise SettingsError("sweep takes an LQRController (a linear state feedback)", ("controller",))
    try:
        z0s = np.ascontiguousarray(z0s, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise StateError("z0s must be a finite real (runs, 8) array") from None
    if z0s.ndim != 2 or z0s.shape[1] != S.N_STATE or z0s.shape[0] < 1 or not np.all(np.isfinite(z0s)):
        raise StateError(f"z0s must be a finite (runs, 8) array, got shape {z0s.shape}")
    if dt is None:
        raise SettingsError("sweep runs sampled control: dt must be a sampling period, got None", ("dt",))
    check_settings(t_final, dt, fall_limit=fall_limit)
    if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise SettingsError(f"workers must be a positive integer, got {workers!r}", ("workers",))
    for z0 in (z0s[0], z0s[-1]):
        check_start(model, z0)
    if dry_run:
        return None
    runs = z0s.shape[0]
    n = int(round(t_final / dt))
    workers = workers or os.cpu_count() or 1
    code = np.zeros(runs, dtype=np.int64)
    done = np.zeros(runs, dtype=np.int64)
    last_out = np.zeros(runs, dtype=np.int64)
    peak_tilt = np.zeros(runs)
    peak_tau = np.zeros(runs)
    t0 = time.perf_counter()
    x = np.array(model.params.extensions()) if model.params.extended else None  # Table 1's rig: its own kernel
    tasks = [(lo, z0s[lo:lo + _CHUNK], model.parameter_array, model.branch, dt, n, controller.K, controller.z_eq,
              controller.tau_limit, fall_limit, x) for lo in range(0, runs, _CHUNK)]
    with LocalExecutor(workers) as executor:  # the benchmark's engine: chunks over threads
        for task, rec in executor.run(_chunk, tasks):
            lo, hi = task[0], task[0] + len(task[1])
            for name, out in (("code", code), ("done", done), ("peak_tilt", peak_tilt), ("peak_tau", peak_tau),
                              ("last_out", last_out)):
                out[lo:hi] = rec[name]
            if progress is not None:
                progress(hi - lo)
    wall = time.perf_counter() - t0
    t_end = done * dt
    # settling_index of the run's tilts Z[:done + 1]: from the sample after the last one outside the band.
    settle = np.where(last_out < 0, 0.0, (last_out + 1) * dt)
    settle[last_out == done] = np.nan
    return SweepResult(z0s, code, t_end, settle, peak_tilt, peak_tau, wall, workers)
