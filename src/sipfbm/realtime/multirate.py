"""Slow controllers on the fast loop: a worker beside the cycle, a fast law in it.

A controller whose own update period is longer than the loop's (an NMPC that
re-solves every 10 ms and takes milliseconds to do it) cannot run inside a
1 ms cycle. :class:`MultiRate` hosts it instead:

* every slow period, the cycle hands the latest measured state ``y_k`` (and its
  time ``t_k``) to a worker, which calls the slow controller on it: a forked
  child process by default (:data:`DEFAULT_WORKER`; a thread shares the
  interpreter lock with the loop, and the controller's C code holds it for
  milliseconds: ``benchmarks/bench_multirate.py``);
* the worker publishes the command ``u*`` it computed, stamped with ``t_k`` and
  ``y_k``, through a :class:`SeqlockBuffer` (a double buffer with per-slot
  sequence numbers: the writer never waits, the reader never waits and never
  sees a half-written update);
* every cycle applies the fast law

  .. math::

      \\tau = \\mathrm{clip}\\left(u^* - K (y - \\hat y)\\right), \\qquad
      \\hat y = z_{eq} + A_d^j (y_k - z_{eq}) + \\sum_{i<j} A_d^i B_d u^*,

  where ``j`` is the number of loop periods since ``t_k`` and ``K``, ``A_d``,
  ``B_d`` the discrete LQR design of the rig at the loop's period
  (:func:`sipfbm.control.lqr.dlqr`): ``y_hat`` is where the linear model says
  ``u*`` takes the rig from ``y_k``, and the LQR term corrects the deviation
  from it at the loop's rate;
* an update older than :attr:`MultiRate.stale_s` (default three slow periods),
  a solve that raised or returned no finite (2,) torque, and the cycles before
  the first update apply the plain LQR law ``clip(-K (y - z_eq))`` instead, and
  are counted (:meth:`MultiRate.summary`).

The cycle hands a state over at the first reading of each slow period
(``floor(t / period)``), with the reading's own time ``t``: a controller that
re-solves at its period's start, as the NMPC does, solves at every handover.

Ages are measured on the readings' time (the ``t`` the loop passes), so the
fast law's logic runs the same on a fake clock. Only the solve times are read
from the machine's clock (``timer``).

Which controllers are slow: :func:`slow_period` -- one with a ``control_period``
attribute, or an ``options.period`` (as :class:`sipfbm.optimal.nmpc.NMPCController`
has), longer than the loop's period.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError

__all__ = ["SeqlockBuffer", "MultiRate", "slow_period", "switch_interval", "STALE_PERIODS", "SWITCH_INTERVAL_S",
           "DEFAULT_WORKER"]

#: An update older than this many slow periods is stale: the cycle falls back to the plain LQR law.
STALE_PERIODS = 3.0
#: The interpreter's thread switch interval while a worker runs beside the loop, s (Python's default is 5 ms:
#: a loop waking while the worker runs Python code could wait that long for the interpreter).
SWITCH_INTERVAL_S = 2e-4
#: Longest staleness bound accepted, s (the fast law keeps a prediction for every loop period up to it).
MAX_STALE_S = 1.0
#: Attempts a reader makes for a consistent copy before it keeps what it had (the writer was busy each time).
READ_ATTEMPTS = 4
#: Where :func:`sipfbm.realtime.runner.run_loop` runs a slow controller it finds (see :class:`MultiRate`'s ``worker``).
DEFAULT_WORKER = "process"
#: The worker's nice value when the loop runs under SCHED_FIFO (ordinary scheduling, ahead of nice-0 work).
WORKER_NICE = -10
#: Longest wait for a new worker process to make its first call, s (the run starts anyway after it).
WARM_TIMEOUT_S = 30.0
#: Longest wait for the worker to finish its solve when the run ends, s.
JOIN_TIMEOUT_S = 5.0


def _declared_period(controller) -> float | None:
    """A controller's own update period, s: its ``control_period``, else its ``options.period``, else None."""
    period = getattr(controller, "control_period", None)
    if period is None:
        period = getattr(getattr(controller, "options", None), "period", None)
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        return None
    return float(period) if math.isfinite(period) and period > 0 else None


