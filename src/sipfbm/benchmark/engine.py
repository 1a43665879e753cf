"""The engine: chunks of runs through one executor interface, locally in threads or on a Dask cluster.

An executor runs ``fn(*task)`` for each task and yields ``(task, result)`` as
the results come in (any order). :class:`LocalExecutor` uses threads (the
compiled loops release the GIL; each chunk runs with one numba thread, so
that chunks, not threads inside a chunk, share the cores);
:class:`DaskExecutor` submits the tasks to a ``distributed`` scheduler, given
by address or started on this machine. A chunk is a pure function of plain
data (:func:`sipfbm.benchmark.runs.run_chunk`), so both give the same numbers
bit for bit.

A scheduler's address is checked before anything connects
(:func:`check_scheduler_address`), and what listens there must answer as a Dask
scheduler within the timeout (:func:`probe_scheduler`): ``distributed`` itself
waits without bound for the handshake of a port where something else listens.
"""

from __future__ import annotations

import ipaddress
import os
import re
import shutil
import tempfile
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

from sipfbm.core.checks import setting
from sipfbm.core.errors import SettingsError
from sipfbm.core.extras import MissingExtraError, require

#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 5.0
#: The address forms of a Dask scheduler the engine connects to.
SCHEDULER_FORMS = "tcp://HOST:PORT or tls://HOST:PORT (a host name or IP address, IPv6 in brackets; a port in 1-65535)"
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,251}[A-Za-z0-9])?):([0-9]{1,5})")
#: At most this many local Dask worker processes (four per core, at least 8): more only queue for the cores.
MAX_LOCAL_WORKERS = max(8, 4 * (os.cpu_count() or 1))

_serial = threading.Lock()


@contextmanager
def threads(n: int):
    """numba's thread count set to ``n`` (at most its pool's size) in this thread for the block, then restored.

    Parameters
    ----------
    n : int
        Threads, >= 1.
    """
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(old)


@contextmanager
def parallel_guard():
    """Serialise numba's parallel kernels across threads where its threading layer is not thread-safe.

    The ``omp`` and ``tbb`` layers take concurrent launches from several threads; ``workqueue``
    aborts the process on one, so under it (or before any parallel kernel ran) launches wait their turn.
    """
    import numba

    try:
        safe = numba.threading_layer() in ("omp", "tbb")
    except ValueError:  # no parallel kernel has run yet: the layer is not chosen
        safe = False
    if safe:
        yield
    else:
        with _serial:
            yield


def single_threaded(fn: Callable, *args):
    """``fn(*args)`` with one numba thread (a Dask worker process is one core's worth of work).

    Parameters
    ----------
    fn : callable
    args : tuple
        Its arguments.
    """
    with threads(1), parallel_guard():
        return fn(*args)


def check_scheduler_address(address: str) -> str:
    """``address`` if it is ``tcp://HOST:PORT`` or ``tls://HOST:PORT`` (:data:`SCHEDULER_FORMS`).

    Parameters
    ----------
    address : str

    Returns
    -------
    str

    Raises
    ------
    SettingsError
        Naming ``scheduler``: another scheme (``http``, ``inproc``, ``ucx``, ``ws``), no host or port,
        a port outside 1-65535, a bracketed host that is not an IPv6 address.
    """
    match = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    ok = match is not None and 1 <= int(match[3]) <= 65535
    if ok and match[2].startswith("["):
        try:
            ipaddress.IPv6Address(match[2][1:-1])
        except ValueError:
            ok = False
    if not ok:
        text = repr(address)
        raise SettingsError(f"bad Dask scheduler address {text if len(text) <= 120 else text[:117] + '...'}: "
                            f"give {SCHEDULER_FORMS}", ("scheduler",))
    return address


