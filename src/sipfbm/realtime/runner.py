"""The fixed-rate control loop: read, estimate, control, supervise, write, log.

Each cycle starts on an absolute deadline ``t0 + k period`` read from the
loop's :class:`~sipfbm.realtime.clock.Clock` (a late cycle does not push the
later ones: no drift from sleep errors). The loop sleeps until shortly before
the deadline and spins the rest. It measures its own timing: the period between
cycle starts, how late each cycle starts, overruns (a cycle still running at
the next deadline; the missed deadlines are skipped, not caught up), and the
controller's computation time. Its report (:class:`RunResult`) says what
happened, not what was planned: the elapsed time on the clock, the deadlines
missed, the effective rate.

The run is three pieces: setup (checks, buffers, the warm-up), the cycles
(:class:`_Loop`), and the teardown, an :class:`contextlib.ExitStack` of the
resources taken for the run (signal handlers, scheduling policy, memory lock,
the collector, the plant: see :mod:`.scheduling`), which zeroes the outputs and
disables the drives on every way out.

What Python promises here, on a non-real-time kernel: the mean rate, no drift,
and a measured, reported jitter; not a bound on the worst case (the scheduler,
the garbage collector and other processes can delay a cycle by milliseconds).
The watchdog turns such a delay into a safe stop rather than a silent one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import is_real
from sipfbm.engine.sensing import measure
from sipfbm.core.errors import SettingsError
from sipfbm.scenario.sensors import filter_gain
from sipfbm.realtime.clock import SYSTEM_CLOCK, Clock
from sipfbm.core.columns import TRACKING_LOG_COLUMNS
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.plant import Plant, PlantError, PlantTimeout
from sipfbm.realtime.ring import SampleRing
from sipfbm.realtime.scheduling import (
    StopFlag,
    check_spin,
    collector_paused,
    fifo_scheduling,
    locked_memory,
    rt_throttling,
    stop_on_signals,
    wait_until,
)
from sipfbm.realtime.supervisor import Supervisor

# check_spin, rt_throttling and wait_until live in .scheduling; importable from here as before.
__all__ = ["RunResult", "run_loop", "check_timing", "check_spin", "rt_throttling", "wait_until",
           "MIN_PERIOD_S", "MAX_PERIOD_S", "MAX_DURATION_S", "MAX_MISSED_SHARE"]

#: A run that missed more than this share of its deadlines gets a :meth:`RunResult.timing_warning`.
MAX_MISSED_SHARE = 0.01

#: Largest angle a plant may report, rad (about 16,000 turns: past any encoder counter's range on a rig
#: whose joints turn less than a turn); beyond it the reading is the plant's failure, not a state.
MAX_READING_RAD = 1e5


@dataclass
class RunResult:
    """What a run did, and how well it kept time.

    Attributes
    ----------
    stop_reason : str
        ``"completed"``, or why the run stopped (a trip, the watchdog, a signal).
    cycles : int
        Cycles that sent the controller's (supervised) command; the cycle
        that trips sends zero and is not counted.
    duration_s : float
        ``cycles`` x the period, s: the time the commands would have covered
        had every deadline been met (kept for the existing reports; see
        ``elapsed_s`` for the time the run took).
    packets_lost : int
        Reads that timed out (each loses its deadline).
    max_tilt_deg : float
        Largest tilt max(``|phi|``, ``|theta|``) read, deg.
    final_tilt_deg : float
        Last tilt read, deg.
    balanced : bool
        Completed, with the final tilt within the run's ``balanced_tilt_deg``.
    period_us : numpy.ndarray
        Intervals between successive cycle starts, us.
    late_us : numpy.ndarray
        Per cycle started: its start minus its deadline, us.
    compute_us : numpy.ndarray
        Per cycle: the controller's time, us.
    overruns : int
        Cycles still running at the next deadline.
    clipped : int
        Cycles whose torque the supervisor clipped.
    log : str or None
        The CSV log's path.
    stopped_at_ns : int
        The clock's time when the loop left, ns (before the outputs were zeroed).
    scheduler : str
        The scheduling policy the loop ran under, and whether memory was locked.
    nominal_us : float
        The sampling period, us.
    elapsed_s : float
        Measured on the clock from the first deadline to the stop, s. A
        completed run holds its last command for its whole period, so that
        an undisturbed run's ``elapsed_s`` is its duration.
    deadlines_missed : int
        Deadlines at which no command was sent on time: skipped after an
        overrun (``deadlines_skipped``) or lost to a read timeout
        (``packets_lost``).
    deadlines_skipped : int
        Deadlines skipped by the catch-up after an overrun (not caught up).
    log_error : str or None
        Why the log's last rows or its summary (in ``LOG.json``) could not be
        written after the run, e.g. a full disk (None: the log is complete,
        or there was none). A failure while the loop ran stops it instead,
        with the stop reason ``"log: ..."``.
    tracking : dict or None
        On a tracking run (a supervisor with a reference), the base's distance from the reference
        over the cycles it checked (:meth:`Supervisor.tracking_summary`); None otherwise.
    slow_controller : dict or None
        When the controller ran beside the loop (:mod:`.multirate`): its updates, failures, stale and
        fallback cycles and solve times (:meth:`~sipfbm.realtime.multirate.MultiRate.summary`); None otherwise.
    """

    stop_reason: str
    cycles: int
    duration_s: float
    packets_lost: int
    max_tilt_deg: float
    final_tilt_deg: float
    balanced: bool
    period_us: np.ndarray = field(repr=False)
    late_us: np.ndarray = field(repr=False)
    compute_us: np.ndarray = field(repr=False)
    overruns: int = 0
    clipped: int = 0
    log: str | None = None
    stopped_at_ns: int = 0
    scheduler: str = "SCHED_OTHER"
    nominal_us: float = 1000.0
    elapsed_s: float = 0.0
    deadlines_missed: int = 0
    deadlines_skipped: int = 0
    log_error: str | None = None
    tracking: dict | None = None
    slow_controller: dict | None = None

    @property
    def effective_rate_hz(self) -> float:
        """Commands sent per second of the run: ``cycles / elapsed_s``, Hz (0 for a run with no elapsed time)."""
        return self.cycles / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def missed_share(self) -> float:
        """The share of the run's deadlines that were missed: ``missed / (cycles + missed)`` (0 to 1)."""
        total = self.cycles + self.deadlines_missed
        return self.deadlines_missed / total if total else 0.0

    def hint(self) -> str | None:
        """What to try after a stop the machine, not the rig, caused (a watchdog or an overrun), else None.

        Returns
        -------
        str or None
        """
        if not self.stop_reason.startswith("watchdog"):
            return None
        return ("the loop or the rig did not get a core in time; on a machine shared with other work, try "
                "--rt-priority 0 (ordinary scheduling, which let every such run complete there) or a longer "
                "--watchdog-ms")

    def timing_warning(self, max_missed_share: float = MAX_MISSED_SHARE) -> str | None:
        """One line on the run's timing when it missed more than ``max_missed_share`` of its deadlines, else None.

        Parameters
        ----------
        max_missed_share : float
            The share of deadlines (0 to 1) a run may miss without a warning
            (default :data:`MAX_MISSED_SHARE`, 1 %).

        Returns
        -------
        str or None
            E.g. ``"timing: 39.0 % of the deadlines missed (1170 of 3000:
            1100 skipped after overruns, 70 lost to read timeouts); 1830
            commands in 3.000 s, 610 Hz effective against 1000 Hz nominal"``.
        """
        if self.missed_share <= max_missed_share:
            return None
        return (f"timing: {100 * self.missed_share:.1f} % of the deadlines missed "
                f"({self.deadlines_missed} of {self.cycles + self.deadlines_missed}: "
                f"{self.deadlines_skipped} skipped after overruns, {self.packets_lost} lost to read timeouts); "
                f"{self.cycles} commands in {self.elapsed_s:.3f} s, {self.effective_rate_hz:.0f} Hz effective "
                f"against {1e6 / self.nominal_us:.0f} Hz nominal")

    def summary(self) -> dict:
        """JSON-ready summary: ``balanced``, ``max_tilt_deg``, ``stop_reason``, timing in us, the honest figures.

        Returns
        -------
        dict
            The keys of the earlier reports (``cycles``, ``duration_s``,
            ``period_p50_us``, ``worst_late_us``, ``overruns``, ...) and
            ``elapsed_s``, ``deadlines_missed``, ``deadlines_skipped``,
            ``effective_rate_hz``, ``timing_warning`` (:meth:`timing_warning`)
            and ``log_error``; on a tracking run, ``tracking`` (:attr:`tracking`); with a slow controller,
            ``slow_controller`` (:attr:`slow_controller`).
        """

        def pct(a, q):
            return float(np.percentile(a, q)) if a.size else None

        period_err = np.abs(self.period_us - self.nominal_us) if self.period_us.size else self.period_us
        return {
            "balanced": self.balanced,
            "max_tilt_deg": self.max_tilt_deg,
            "final_tilt_deg": self.final_tilt_deg,
            "stop_reason": self.stop_reason,
            "cycles": self.cycles,
            "duration_s": self.duration_s,
            "elapsed_s": self.elapsed_s,
            "deadlines_missed": self.deadlines_missed,
            "deadlines_skipped": self.deadlines_skipped,
            "effective_rate_hz": self.effective_rate_hz,
            "period_p50_us": pct(self.period_us, 50),
            "period_p99_us": pct(self.period_us, 99),
            "period_error_p99_us": pct(period_err, 99),
            "worst_late_us": float(self.late_us.max()) if self.late_us.size else None,
            "late_p99_us": pct(self.late_us, 99),
            "overruns": self.overruns,
            "compute_p50_us": pct(self.compute_us, 50),
            "compute_p99_us": pct(self.compute_us, 99),
            "packets_lost": self.packets_lost,
            "torque_clipped_cycles": self.clipped,
            "scheduler": self.scheduler,
            "log": self.log,
            "timing_warning": self.timing_warning(),
            "hint": self.hint(),
            "log_error": self.log_error,
            **({"tracking": self.tracking} if self.tracking is not None else {}),
            **({"slow_controller": self.slow_controller} if self.slow_controller is not None else {}),
        }


