"""OS plumbing of the real-time loop: scheduling policy, memory locking, the collector, signals, waiting.

Each resource the loop takes from the OS for a run is a context manager that
gives it back on every way out, so that the runner can stack them in a
:class:`contextlib.ExitStack`:

=========================  ==============================================================
:func:`fifo_scheduling`    SCHED_FIFO at a priority when permitted; the old policy restored
:func:`locked_memory`      ``mlockall(MCL_CURRENT | MCL_FUTURE)`` when permitted; unlocked
:func:`collector_paused`   a full collection, then the garbage collector off; back on after
:func:`stop_on_signals`    SIGINT and SIGTERM set a :class:`StopFlag`; old handlers restored
:func:`abort_on_signals`   for a whole command: the first SIGINT or SIGTERM raises
                           ``KeyboardInterrupt``, the later ones are ignored
=========================  ==============================================================

A refusal by the OS (no privilege, not Linux) is described, not raised: the
loop runs without and says so. :func:`wait_until` is the loop's way to reach a
deadline (sleep, then spin), and :func:`check_spin` refuses a spin that the
kernel's RT throttling (:func:`rt_throttling`) would punish.
"""

from __future__ import annotations

import functools
import gc
import os
import signal
import sys
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager

from sipfbm.core.checks import is_real
from sipfbm.core.children import libc as _libc
from sipfbm.core.errors import SettingsError
from sipfbm.realtime.clock import SYSTEM_CLOCK, Clock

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
                    ignore_after_a_signal: bool = False, flag: StopFlag | None = None) -> Iterator[StopFlag]:
    """Turn ``signals`` into a :class:`StopFlag` for the body (Ctrl-C and SIGTERM stop the loop cleanly).

    Inside the body a signal only sets the flag, however many come (a user
    hammering Ctrl-C interrupts neither the loop nor its shutdown). The
    previous handlers are restored afterwards (those the body replaced are
    left as the body set them). Outside the main thread (where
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
    flag : StopFlag, optional
        The flag whose :meth:`~StopFlag.handle_signal` is installed (default a new one).

    Yields
    ------
    StopFlag
    """
    flag = StopFlag() if flag is None else flag
    old = {}
    try:
        if threading.current_thread() is threading.main_thread():
            for sig in signals:
                old[sig] = signal.signal(sig, flag.handle_signal)
        yield flag
    finally:
        keep_ignoring = ignore_after_a_signal and flag.signals > 0
        for sig, handler in old.items():
            if signal.getsignal(sig) != flag.handle_signal:  # replaced in the body (a command inside that
                continue  # ignores the signals after one came, as this one would): left as it is
            signal.signal(sig, signal.SIG_IGN if keep_ignoring else handler)


def _handling_an_interrupt() -> bool:
    """Whether the exception being handled here (in an ``except``, ``finally`` or ``__exit__``) is, or comes of,
    a ``KeyboardInterrupt`` (click's ``Abort`` raised from one, an error raised in a clean-up it started)."""
    exc, seen = sys.exc_info()[1], 0
    while exc is not None and seen < 16:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


class CommandInterrupted(KeyboardInterrupt):
    """The ``KeyboardInterrupt`` that :func:`abort_on_signals` raises for a signal (one that can be watched)."""