def slow_period(controller, loop_period_s: float) -> float | None:
    """The update period of a controller too slow for the cycle, s; None for one that runs in it.

    Parameters
    ----------
    controller : object
        ``controller(t, y) -> tau``, with a ``control_period`` (s) or an
        ``options.period`` (s) when it updates less often than every sample.
    loop_period_s : float
        The loop's sampling period, s.

    Returns
    -------
    float or None
        The controller's period when it is longer than ``loop_period_s`` (by more than 1e-9 s), else None.
    """
    period = _declared_period(controller)
    return period if period is not None and period > loop_period_s + 1e-9 else None


@contextmanager
def switch_interval(seconds: float = SWITCH_INTERVAL_S) -> Iterator[str]:
    """Set the interpreter's thread switch interval for the block (restored after); yields a description.

    Parameters
    ----------
    seconds : float
        The interval, s.
    """
    previous = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield f"switch interval {seconds * 1e6:g} us"
    finally:
        sys.setswitchinterval(previous)


class SeqlockBuffer:
    """A single-writer, single-reader handoff of a fixed-width float record: neither side ever waits.

    Two slots, each with a sequence counter (odd while its slot is written),
    and the index of the latest complete slot. The writer fills the slot the
    readers are not pointed at, then points them at it; a reader copies the
    latest slot and keeps the copy only if that slot's counter was even and
    unchanged across the copy. Works on any float64 storage (a NumPy array of
    this process, or one over shared memory for a worker process).

    Parameters
    ----------
    width : int
        Floats per record.
    storage : numpy.ndarray, optional
        Float64 array of at least :meth:`size` ``(width)`` elements to hold the
        buffer (zeroed here); default a new one.
    """

    def __init__(self, width: int, storage: np.ndarray | None = None) -> None:
        if not (isinstance(width, int) and width > 0):
            raise SettingsError(f"width must be a positive integer, got {width!r}", ("width",))
        n = self.size(width)
        if storage is None:
            storage = np.zeros(n)
        elif storage.dtype != np.float64 or storage.size < n:
            raise SettingsError(f"storage must be a float64 array of at least {n} elements", ("storage",))
        self.width = width
        self._raw = storage.reshape(-1)[:n]
        self._raw[:] = 0.0
        self.storage = storage
        self._latest = self._raw[:1]  # -1 + index: 0 = nothing published yet, 1 = slot 0, 2 = slot 1
        self._slots = self._raw[1:].reshape(2, width + 1)  # column 0: the slot's counter
        self._scratch = np.empty(width)
        self.retries = 0

    def clear(self) -> None:
        """Forget every record (no reader or writer may be using the buffer)."""
        self._raw[:] = 0.0

    @staticmethod
    def size(width: int) -> int:
        """Float64 elements the buffer of ``width`` needs.

        Parameters
        ----------
        width : int
            Floats in one record.

        Returns
        -------
        int
        """
        return 1 + 2 * (width + 1)

    def _store(self, row: np.ndarray, values: np.ndarray) -> None:
        """Copy ``values`` into a slot's record (one step; a test may split it to interleave a reader)."""
        row[1:] = values

    def _load(self, row: np.ndarray, out: np.ndarray) -> None:
        """Copy a slot's record into ``out`` (one step; a test may split it to interleave a writer)."""
        out[:] = row[1:]

    def write(self, values) -> None:
        """Publish a record (writer side; one writer only).

        Parameters
        ----------
        values : array_like, shape (width,)
        """
        index = 1 if int(self._latest[0]) == 1 else 0  # the slot the readers are not pointed at
        row = self._slots[index]
        row[0] += 1.0  # odd: being written
        self._store(row, values)
        row[0] += 1.0  # even: complete
        self._latest[0] = index + 1.0

    def read(self, out: np.ndarray) -> bool:
        """Copy the latest complete record into ``out`` (reader side; never waits).

        Parameters
        ----------
        out : numpy.ndarray, shape (width,)
            Overwritten only on success.

        Returns
        -------
        bool
            False when nothing was published yet, or no consistent copy was
            had in :data:`READ_ATTEMPTS` attempts (``out`` is then unchanged).
        """
        scratch = self._scratch
        for _ in range(READ_ATTEMPTS):
            latest = int(self._latest[0])
            if latest == 0:
                return False
            row = self._slots[latest - 1]
            before = row[0]
            if before % 2.0 == 0.0:
                self._load(row, scratch)
                if row[0] == before:
                    out[:] = scratch
                    return True
            self.retries += 1
        return False


#: The request record (loop to worker): tick, t_k (s), y_k (8).
_REQ_WIDTH = 2 + S.N_STATE
#: The result record (worker to loop): tick, t_k (s), status (1 solved, -1 failed), solve time (s), y_k (8), u* (2).
_RES_WIDTH = 4 + S.N_STATE + S.N_INPUT
_Y, _U = slice(4, 4 + S.N_STATE), slice(4 + S.N_STATE, 4 + S.N_STATE + S.N_INPUT)


