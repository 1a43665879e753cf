"""OS plumbing of the real-time loop: scheduling policy, memory locking, the collector, signals, waiting.

Each resource the loop takes from the OS for a run is a context manager that
gives it back on every way out, so that the runner can stack them in a
:class:`contextlib.ExitStack`:

=========================  ==============================================================
:func:`fifo_scheduling`    SCHED_FIFO at a priority when permitted; the old policy restored
:func:`locked_memory`      ``mlockall(MCL_CURRENT | MCL_FUTURE)`` when permitted; unlocked
:func:`collector_paused`   a full collection, then the garbage collector off; back on after
:func:`stop_on_signals`    SIGINT and SIGTERM set a :class:`StopFlag`; old handlers restored
=========================  ==============================================================

A refusal by the OS (no privilege, not Linux) is described, not raised: the
loop runs without and says so. :func:`wait_until` is the loop's way to reach a
deadline (sleep, then spin), and :func:`check_spin` refuses a spin that the
kernel's RT throttling (:func:`rt_throttling`) would punish.
"""

from __future__ import annotations

import gc
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from .._checks import is_real
from ..errors import SettingsError
from .clock import SYSTEM_CLOCK, Clock

_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux


# ------------------------------------------------------------------ scheduling policy
@contextmanager
def fifo_scheduling(priority: int | None) -> Iterator[str]:
    """Run the body under SCHED_FIFO at ``priority`` when the OS permits; restore the old policy after.

    Processes started inside (the simulated rig) inherit the policy.

    Parameters
    ----------
    priority : int or None
        SCHED_FIFO priority, 1-99; None or 0 asks for nothing (ordinary scheduling).

    Yields
    ------
    str
        What was obtained: ``"SCHED_FIFO 50"``, ``"SCHED_OTHER"``, or
        ``"SCHED_OTHER (SCHED_FIFO 50 refused: ...)"``.
    """
    old = None
    description = "SCHED_OTHER"
    if priority:
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
            description = f"SCHED_FIFO {int(priority)}"
        except (AttributeError, OSError, ValueError) as exc:
            old = None
            description = f"SCHED_OTHER (SCHED_FIFO {priority} refused: {exc})"
    try:
        yield description
    finally:
        if old is not None:
            try:
                os.sched_setscheduler(0, old[0], old[1])
            except OSError:
                pass


def rt_throttling(path: str = "/proc/sys/kernel/sched_rt_runtime_us") -> float | None:
    """The share of each second a SCHED_FIFO task may run before the kernel throttles it, or None.

    Linux's default is 950000 us of every 1000000 us: a real-time task that
    never sleeps is stopped for the remaining 50 ms of each second. None when
    throttling is off (-1) or the setting cannot be read (not Linux).

    Parameters
    ----------
    path : str
        The runtime setting; its period is read from the same name with
        ``period`` for ``runtime``.

    Returns
    -------
    float or None
        ``sched_rt_runtime_us / sched_rt_period_us``, dimensionless.
    """
    try:
        with open(path) as f:
            runtime = int(f.read())
        with open(path.replace("runtime", "period")) as f:
            period = int(f.read())
    except (OSError, ValueError):
        return None
    return None if runtime < 0 or period <= 0 else runtime / period


def check_spin(spin_s: float, period_s: float, rt_priority: int | None) -> None:
    """Refuse a spin that cannot work: negative, or the whole period under a throttled SCHED_FIFO.

    Parameters
    ----------
    spin_s : float
        The spin before each deadline, s.
    period_s : float
        The sampling period, s.
    rt_priority : int or None
        The SCHED_FIFO priority the loop will ask for (None or 0: none).

    Raises
    ------
    SettingsError
        If ``spin_s`` is negative or not finite, or if ``spin_s >= period_s``
        with ``rt_priority`` set while :func:`rt_throttling` is on (the loop
        would be stopped for tens of ms every second).
    """
    if not (is_real(spin_s) and spin_s >= 0):
        raise SettingsError(f"spin must be a non-negative number of seconds, got {spin_s!r}", ("spin_s",))
    share = rt_throttling()
    if rt_priority and spin_s >= period_s and share is not None:
        raise SettingsError(
            f"a spin of {spin_s * 1e6:g} us fills the whole period of {period_s * 1e6:g} us: under SCHED_FIFO the "
            f"kernel's RT throttling would stop the loop for {(1 - share) * 1e3:.0f} ms of every second; "
            "spin under ordinary scheduling (rt_priority 0), or spin less than the period",
            ("spin_s", "period_s", "rt_priority"))


# ------------------------------------------------------------------ memory
def _libc():
    import ctypes
    import ctypes.util

    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