#: Sampling periods the loop accepts, s: 10 kHz (beyond what Python can keep) to 1 Hz.
MIN_PERIOD_S, MAX_PERIOD_S = 1e-4, 1.0
#: Longest run, s: the loop keeps every cycle's timing (4 arrays of 8-byte floats; 115 MB at 1 kHz).
MAX_DURATION_S = 3600.0


def check_timing(duration_s: float, period_s: float) -> None:
    """Refuse a duration or a sampling period the loop cannot run.

    Parameters
    ----------
    duration_s : float
        Length of the run, s.
    period_s : float
        Sampling period, s.

    Raises
    ------
    SettingsError
        If ``duration_s`` is not in (0, :data:`MAX_DURATION_S`] or ``period_s``
        not in [:data:`MIN_PERIOD_S`, :data:`MAX_PERIOD_S`].
    """
    if not (is_real(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        raise SettingsError(f"duration must be in (0, {MAX_DURATION_S:g}] s, got {duration_s!r}", ("duration_s",))
    if not (is_real(period_s) and MIN_PERIOD_S <= period_s <= MAX_PERIOD_S):
        raise SettingsError(f"period must be in [{MIN_PERIOD_S:g}, {MAX_PERIOD_S:g}] s, got {period_s!r}",
                            ("period_s",))
    if period_s > duration_s:
        raise SettingsError(f"the period {period_s!r} s is longer than the run ({duration_s!r} s)",
                            ("period_s", "duration_s"))


class _Series:
    """A float series in a preallocated array: appending allocates nothing (no collector, no growth)."""

    __slots__ = ("data", "n")

    def __init__(self, capacity: int) -> None:
        self.data = np.empty(capacity)
        self.n = 0

    def append(self, value: float) -> None:
        self.data[self.n] = value
        self.n += 1

    def last(self, default: float = 0.0) -> float:
        return float(self.data[self.n - 1]) if self.n else default

    def array(self) -> np.ndarray:
        return self.data[: self.n].copy()


def _reason(exc: OSError) -> str:
    """An OSError's reason, without the file name the caller names itself: ``"No space left on device"``."""
    return exc.strerror or str(exc) or type(exc).__name__


def _two_floats(tau) -> tuple[float, float]:
    """The controller's output as two floats for the log (NaN where it is not two numbers)."""
    try:
        a = np.asarray(tau, dtype=float).reshape(-1)
        return (float(a[0]), float(a[1])) if a.size == 2 else (math.nan, math.nan)
    except (TypeError, ValueError):
        return math.nan, math.nan


def _controller_failure(exc: Exception) -> str:
    """The stop reason for a controller that raised ``exc``: sipfbm's own message (a plug-in's failure, named
    by :mod:`sipfbm.control.plugin`), else the exception's type and message."""
    from sipfbm.core.errors import SipfbmError

    return str(exc) if isinstance(exc, SipfbmError) else f"controller raised {type(exc).__name__}: {exc}"


def _warm_up(controller, supervisor: Supervisor) -> None:
    """Run every compiled or lazily imported piece once before the drives are enabled,
    so that the first cycles do not pay for JIT loading (hundreds of ms)."""
    y = S.PAPER_EQUILIBRIUM.copy()
    scratch = np.zeros(4)
    measure(y, scratch, scratch, True, 0.5, 1e-3, True, np.zeros(4), np.zeros(4), np.zeros(8))
    Supervisor(limits=supervisor.limits, params=supervisor.params, branch=supervisor.branch,
               reference=supervisor.reference).check(0.0, y, [0.0, 0.0])
    try:
        controller(0.0, y.copy())
    except Exception:  # noqa: BLE001 - a failing controller is caught (and reported) in the loop itself
        pass


def _slow_host(controller, supervisor: Supervisor, period_s: float):
    """The :class:`~.multirate.MultiRate` that hosts ``controller`` beside the loop, or None for a fast one.

    ``controller`` itself if it is one (its loop period must be ``period_s``); one made for a controller whose
    declared period is longer than ``period_s`` (:func:`~.multirate.slow_period`), its fast law limited to the
    supervisor's torque limit (and the controller's own ``options.tau_limit``, if smaller).
    """
    from sipfbm.realtime import multirate
    from sipfbm.realtime.multirate import MultiRate, slow_period

    if isinstance(controller, MultiRate):
        if abs(controller.loop_period_s - period_s) > 1e-12:
            raise SettingsError(f"the slow controller's fast law was designed for a {controller.loop_period_s:g} s "
                                f"period, the loop runs at {period_s:g} s", ("period_s",))
        return controller
    if slow_period(controller, period_s) is None:
        return None
    own = getattr(getattr(controller, "options", None), "tau_limit", None)
    limit = supervisor.limits.tau_limit if not is_real(own) else min(supervisor.limits.tau_limit, float(own))
    return MultiRate(controller, supervisor.params, period_s, tau_limit=limit, worker=multirate.DEFAULT_WORKER)


@contextmanager
def _plant_session(plant: Plant) -> Iterator[None]:
    """Open the plant for the body; on every way out zero its outputs, disable its drives, and close it.

    A plant whose ``open`` failed half-way is disabled and closed too
    (``disable`` must be safe at any time).
    """
    try:
        plant.open()
        yield
    finally:
        try:
            plant.disable()  # zero outputs first, then disable the drives
        finally:
            plant.close()


class _Loop:
    """One run's cycles and what they measured; :meth:`cycle` is one period of the loop.

    Everything a cycle touches is allocated here, before the run: the
    per-cycle series are preallocated, so that appending allocates nothing.
    """

    def __init__(self, plant: Plant, controller: Callable, supervisor: Supervisor, log: LogWriter | None,
                 clock: Clock, *, period_s: float, n_max: int, cutoff_hz: float, spin_s: float,
                 tap: SampleRing | None = None) -> None:
        limits = supervisor.limits
        self.tap = tap
        self.plant, self.controller, self.supervisor, self.log, self.clock = plant, controller, supervisor, log, clock
        self.period_s, self.n_max, self.cutoff_hz = period_s, n_max, cutoff_hz
        self.period_ns = int(round(period_s * 1e9))
        self.spin_ns = int(spin_s * 1e9)
        self.read_timeout = min(limits.read_timeout, 0.8 * period_s)  # a reply later than this misses the cycle
        self.silence_ns = limits.read_timeout * 1e9
        self.max_late_periods = limits.max_late_periods
        self.max_late_ns = limits.max_late_periods * self.period_ns
        self.alpha = filter_gain(cutoff_hz, period_s)
        self.zeros4, self.y_prev, self.v = np.zeros(4), np.zeros(4), np.zeros(4)
        self.z_in, self.y = np.zeros(S.N_STATE), np.zeros(S.N_STATE)
        self.tau_zero = np.zeros(S.N_INPUT)
        self.periods, self.lates, self.computes, self.tilts = (_Series(n_max + 1) for _ in range(4))
        self.lost = self.overruns = self.skipped = self.cycles = 0
        self.stop_reason = "completed"
        self.first = True
        self.t_prev_ns: int | None = None
        self.start_prev: int | None = None
        self.t0: int | None = None
        self.last_good = 0
        self.stopped_at = 0
        self.log_error: str | None = None

    def trip(self, reason: str) -> None:
        """Trip the supervisor (first reason wins) and stop the run with its reason."""
        self.supervisor.trip(reason)
        self.stop_reason = self.supervisor.reason

    def run(self, stop) -> None:
        """The cycles, on absolute deadlines, until the last deadline, a stop request or a trip."""
        self.t0 = self.last_good = self.clock.now_ns()
        k = 0
        while k < self.n_max:
            deadline = self.t0 + k * self.period_ns
            start = wait_until(deadline, self.spin_ns, self.clock)
            if stop.reason:
                self.stop_reason = stop.reason
                return
            k = self.cycle(k, start, deadline)
            if k is None:
                return
        wait_until(self.t0 + self.n_max * self.period_ns, self.spin_ns, self.clock)  # the last command's period

    def cycle(self, k: int, start: int, deadline: int) -> int | None:
        """Cycle ``k``, started at ``start`` for ``deadline`` (ns): the next deadline's index, or None to stop."""
        late = start - deadline
        self.lates.append(late / 1e3)
        if self.start_prev is not None:
            self.periods.append((start - self.start_prev) / 1e3)
        self.start_prev = start
        if late > self.max_late_ns:
            self.trip(f"watchdog: cycle {k} started {late / 1e6:.2f} ms late "
                      f"(more than {self.max_late_periods} periods)")
            return None
        try:
            reading = self.plant.read(self.read_timeout)
        except PlantTimeout:
            return self._lost(k)
        except PlantError as exc:
            self.trip(f"plant failed: {exc}")
            return None
        self.last_good = self.clock.now_ns()
        if not np.isfinite(reading.angles).all():  # the plant's fault, named before any estimate or control
            self.trip(f"plant failed: a reading that is not finite: angles {reading.angles.tolist()} "
                      f"(request {reading.seq})")
            return None
        if np.abs(reading.angles).max() > MAX_READING_RAD:  # no encoder counts that far: a broken plant
            self.trip(f"plant failed: a reading no encoder can give: angles {reading.angles.tolist()} rad, more "
                      f"than {MAX_READING_RAD:g} rad (request {reading.seq})")
            return None
        t = self._estimate(reading)
        c0 = self.clock.now_ns()
        try:
            tau_cmd = self.controller(t, self.y.copy())
        except Exception as exc:  # a user's controller failed: stop safely, say why
            self.trip(_controller_failure(exc))
            return None
        self.computes.append((self.clock.now_ns() - c0) / 1e3)
        verdict = self.supervisor.check(t, self.y, tau_cmd)  # before the write, always
        sent = self.tau_zero if verdict.tripped else verdict.tau
        self.plant.write(sent)
        if self.tap is not None:  # the live view's ring: no lock, no wait (see .ring)
            self.tap.write(t, self.y, sent)
        self.tilts.append(max(abs(self.y[S.PHI]), abs(self.y[S.THETA])))
        logged = self.log is None or self._log_row(t, sent, tau_cmd, start, late, verdict.tripped)
        if verdict.tripped:
            self.stop_reason = verdict.reason
            return None
        self.cycles += 1  # the command was sent, logged or not
        return self._next_deadline(k + 1) if logged else None

    def _log_row(self, t: float, sent, tau_cmd, start: int, late: int, tripped: bool) -> bool:
        """Log the cycle (the cycle that trips too, with tripped = 1 and zero torque sent); a log that cannot be
        written (a full disk) stops the run: False."""
        cmd1, cmd2 = _two_floats(tau_cmd)
        reference = self.supervisor.reference_at(t) if self.log.columns is TRACKING_LOG_COLUMNS else ()
        try:
            self.log.row([t, *self.y.tolist(), float(sent[0]), float(sent[1]), cmd1, cmd2, (start - self.t0) / 1e9,
                          self.periods.last(), late / 1e3, self.computes.last(), self.lost, int(tripped), *reference])
        except OSError as exc:
            self.trip(f"log: {_reason(exc)} ({self.log.path})")
            return False
        return True

    def _lost(self, k: int) -> int | None:
        """A read timed out: deadline ``k`` is lost; trip if the plant has been silent too long."""
        self.lost += 1
        silent = self.clock.now_ns() - self.last_good
        if silent > self.silence_ns:
            self.trip(f"watchdog: no reading from the plant for {silent / 1e6:.1f} ms")
            return None
        return k + 1

    def _estimate(self, reading) -> float:
        """The measurement ``y`` of a reading (filtered-difference rates over its timestamps); its time, s."""
        self.z_in[:4] = reading.angles
        dt = self.period_s if self.t_prev_ns is None else max((reading.t_ns - self.t_prev_ns) / 1e9, 1e-6)
        alpha = self.alpha if dt == self.period_s else filter_gain(self.cutoff_hz, dt)
        measure(self.z_in, self.zeros4, self.zeros4, True, alpha, dt, self.first, self.y_prev, self.v, self.y)
        self.first = False
        self.t_prev_ns = reading.t_ns
        return reading.t_ns / 1e9

    def _next_deadline(self, k: int) -> int | None:
        """After a cycle: ``k``, or past an overrun the first deadline still ahead (the missed ones skipped)."""
        end = self.clock.now_ns()
        over = end - (self.t0 + k * self.period_ns)
        if over <= 0:
            return k
        self.overruns += 1
        if over > self.max_late_ns:
            self.trip(f"watchdog: cycle {k - 1} overran its deadline by {over / 1e6:.2f} ms "
                      f"(more than {self.max_late_periods} periods)")
            return None
        k_next = -(-(end - self.t0) // self.period_ns)
        self.skipped += min(k_next, self.n_max) - k
        return k_next

    def result(self, *, balanced_tilt_deg: float, scheduler: str) -> RunResult:
        """The run's report."""
        tilt = np.degrees(self.tilts.array()) if self.tilts.n else np.zeros(1)
        final = float(tilt[-1])
        return RunResult(
            stop_reason=self.stop_reason, cycles=self.cycles, duration_s=self.cycles * self.period_s,
            packets_lost=self.lost, max_tilt_deg=float(tilt.max()), final_tilt_deg=final,
            balanced=self.stop_reason == "completed" and final <= balanced_tilt_deg,
            period_us=self.periods.array(), late_us=self.lates.array(), compute_us=self.computes.array(),
            overruns=self.overruns, clipped=self.supervisor.clipped_count,
            log=None if self.log is None else str(self.log.path), stopped_at_ns=self.stopped_at,
            scheduler=scheduler, nominal_us=self.period_s * 1e6,
            elapsed_s=0.0 if self.t0 is None else (self.stopped_at - self.t0) / 1e9,
            deadlines_missed=self.skipped + self.lost, deadlines_skipped=self.skipped, log_error=self.log_error,
            tracking=self.supervisor.tracking_summary())


def run_loop(plant: Plant, controller, supervisor: Supervisor, *, duration_s: float, period_s: float = 1e-3,
             cutoff_hz: float = 20.0, log: LogWriter | None = None, spin_s: float = 3e-4,
             balanced_tilt_deg: float = 5.0, rt_priority: int | None = None,
             lock_memory: bool = False, clock: Clock | None = None, stop: StopFlag | None = None,
             tap: SampleRing | None = None) -> RunResult:
    """Run the control loop on ``plant`` for ``duration_s`` seconds (or until a stop).

    Each cycle: wait for its deadline; stop if a signal asked; read the plant
    (a timeout loses the cycle; the watchdog trips after ``read_timeout`` of
    silence); estimate the rates; call the controller; let the supervisor
    check the command; write what it allows; log. The plant is opened,
    enabled, and -- whatever happens, including an exception, Ctrl-C or
    SIGTERM -- its outputs are zeroed and its drives disabled before this
    returns; the log is flushed and closed.

    Parameters
    ----------
    plant : Plant
        The rig's I/O (:class:`~sipfbm.realtime.plant.Plant`).
    controller : callable
        ``controller(t, y) -> tau``: t in s, y (8,) the measured state in the
        order of :mod:`sipfbm.core.state`, tau (2,) in N m. Its ``reset()``, if
        any, is called before the run. One that declares an update period
        (``control_period`` or ``options.period``, s) longer than
        ``period_s`` runs beside the loop, in a worker, and the cycle applies
        the fast law it hands over (:mod:`.multirate`; pass a
        :class:`~.multirate.MultiRate` to choose its settings); the report's
        ``slow_controller`` says how that went.
    supervisor : Supervisor
        Checks every command before it is sent; its limits include the watchdog.
    duration_s : float
        Length of the run, s.
    period_s : float
        Sampling period, s.
    cutoff_hz : float
        Corner frequency of the filtered-difference velocity estimate, Hz.
    log : LogWriter, optional
        Gets one row per cycle (the tripping cycle too, with ``tripped = 1``)
        and the summary; closed on the way out.
    spin_s : float
        The loop sleeps until this long before a deadline, then spins, s. At
        ``spin_s >= period_s`` it never sleeps: on a virtual machine, where
        waking a halted virtual CPU can take milliseconds, that removes most
        late starts at the price of a busy core (see docs/realtime.md). Not
        allowed with ``rt_priority`` while the kernel throttles real-time
        tasks (:func:`~sipfbm.realtime.scheduling.rt_throttling`).
    balanced_tilt_deg : float
        The run counts as balanced if it completed (no trip, no stop) with its
        final tilt within this, deg.
    rt_priority : int, optional
        Run the loop (and a plant process it starts) under SCHED_FIFO at this
        priority (1-99) when the OS permits; the previous policy is restored
        afterwards. ``RunResult.scheduler`` says what was obtained.
    lock_memory : bool
        Lock the process's memory (``mlockall``) for the run when the OS
        permits, so that no cycle waits on a page fault; unlocked afterwards.
        ``RunResult.scheduler`` says whether it was obtained.
    clock : Clock, optional
        Where the loop reads the time and how it sleeps (``now_ns()``,
        ``sleep(seconds)``); default the machine's
        (:data:`~sipfbm.realtime.clock.SYSTEM_CLOCK`). Tests pass a fake one.
    stop : StopFlag, optional
        A stop flag whose signal handlers the caller installed
        (:func:`~sipfbm.realtime.scheduling.stop_on_signals`), e.g. for a
        whole command, so that a signal before the run or after it never
        interrupts the command. None: SIGINT and SIGTERM are caught for the
        run, from before the plant is opened until the summary is written
        (further signals during the shutdown change nothing), and given back
        after. A stop asked before the plant is opened opens nothing; one
        asked before the drives are enabled does not enable them.
    tap : SampleRing, optional
        Gets every cycle's time (s), measured state and sent torque (the
        tripping cycle's zero too), for a reader in another thread such as the
        live view (:mod:`sipfbm.viz.live`); the loop never waits for it.

    Returns
    -------
    RunResult
        The stop reason, the tilt, and the timing as it happened
        (``elapsed_s``, ``deadlines_missed``, ``effective_rate_hz``,
        :meth:`RunResult.timing_warning`). A log that cannot be written
        stops the run (``"log: No space left on device (PATH)"``); one whose
        last rows or summary cannot be written after the run says so in
        ``log_error``. Either way the result is returned.

    Raises
    ------
    SettingsError
        An impossible duration, period or spin, before the plant is touched.
    """
    check_timing(duration_s, period_s)
    check_spin(spin_s, period_s, rt_priority)
    clock = SYSTEM_CLOCK if clock is None else clock
    host = _slow_host(controller, supervisor, period_s)  # a slow controller runs beside the cycle
    loop = _Loop(plant, controller if host is None else host, supervisor, log, clock, period_s=period_s,
                 n_max=int(round(duration_s / period_s)), cutoff_hz=cutoff_hz, spin_s=spin_s, tap=tap)
    _warm_up(controller if host is None else host.controller, supervisor)
    if hasattr(loop.controller, "reset"):
        try:
            loop.controller.reset()
        except Exception as exc:  # noqa: BLE001 - the run stops before the plant is opened, and says why
            loop.trip(_controller_failure(exc))
    with ExitStack() as signals:  # the handlers stay until the summary is written: the shutdown is not interrupted
        if stop is None:
            stop = signals.enter_context(stop_on_signals())
        if log is not None:
            signals.callback(log.release)  # the summary's reserved space, if the summary never came
        with ExitStack() as stack:  # unwound in reverse: drives disabled first, the log closed last
            if log is not None:
                stack.callback(_close_log, log, loop)
            scheduler = stack.enter_context(fifo_scheduling(rt_priority))
            memory = stack.enter_context(locked_memory(lock_memory))
            # a worker started under SCHED_FIFO leaves it for ordinary scheduling at a raised priority (.multirate)
            started = host is not None and loop.stop_reason == "completed"  # not after a failed reset
            hosted = stack.enter_context(host.running()) if started else ""
            stack.enter_context(collector_paused())  # no collector pauses inside the loop
            _run_plant(loop, plant, stop, stack)
        result = loop.result(balanced_tilt_deg=balanced_tilt_deg,
                             scheduler=", ".join(part for part in (scheduler, memory, hosted) if part))
        result.slow_controller = None if host is None else host.summary()
        if log is not None:
            try:
                log.finish(result.summary())
            except OSError as exc:
                result.log_error = result.log_error or f"the summary was not written: {_reason(exc)}"
    return result


def _run_plant(loop: _Loop, plant: Plant, stop: StopFlag, stack: ExitStack) -> None:
    """Open the plant (closed by ``stack``), enable it and run the cycles, unless a stop came first."""
    failed = loop.stop_reason != "completed"  # the controller's reset failed: nothing is opened
    try:
        if stop.reason is None and not failed:  # a stop asked during the start (Ctrl-C) opens nothing
            stack.enter_context(_plant_session(plant))
        if stop.reason is None and not failed:  # nor enables the drives
            plant.enable()
            loop.run(stop)
        elif not failed:
            loop.stop_reason = stop.reason
    except PlantError as exc:
        loop.trip(f"plant failed: {exc}")
    loop.stopped_at = loop.clock.now_ns()


def _close_log(log: LogWriter, loop: _Loop) -> None:
    """Close the log last; a failure of its last rows (a full disk) is the run's ``log_error``, not an exception."""
    try:
        log.close()
    except OSError as exc:
        loop.log_error = f"the last rows were not written: {_reason(exc)} ({log.path})"