def _prediction(Ad: np.ndarray, Bd: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``Ad^j`` (steps + 1, 8, 8) and ``sum_{i<j} Ad^i Bd`` (steps + 1, 8, 2) for j = 0..steps."""
    n, m = Bd.shape
    Phi, Gamma = np.empty((steps + 1, n, n)), np.empty((steps + 1, n, m))
    Phi[0], Gamma[0] = np.eye(n), np.zeros((n, m))
    for j in range(steps):
        Phi[j + 1] = Ad @ Phi[j]
        Gamma[j + 1] = Ad @ Gamma[j] + Bd
    return Phi, Gamma


def _below_the_loop() -> None:
    """Run the calling thread (or process) under ordinary scheduling at nice :data:`WORKER_NICE` if the loop
    that started it has SCHED_FIFO.

    A worker started by a loop under SCHED_FIFO inherits its policy. It must not keep it: the loop and the
    rig would still preempt it, but a solve of several ms in each 10 ms counts against the kernel's real-time
    budget (:func:`~sipfbm.realtime.scheduling.rt_throttling`: 95 % of each second per core, shared by the
    loop, the rig and the worker), and a throttled core stops the loop for tens of ms. Under ordinary
    scheduling at a raised priority the worker still wins the core from the machine's other work, and the
    loop and the rig preempt it. Not permitted: the worker keeps ordinary scheduling at nice 0.
    """
    import os

    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:
            return
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, 0, WORKER_NICE)  # on Linux: the calling thread
    except (AttributeError, OSError):  # no such calls here, or not permitted
        pass


class _ThreadWorker:
    """Runs ``serve()`` in a daemon thread each time it is woken, until stopped."""

    kind = "thread"

    def __init__(self, serve: Callable[[], None]) -> None:
        self._serve = serve
        self._wake = threading.Event()
        self._stopping = False
        self._thread = threading.Thread(target=self._main, name="sipfbm-slow-controller", daemon=True)

    def _main(self) -> None:
        _below_the_loop()
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stopping:
                return
            self._serve()

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def stop(self, timeout_s: float) -> bool:
        """Ask the thread to end after its solve and wait for it; False if it was still running after ``timeout_s``."""
        self._stopping = True
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()


class _InlineWorker:
    """Serves each request at once, in the caller's thread: deterministic, for tests (the cycle then pays the solve)."""

    kind = "inline"

    def __init__(self, serve: Callable[[], None]) -> None:
        self._serve = serve

    def start(self) -> None:
        pass

    def wake(self) -> None:
        self._serve()

    def stop(self, timeout_s: float) -> bool:
        return True


def _shared_storage(n: int, shared: bool) -> np.ndarray:
    """``n`` zeroed float64s: in memory a forked child shares (an anonymous shared mapping) if ``shared``."""
    if not shared:
        return np.zeros(n)
    import mmap

    return np.frombuffer(mmap.mmap(-1, 8 * n), dtype=np.float64, count=n)


class _ProcessWorker:
    """Runs ``serve()`` in a forked child process each time it is woken (a byte on a pipe), until stopped.

    The child inherits the controller (no pickling) and the shared buffers.
    Before the run it calls ``warm()`` (the controller's first call in the
    child, which copies the pages it touches, and its reset), and :meth:`start`
    waits for that, at most :data:`WARM_TIMEOUT_S`; at the end it sends back
    what ``report()`` returns (its counts, the controller's statistics) and
    leaves with :func:`os._exit` (no handler of the parent's, e.g. the rig's
    clean-up, runs in it).
    """

    kind = "process"

    def __init__(self, serve: Callable[[], None], report: Callable[[], dict], warm: Callable[[], None]) -> None:
        self._serve, self._report, self._warm = serve, report, warm
        self._proc = self._conn = None
        self._wake_w: int | None = None
        self.returned: dict | None = None

    def start(self) -> None:
        import multiprocessing
        import os

        ctx = multiprocessing.get_context("fork")
        wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=self._main, args=(wake_r, child_conn), name="sipfbm-slow-controller",
                                 daemon=True)
        self._proc.start()
        os.close(wake_r)
        child_conn.close()
        if self._conn.poll(WARM_TIMEOUT_S):  # "warm", or the end of a child that died: the run goes on (on LQR)
            self._receive()

    def _receive(self):
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            return None

    def _main(self, wake_r: int, conn) -> None:  # pragma: no cover - runs in the child
        import os
        import signal

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)  # the parent stops the child
        _below_the_loop()
        os.close(self._wake_w)
        code = 0
        try:
            self._warm()
            conn.send("warm")
            while True:
                data = os.read(wake_r, 64)
                if not data or b"q" in data:
                    break
                self._serve()
            conn.send(self._report())
        except BaseException:  # noqa: BLE001 - nothing of the parent's may run here
            code = 1
        os._exit(code)

    def wake(self) -> None:
        import os

        try:
            os.write(self._wake_w, b"w")
        except OSError:  # wake-ups enough pending, or the child is gone: the loop runs on, on LQR once stale
            pass

    def stop(self, timeout_s: float) -> bool:
        import os

        if self._proc is None:
            return True
        try:
            os.write(self._wake_w, b"q")
        except OSError:
            pass
        while self.returned is None and self._conn.poll(timeout_s):
            message = self._receive()
            if message is None:
                break
            self.returned = message if isinstance(message, dict) else None  # "warm" if start() did not wait
        self._proc.join(1.0)
        clean = self.returned is not None and not self._proc.is_alive()
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(1.0)
        os.close(self._wake_w)
        self._conn.close()
        return clean