class _AbortFlag(StopFlag):
    """A :class:`StopFlag` whose first signal raises :class:`CommandInterrupted` (see :func:`abort_on_signals`).

    The interrupt is watched (a weak reference): if it is freed while the
    command runs, something swallowed it (CasADi, C code that clears Python's
    error, Python itself in a ``__del__``), and it is raised again a moment
    later (the signal again, sent to the main thread by a timer) where nothing else is
    interrupted (not while a ``KeyboardInterrupt`` is being handled, which is
    the clean-up it started).

    Attributes
    ----------
    first : int or None
        The first signal's number (None until one came).
    active : bool
        True while the command runs (a swallowed interrupt is raised again only then).
    """

    __slots__ = ("first", "active", "_owed", "_in_hook", "_watch")

    #: How soon a swallowed interrupt is raised again, s.
    RETRY_S = 0.005

    def __init__(self) -> None:
        super().__init__()
        self.first: int | None = None
        self.active = True  # False once the command is over: nothing is raised again then
        self._owed = False  # the interrupt was swallowed: the next call of the handler raises it again
        self._in_hook = False
        self._watch = None

    def handle_signal(self, signum: int, frame=None) -> None:
        """Count the signal; raise :class:`CommandInterrupted` for the first (or for one that was swallowed).

        Parameters
        ----------
        signum : int
            The signal's number.
        frame : frame or None
            The interrupted frame (unused).
        """
        super().handle_signal(signum, frame)
        if self.first is None:
            self.first = signum
        elif not self._owed:
            return  # a later signal: ignored
        elif _handling_an_interrupt():  # one is on its way already (this is its clean-up): enough
            self._owed = False
            return
        if self._in_hook:  # raised in the hook it would be lost again: once out of it
            self._owed = True
            self._retry()
            return
        self._owed = False
        raise self._watched()  # (not held in a local: the frame in its traceback would keep it alive)

    def _watched(self) -> CommandInterrupted:
        interrupt = CommandInterrupted()
        self._watch = weakref.ref(interrupt, self._swallowed)
        return interrupt

    def _swallowed(self, ref) -> None:
        """The interrupt was freed: caught and dropped, or delivered (then the command is over: nothing to do)."""
        if self.active:
            self._owed = True
            self._retry()

    def unraisable(self, info, previous) -> None:
        """A ``sys.unraisablehook`` that keeps our interrupt, raised in a ``__del__``, off the terminal.

        Python prints an exception raised in a finalizer ("Exception ignored
        in: <function ObjectRef.__del__ ...>") and goes on; ours is not printed
        (being freed, it is raised again: :meth:`_swallowed`).

        Parameters
        ----------
        info : UnraisableHookArgs
            What Python could not raise.
        previous : callable
            The hook in place before, for every other exception.
        """
        self._in_hook = True
        try:
            if not isinstance(info.exc_value, CommandInterrupted):
                previous(info)
        finally:
            self._in_hook = False

    def _retry(self) -> None:
        if not self.active or sys.is_finalizing():
            return
        # a signal again, to the main thread: it also wakes a blocking call there (interrupt_main would not)
        timer = threading.Timer(self.RETRY_S, signal.pthread_kill, (threading.main_thread().ident, self.first))
        timer.daemon = True
        try:
            timer.start()
        except RuntimeError:  # no new threads in the interpreter's shutdown: the process is ending anyway
            pass


@contextmanager
def abort_on_signals(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[StopFlag]:
    """For a whole command: the first of ``signals`` raises ``KeyboardInterrupt``; the later ones are ignored.

    Python's own SIGINT handler raises ``KeyboardInterrupt`` at every Ctrl-C:
    a second one interrupts the clean-up that the first started (a child being
    reaped, a thread pool being joined at exit: "Exception ignored in: <module
    'threading'>"), and SIGTERM kills the process without any clean-up at
    all. Inside this context the first signal (SIGTERM too) interrupts the
    body like a Ctrl-C, so that every ``finally`` and ``__exit__`` runs (the
    staged outputs removed, the children ended and reaped); the later ones
    only count, and stay ignored after the body when one came, so that the
    process's exit is not interrupted either. An interrupt that something
    swallows (CasADi, a ``__del__``, C code) is raised again at once, so that the first
    signal does stop the command. :func:`stop_on_signals` inside it (the
    real-time loop's) takes the signals over for its own body. Outside the main
    thread no handler is installed.

    Parameters
    ----------
    signals : tuple of int
        The signals (default SIGINT and SIGTERM).

    Yields
    ------
    StopFlag
        ``signals`` counts them; ``first`` is the first one's number (None when none came).
    """
    flag = _AbortFlag()
    previous = sys.unraisablehook
    sys.unraisablehook = functools.partial(flag.unraisable, previous=previous)
    try:
        with stop_on_signals(signals, ignore_after_a_signal=True, flag=flag):
            try:
                yield flag
            finally:
                flag.active = False
    finally:
        sys.unraisablehook = previous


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