def probe_scheduler(address: str, timeout: float) -> None:
    """Refuse ``address`` unless a Dask scheduler answers there within ``timeout`` s.

    Connects as ``distributed``'s client does (its TLS settings from the Dask configuration), reads
    the handshake and asks the peer who it is, all under one deadline, in a thread of its own (so that
    it also holds under a running event loop, and past a name lookup that does not return). A Dask
    ``Client`` waits without bound for the handshake of a port where something that is not Dask
    listens, and raises what its decoder raises on junk (a frame length of 3 EiB: ``MemoryError``).

    Parameters
    ----------
    address : str
        Checked by :func:`check_scheduler_address`.
    timeout : float
        s.

    Raises
    ------
    SettingsError
        Naming ``scheduler``: no answer within ``timeout`` (nothing listens, or something silent), an
        answer that is not Dask's or not a scheduler's (a worker), ``tls://`` without TLS settings.
    MissingExtraError
        dask.distributed is not installed (the message says ``pip install 'sipfbm[distributed]'``).
    """
    _require_distributed("probing a Dask scheduler")
    from distributed import Security

    args = Security().get_connection_args("client")
    if address.startswith("tls://") and args.get("ssl_context") is None:
        raise SettingsError(f"the Dask scheduler {address} speaks TLS: set the client's credentials in the Dask "
                            "configuration (distributed.comm.tls.ca-file, .client.cert, .client.key)",
                            ("scheduler",))
    outcome: dict = {}
    thread = threading.Thread(target=_probe, args=(address, timeout, args, outcome), name="sipfbm-dask-probe",
                              daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    exc = outcome.get("error")
    if thread.is_alive() or isinstance(exc, OSError):  # asyncio's TimeoutError is one
        why = "" if exc is None else f" ({type(exc).__name__}: {exc})" if str(exc) else f" ({type(exc).__name__})"
        raise SettingsError(f"the Dask scheduler {address} did not answer within {timeout:g} s{why}", ("scheduler",))
    if exc is not None:
        raise SettingsError(f"{address} did not answer as a Dask scheduler ({type(exc).__name__}: {exc})",
                            ("scheduler",))
    kind = outcome.get("type")
    if kind != "Scheduler":
        said = repr(kind)  # the peer's own words: cut
        raise SettingsError(f"{address} is not a Dask scheduler (it says it is a {said[:60]}); give the "
                            "scheduler's address", ("scheduler",))


def _require_distributed(purpose: str) -> None:
    """Raise :class:`~sipfbm.core.extras.MissingExtraError` for ``purpose`` if dask.distributed is not installed."""
    require("distributed", extra="distributed", purpose=purpose, dist="dask.distributed")


def _probe(address: str, timeout: float, args: dict, outcome: dict) -> None:
    """:func:`probe_scheduler`'s thread: ``outcome["type"]``, what the peer says it is, or ``outcome["error"]``."""
    import asyncio

    from distributed.comm import connect

    async def ask() -> None:
        comm = await connect(address, timeout=timeout, **args)
        try:
            await comm.write({"op": "identity", "reply": True})
            answer = await comm.read()
        finally:
            comm.abort()
        outcome["type"] = answer.get("type") if isinstance(answer, dict) else type(answer).__name__

    try:
        asyncio.run(asyncio.wait_for(ask(), timeout))
    except Exception as exc:  # anything a foreign peer's bytes make the decoder raise (MemoryError included)
        outcome["error"] = exc


class LocalExecutor:
    """Tasks in a pool of ``workers`` threads (default: the number of CPUs), each with one numba thread.

    Parameters
    ----------
    workers : int, optional
        Threads, >= 1.
    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
            raise SettingsError(f"workers must be a positive integer, got {workers!r}", ("workers",))
        self.workers = workers or os.cpu_count() or 1

    def __enter__(self) -> "LocalExecutor":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def run(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator[tuple[tuple, object]]:
        """``(task, fn(*task))`` for each task, as each finishes.

        Parameters
        ----------
        fn : callable
        tasks : iterable of tuple
            Arguments of each call.
        """
        def one(task):
            return single_threaded(fn, *task)

        tasks = list(tasks)
        if self.workers == 1 or len(tasks) <= 1:
            for task in tasks:
                yield task, one(task)
            return
        with ThreadPoolExecutor(self.workers) as pool:
            futures = {pool.submit(one, task): task for task in tasks}
            try:
                for fut in as_completed(futures):
                    yield futures[fut], fut.result()
            finally:
                for fut in futures:
                    fut.cancel()

    def __repr__(self) -> str:
        return f"LocalExecutor(workers={self.workers})"


def _remove_scratch(path: str, timeout_s: float = 10.0) -> None:
    """Remove the local cluster's scratch directory, again while its worker processes, still exiting, write in it."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        shutil.rmtree(path, ignore_errors=True)
        if not os.path.exists(path) or time.monotonic() > deadline:
            return
        time.sleep(0.05)


class DaskExecutor:
    """Tasks on a Dask ``distributed`` cluster: at ``scheduler`` (``tcp://HOST:PORT`` or ``tls://HOST:PORT``),
    or a local cluster of ``local_workers`` processes (one thread each), closed on exit.

    Entering it connects (a scheduler must answer as one within ``timeout``: :func:`probe_scheduler`);
    entering it again inside its ``with`` block does nothing, and the outermost exit closes it.

    The local cluster listens on 127.0.0.1 only, without a dashboard, and speaks TLS with
    credentials made for this cluster alone (:meth:`distributed.Security.temporary`, held in
    memory): another local user who finds its port cannot connect, so cannot run code as the
    user who started it. Its scratch files go to a private temporary directory, removed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (:func:`check_scheduler_address`).
    local_workers : int, optional
        Start a local cluster of this many worker processes instead.
    timeout : float
        Seconds to wait for the scheduler (or the local cluster) to answer, > 0.

    Raises
    ------
    SettingsError
        Neither or both of ``scheduler`` and ``local_workers``; an address of another form; on entering, a
        scheduler that does not answer as one within ``timeout``.
    MissingExtraError
        On entering, dask.distributed (or, for a local cluster, cryptography) not installed: the message says
        ``pip install 'sipfbm[distributed]'``.
    """

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None, *,
                 timeout: float = SCHEDULER_TIMEOUT) -> None:
        if (scheduler is None) == (local_workers is None):
            raise SettingsError("give a scheduler address or a number of local workers (one of them)",
                                ("scheduler", "local_workers"))
        if local_workers is not None and not (isinstance(local_workers, int)
                                              and 1 <= local_workers <= MAX_LOCAL_WORKERS):
            raise SettingsError(f"local_workers must be an integer in [1, {MAX_LOCAL_WORKERS}] (four per core), "
                                f"got {local_workers!r}", ("local_workers",))
        if scheduler is not None:
            check_scheduler_address(scheduler)
        self.scheduler, self.local_workers = scheduler, local_workers
        self.timeout = float(setting(timeout, "timeout", unit="s", positive=True))
        self._client = self._cluster = self._scratch = None
        self._depth = 0  # nested with blocks: the outermost connects and closes

    def __enter__(self) -> "DaskExecutor":
        """Connect (or start the local cluster); inside a ``with`` block of the same executor, nothing more."""
        if self._depth == 0:
            self._open()
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth = max(0, self._depth - 1)
        if self._depth == 0:
            self._close()

    def _open(self) -> None:
        _require_distributed("the Dask engine")  # a missing package, not a setting: MissingExtraError
        from distributed import Client, LocalCluster

        where = self.scheduler or "the local cluster"
        try:
            if self.scheduler is not None:
                probe_scheduler(self.scheduler, self.timeout)  # bounded: Client's own handshake is not
                self._client = Client(self.scheduler, timeout=self.timeout, set_as_default=False)
            else:
                self._cluster = self._local_cluster(LocalCluster)
                self._client = Client(self._cluster, timeout=self.timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            self._close()
            raise SettingsError(f"the Dask scheduler {where} did not answer within {self.timeout:g} s "
                                f"({type(exc).__name__})", ("scheduler",)) from None
        except (ValueError, TypeError, ImportError, KeyError, AssertionError) as exc:  # a scheduler that refuses us
            self._close()
            if isinstance(exc, (SettingsError, MissingExtraError)):  # ours: already says what is wrong
                raise
            raise SettingsError(f"cannot use {'the Dask scheduler ' + self.scheduler if self.scheduler else where}: "
                                f"{type(exc).__name__}: {exc}", ("scheduler",)) from None

    def _local_cluster(self, LocalCluster):  # noqa: N803 - the class, imported lazily by the caller
        """A cluster of :attr:`local_workers` on 127.0.0.1, TLS with temporary credentials, no dashboard.

        The scheduler and workers always open an HTTP server beside their TLS port; its routes
        (status pages, task and worker listings, metrics) are switched off, so it answers 404.
        """
        import dask
        from distributed import Security

        require("cryptography", extra="distributed", purpose="a local Dask cluster's TLS credentials")
        security = Security.temporary()
        self._scratch = tempfile.mkdtemp(prefix="sipfbm-dask-")  # 0700: the workers' spill and lock files
        no_pages = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
        with warnings.catch_warnings(), dask.config.set(no_pages):  # the workers take the config as they start
            warnings.simplefilter("ignore", UserWarning)  # "port 8787 in use": its HTTP server moves to a free port
            return LocalCluster(n_workers=self.local_workers, threads_per_worker=1, processes=True,
                                host="127.0.0.1", protocol="tls://", security=security, dashboard_address=None,
                                scheduler_port=0, local_directory=self._scratch)

    @property
    def address(self) -> str | None:
        """The scheduler's address (``tls://127.0.0.1:PORT`` for a local cluster); None outside ``with``."""
        return None if self._client is None else self._client.scheduler.address

    def _close(self) -> None:
        for obj in (self._client, self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # closing a half-open cluster must not hide the error that closed it
                    pass
        self._client = self._cluster = None
        if self._scratch is not None:
            _remove_scratch(self._scratch)
            self._scratch = None

    def run(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator[tuple[tuple, object]]:
        """``(task, fn(*task))`` for each task, as each finishes on the cluster.

        Parameters
        ----------
        fn : callable
            Importable by the workers (a module-level function of an installed package).
        tasks : iterable of tuple
        """
        from distributed import as_completed as dask_completed

        if self._client is None:
            raise SettingsError("use the DaskExecutor in a with block", ("executor",))
        futures = {}
        for task in tasks:
            fut = self._client.submit(single_threaded, fn, *task, pure=False)
            futures[fut.key] = (fut, task)
        try:
            for fut in dask_completed([f for f, _ in futures.values()], loop=self._client.loop):
                yield futures[fut.key][1], fut.result()
        finally:
            for fut, _ in futures.values():
                fut.cancel()

    def __repr__(self) -> str:
        where = self.scheduler or f"local x{self.local_workers}"
        return f"DaskExecutor({where})"


def run_plan(plan, executor, store=None, progress: Callable[[int], None] | None = None) -> dict:
    """Every chunk of ``plan``: those in ``store`` read back, the others run by ``executor`` (and stored).

    Parameters
    ----------
    plan : sipfbm.benchmark.plan.Plan
    executor : LocalExecutor or DaskExecutor
        Entered (``with``) by the caller.
    store : sipfbm.benchmark.store.ChunkStore, optional
        Where each chunk's records are written as it finishes, and read from on a resume.
    progress : callable, optional
        Called with the number of runs of each chunk done (read back or run).

    Returns
    -------
    dict
        ``{chunk key: records}`` for every chunk of the plan.
    """
    from sipfbm.benchmark.runs import run_chunk

    results, todo = {}, []
    for chunk in plan.chunks():
        rec = store.load(chunk) if store is not None else None
        if rec is None:
            todo.append(chunk)
        else:
            results[chunk.key] = rec
            if progress is not None:
                progress(chunk.hi - chunk.lo)
    data = plan.to_dict()
    by_key = {c.key: c for c in todo}
    tasks = [(data, (c.controller, c.criterion, c.lo, c.hi)) for c in todo]
    for (_, spec), rec in executor.run(run_chunk, tasks):
        chunk = by_key[f"c{spec[0]}-k{spec[1]}-{spec[2]:07d}"]
        if store is not None:
            store.save(chunk, rec)
        results[chunk.key] = rec
        if progress is not None:
            progress(chunk.hi - chunk.lo)
    return results