WORKERS = {"thread": _ThreadWorker, "process": _ProcessWorker, "inline": _InlineWorker}


class MultiRate:
    """A slow controller run beside the loop, and the fast law the loop runs every cycle.

    Use it as the loop's controller: ``tau = host(t, y)`` every cycle.
    :func:`sipfbm.realtime.runner.run_loop` makes one for a controller that
    :func:`slow_period` finds slow; pass one yourself to choose its settings.

    Parameters
    ----------
    controller : object
        The slow controller: ``controller(t, y) -> tau`` (t in s, y (8,), tau
        (2,) N m), called in the worker with each handed state; ``reset()`` if any.
    params : Parameters
        The rig, for the LQR design of the fast law.
    loop_period_s : float
        The loop's sampling period, s.
    period_s : float, optional
        How often a state is handed to the worker, s; default the
        controller's :func:`slow_period` (which must then exist).
    tau_limit : float
        The fast law's torque limit, N m (each joint).
    stale_s : float, optional
        An update older than this (on the readings' time) is not used, s, in
        (0, :data:`MAX_STALE_S`]; default :data:`STALE_PERIODS` x ``period_s``.
    z_eq : array_like, shape (8,), optional
        The set point of the LQR law; default the controller's ``z_ref`` if
        it has one, else the paper's equilibrium.
    worker : {"thread", "process", "inline"}
        ``"thread"``: a worker thread (shares the interpreter lock with the
        loop); ``"process"``: a forked child process (Linux; the controller is
        inherited, its counts and ``stats`` sent back at the end);
        ``"inline"``: each solve at once in the cycle that hands the state
        over (deterministic; for tests).
    timer : callable
        ``timer() -> s``, the clock solves are timed with (default :func:`time.perf_counter`).

    Attributes
    ----------
    K : numpy.ndarray, shape (2, 8)
        The discrete LQR gain at ``loop_period_s``.
    design : LQRDesign
        The design it came from (``A``, ``B``: the ZOH model at ``loop_period_s``).
    """

    def __init__(self, controller, params, loop_period_s: float, *, period_s: float | None = None,
                 tau_limit: float = math.inf, stale_s: float | None = None, z_eq=None, worker: str = "thread",
                 timer: Callable[[], float] = time.perf_counter) -> None:
        from sipfbm.control.controllers import LQRController
        from sipfbm.control.lqr import dlqr
        from sipfbm.model.dynamics import SIPFBM

        period_s = slow_period(controller, loop_period_s) if period_s is None else float(period_s)
        if period_s is None or not period_s > 0:
            raise SettingsError(f"{controller!r} declares no update period longer than the loop's "
                                f"({loop_period_s:g} s): give period_s", ("period_s",))
        if worker not in WORKERS:
            raise SettingsError(f"worker must be one of {', '.join(WORKERS)}, got {worker!r}", ("worker",))
        self.controller, self.loop_period_s, self.period_s = controller, float(loop_period_s), period_s
        self.stale_s = STALE_PERIODS * period_s if stale_s is None else float(stale_s)
        if not 0.0 < self.stale_s <= MAX_STALE_S:  # also a NaN
            raise SettingsError(f"stale_s must be in (0, {MAX_STALE_S:g}] s, got {stale_s!r}", ("stale_s",))
        self.tau_limit, self.timer = float(tau_limit), timer
        z_ref = getattr(controller, "z_ref", None) if z_eq is None else z_eq
        self.z_eq = (np.array(z_ref, dtype=float) if z_ref is not None and np.shape(z_ref) == (S.N_STATE,)
                     else S.PAPER_EQUILIBRIUM.copy())
        self.design = dlqr(*SIPFBM(params).linearize(self.z_eq), self.loop_period_s, z_eq=self.z_eq)
        self.K = self.design.K
        #: The loop-rate LQR law: the correction around an update, and the fallback without one.
        self.lqr = LQRController(self.K, z_eq=self.z_eq)
        self._steps = int(math.ceil(self.stale_s / self.loop_period_s)) + 1
        self._Phi, self._Gamma = _prediction(self.design.A, self.design.B, self._steps)
        self._shared = _shared_storage(SeqlockBuffer.size(_REQ_WIDTH) + SeqlockBuffer.size(_RES_WIDTH),
                                       worker == "process")
        cut = SeqlockBuffer.size(_REQ_WIDTH)
        self._requests = SeqlockBuffer(_REQ_WIDTH, self._shared[:cut])
        self._results = SeqlockBuffer(_RES_WIDTH, self._shared[cut:])
        self._req, self._res = np.zeros(_REQ_WIDTH), np.zeros(_RES_WIDTH)  # the loop's side
        self._wreq, self._wres = np.zeros(_REQ_WIDTH), np.zeros(_RES_WIDTH)  # the worker's side
        self._worker_kind = worker
        self._worker = (_ProcessWorker(self._serve, self._report, self._warm) if worker == "process"
                        else WORKERS[worker](self._serve))
        self._clear()

    def _clear(self) -> None:
        """Zero the counters and forget every update (both sides)."""
        self._tick = -1
        self._served = -1.0
        self._seen = -1.0
        self._requests.clear()
        self._results.clear()
        self._res[:] = 0.0
        self.requests = self.applied_cycles = self.fallback_cycles = self.stale_cycles = self.updates_used = 0
        self.max_age_s = 0.0
        self.updates = self.failures = 0
        self.last_failure: str | None = None
        self.solve_s: list[float] = []
        self.stopped_cleanly: bool | None = None

    def reset(self) -> None:
        """Reset the slow controller (its ``reset()``, if any) and forget every update and count."""
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self._clear()

    # ------------------------------------------------------------ the worker's side
    def _serve(self) -> None:
        """Solve for the latest handed state (if new) and publish the command, stamped (the worker's side)."""
        if not self._requests.read(self._wreq) or self._wreq[0] == self._served:
            return
        self._served = float(self._wreq[0])
        t_k, y_k = float(self._wreq[1]), self._wreq[2:].copy()
        start = self.timer()
        try:
            u = np.asarray(self.controller(t_k, y_k.copy()), dtype=float)
            failure = None if u.shape == (S.N_INPUT,) and np.isfinite(u).all() else f"returned {u.tolist()!r}"
        except Exception as exc:  # noqa: BLE001 - a failed solve is counted; the loop falls back to LQR
            u, failure = np.zeros(S.N_INPUT), f"{type(exc).__name__}: {exc}"
        elapsed = self.timer() - start
        self.solve_s.append(elapsed)
        res = self._wres
        res[:4] = self._served, t_k, -1.0 if failure else 1.0, elapsed
        res[_Y] = y_k
        res[_U] = 0.0 if failure else u
        if failure:
            self.failures += 1
            self.last_failure = f"t = {t_k:.3f} s: {failure}"
        else:
            self.updates += 1
        self._results.write(res)

    @contextmanager
    def running(self) -> Iterator[str]:
        """Run the worker for the block (a thread started now, stopped and joined on the way out).

        Yields
        ------
        str
            What hosts the slow controller, e.g. ``"slow controller worker: thread (switch interval 200 us)"``.
        """
        with switch_interval() if self._worker_kind == "thread" else _nothing() as note:
            self._worker.start()
            try:
                yield f"slow controller worker: {self._worker_kind}" + (f" ({note})" if note else "")
            finally:
                self.stopped_cleanly = self._worker.stop(JOIN_TIMEOUT_S)
                self._merge(getattr(self._worker, "returned", None))

    def _warm(self) -> None:
        """Call the slow controller once at ``z_eq`` and reset it (in a new worker process, before the run)."""
        try:
            self.controller(0.0, self.z_eq.copy())
        except Exception:  # noqa: BLE001 - a controller that fails is counted in the run
            pass
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def _report(self) -> dict:
        """The worker's counts and the controller's ``stats`` (if any), to send back from a child process."""
        return {"updates": self.updates, "failures": self.failures, "last_failure": self.last_failure,
                "solve_s": list(self.solve_s), "stats": getattr(self.controller, "stats", None)}

    def _merge(self, returned: dict | None) -> None:
        """Take a child process's counts (and the controller's ``stats``) as this side's."""
        if returned is None:
            return
        self.updates, self.failures = returned["updates"], returned["failures"]
        self.last_failure, self.solve_s = returned["last_failure"], returned["solve_s"]
        if returned["stats"] is not None:
            self.controller.stats = returned["stats"]

    # ------------------------------------------------------------ the loop's side
    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """The cycle's torque: hand ``y`` to the worker at each slow period's start, then the fast law, N m, (2,).

        Parameters
        ----------
        t : float
            The reading's time, s.
        y : numpy.ndarray, shape (8,)
            The measured state.
        """
        tick = math.floor(t / self.period_s + 1e-9)
        if tick > self._tick:
            self._tick = tick
            self._req[0], self._req[1], self._req[2:] = tick, t, y
            self._requests.write(self._req)
            self.requests += 1
            self._worker.wake()
        return self.law(t, y)

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """The fast law at ``t`` (s) for ``y`` (8,): the latest fresh update corrected by LQR, else plain LQR, N m.

        Counts the cycle as applied (an update used), stale (the newest update
        older than :attr:`stale_s`) or a fallback (stale, failed or no update yet).

        Parameters
        ----------
        t : float
            Time of the reading, s.
        y : numpy.ndarray, shape (8,)
            Measured state, checked by the base's ``__call__``.
        """
        self._results.read(self._res)  # the newest complete update; the previous one if none could be had
        res = self._res
        age = t - res[1]
        if res[2] == 1.0 and age <= self.stale_s:
            if res[0] != self._seen:
                self._seen = res[0]
                self.updates_used += 1
            self.applied_cycles += 1
            self.max_age_s = max(self.max_age_s, float(age))
            j = min(max(int(round(age / self.loop_period_s)), 0), self._steps)
            u = res[_U]
            y_hat = self._Phi[j] @ (res[_Y] - self.z_eq) + self._Gamma[j] @ u  # deviation from z_eq
            tau = u + self.lqr.law(t, y - y_hat)
        else:
            if res[2] == 1.0:
                self.stale_cycles += 1
            self.fallback_cycles += 1
            tau = self.lqr.law(t, y)
        return np.clip(tau, -self.tau_limit, self.tau_limit)

    def summary(self) -> dict:
        """What the slow controller did: counts, solve times (ms) and ages (ms), JSON-ready.

        Returns
        -------
        dict
            ``worker``, ``period_s``, ``stale_s``, ``requests`` (states handed
            over), ``updates`` (solves published), ``failures`` (solves that
            raised or gave no finite (2,) torque) and ``last_failure``,
            ``updates_used``, ``applied_cycles``, ``stale_cycles`` (an update
            too old: the LQR law ran), ``fallback_cycles`` (every cycle on the
            LQR law: stale, failed, or before the first update),
            ``solve_p50_ms``, ``solve_worst_ms``, ``max_age_ms`` (oldest update
            used), ``worker_stopped`` (False: a solve still ran
            :data:`JOIN_TIMEOUT_S` after the run).
        """
        solves = 1e3 * np.asarray(self.solve_s[:], dtype=float)
        return {"worker": self._worker_kind, "period_s": self.period_s, "stale_s": self.stale_s,
                "requests": self.requests, "updates": self.updates, "failures": self.failures,
                "last_failure": self.last_failure, "updates_used": self.updates_used,
                "applied_cycles": self.applied_cycles, "stale_cycles": self.stale_cycles,
                "fallback_cycles": self.fallback_cycles,
                "solve_p50_ms": float(np.percentile(solves, 50)) if solves.size else None,
                "solve_worst_ms": float(solves.max()) if solves.size else None,
                "max_age_ms": float(1e3 * self.max_age_s), "worker_stopped": self.stopped_cleanly}

    def __repr__(self) -> str:
        return f"MultiRate({self.controller!r}, every {self.period_s:g} s in a {self._worker_kind})"


@contextmanager
def _nothing() -> Iterator[str]:
    yield ""