@contextmanager
def locked_memory(lock: bool) -> Iterator[str]:
    """Lock the process's memory (``mlockall(MCL_CURRENT | MCL_FUTURE)``) for the body when asked and permitted.

    Locked pages cannot be paged out, so a cycle never waits on a page fault
    to disk. Needs root or a large enough ``RLIMIT_MEMLOCK``; a refusal is
    described, not raised. What was locked is unlocked (``munlockall``) after.

    Parameters
    ----------
    lock : bool
        Whether to lock at all.

    Yields
    ------
    str
        ``""`` (not asked), ``"memory locked"``, or ``"memory not locked
        (mlockall refused: ...)"`` / ``"(mlockall unavailable: ...)"``.
    """
    locked = False
    description = ""
    if lock:
        try:
            import ctypes

            libc = _libc()
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
                description = f"memory not locked (mlockall refused: {os.strerror(ctypes.get_errno())})"
            else:
                locked, description = True, "memory locked"
        except (OSError, AttributeError) as exc:
            description = f"memory not locked (mlockall unavailable: {exc})"
    try:
        yield description
    finally:
        if locked:
            libc.munlockall()


# ------------------------------------------------------------------ the collector
@contextmanager
def collector_paused() -> Iterator[None]:
    """Collect once, then keep the garbage collector off for the body (no collector pauses in the loop).

    The collector is switched back on afterwards if it was on before.
    """
    was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


# ------------------------------------------------------------------ signals
class StopFlag:
    """A request to stop the loop at its next cycle, with the reason (set by a signal, or by :meth:`request`).

    Attributes
    ----------
    reason : str or None
        None until a stop is requested; then, e.g., ``"stopped by SIGTERM"``.
    signals : int
        How many of the caught signals arrived (the first stops; the others change nothing).
    """

    __slots__ = ("reason", "signals")

    def __init__(self) -> None:
        self.reason: str | None = None
        self.signals = 0

    def request(self, reason: str) -> None:
        """Ask the loop to stop at its next cycle (the first reason wins).

        Parameters
        ----------
        reason : str
            Why; it becomes the run's ``stop_reason``.
        """
        if self.reason is None:
            self.reason = reason

    def handle_signal(self, signum: int, frame=None) -> None:
        """A signal handler: request a stop ``"stopped by SIGNAME"``.

        Parameters
        ----------
        signum : int
            The signal's number.
        frame : frame or None
            The interrupted frame (unused; the signal module passes it).
        """
        self.signals += 1
        self.request(f"stopped by {signal.Signals(signum).name}")


@contextmanager
def stop_on_signals(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM), *,
                    ignore_after_a_signal: bool = False) -> Iterator[StopFlag]:
    """Turn ``signals`` into a :class:`StopFlag` for the body (Ctrl-C and SIGTERM stop the loop cleanly).

    Inside the body a signal only sets the flag, however many come (a user
    hammering Ctrl-C interrupts neither the loop nor its shutdown). The
    previous handlers are restored afterwards. Outside the main thread (where
    Python cannot install handlers) the flag is returned without handlers;
    :meth:`StopFlag.request` still works.

    Parameters
    ----------
    signals : tuple of int
        The signals to catch (default SIGINT and SIGTERM).
    ignore_after_a_signal : bool
        For a caller that exits after the body (a command): when a signal
        came, the signals are ignored afterwards instead of restored, so that
        the next Ctrl-C cannot interrupt the exit (a ``KeyboardInterrupt``
        in the interpreter's shutdown, a wrong exit status).

    Yields
    ------
    StopFlag
    """
    flag = StopFlag()
    old = {}
    try:
        if threading.current_thread() is threading.main_thread():
            for sig in signals:
                old[sig] = signal.signal(sig, flag.handle_signal)
        yield flag
    finally:
        keep_ignoring = ignore_after_a_signal and flag.signals > 0
        for sig, handler in old.items():
            signal.signal(sig, signal.SIG_IGN if keep_ignoring else handler)


# ------------------------------------------------------------------ waiting for a deadline
def wait_until(deadline_ns: int, spin_ns: int, clock: Clock = SYSTEM_CLOCK) -> int:
    """Sleep until ``spin_ns`` before ``deadline_ns``, then spin to it; return when it got there.

    The sleep gives the CPU away for most of the period; the spin absorbs the
    sleep's wake-up error. With ``spin_ns`` at least the time left, it never
    sleeps.

    Parameters
    ----------
    deadline_ns : int
        The deadline, ns on ``clock``.
    spin_ns : int
        How long before the deadline to stop sleeping and spin, ns.
    clock : Clock
        Where the time comes from (default :data:`~sipfbm.realtime.clock.SYSTEM_CLOCK`).

    Returns
    -------
    int
        The time it actually got there, ns on ``clock`` (late if the process
        was not running at the deadline).
    """
    now_ns = clock.now_ns
    now = now_ns()
    if deadline_ns - now > spin_ns:
        clock.sleep((deadline_ns - now - spin_ns) / 1e9)
    now = now_ns()
    while now < deadline_ns:
        now = now_ns()
    return now
