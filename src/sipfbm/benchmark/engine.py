"""The engine: chunks of runs through one executor interface, locally in threads or on a Dask cluster.

An executor runs ``fn(*task)`` for each task and yields ``(task, result)`` as
the results come in (any order). :class:`LocalExecutor` uses threads (the
compiled loops release the GIL; each chunk runs with one numba thread, so
that chunks, not threads inside a chunk, share the cores);
:class:`DaskExecutor` submits the tasks to a ``distributed`` scheduler, given
by address or started on this machine. A chunk is a pure function of plain
data (:func:`sipfbm.benchmark.runs.run_chunk`), so both give the same numbers
bit for bit.
"""

from __future__ import annotations

import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

from ..errors import SettingsError

#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 5.0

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


class DaskExecutor:
    """Tasks on a Dask ``distributed`` cluster: at ``scheduler`` (``tcp://HOST:PORT``), or a local cluster
    of ``local_workers`` processes (one thread each, listening on 127.0.0.1 only, no dashboard), closed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler.
    local_workers : int, optional
        Start a local cluster of this many worker processes instead.
    timeout : float
        Seconds to wait for the scheduler (or the local cluster) to answer.

    Raises
    ------
    SettingsError
        Neither or both of ``scheduler`` and ``local_workers``; Dask not installed (naming the extra);
        a scheduler that does not answer within ``timeout``.
    """

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None, *,
                 timeout: float = SCHEDULER_TIMEOUT) -> None:
        if (scheduler is None) == (local_workers is None):
            raise SettingsError("give a scheduler address or a number of local workers (one of them)",
                                ("scheduler", "local_workers"))
        if local_workers is not None and not (isinstance(local_workers, int) and local_workers >= 1):
            raise SettingsError(f"local_workers must be a positive integer, got {local_workers!r}",
                                ("local_workers",))
        self.scheduler, self.local_workers, self.timeout = scheduler, local_workers, float(timeout)
        self._client = self._cluster = None

    def __enter__(self) -> "DaskExecutor":
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise SettingsError("the Dask engine needs dask.distributed: pip install 'sipfbm[distributed]'",
                                ("scheduler",)) from None
        try:
            if self.scheduler is not None:
                self._client = Client(self.scheduler, timeout=self.timeout, set_as_default=False)
            else:
                with warnings.catch_warnings():  # "port 8787 in use": its metrics server moves to a free port
                    warnings.simplefilter("ignore", UserWarning)
                    self._cluster = LocalCluster(n_workers=self.local_workers, threads_per_worker=1, processes=True,
                                                 host="127.0.0.1", dashboard_address=None, scheduler_port=0)
                self._client = Client(self._cluster, timeout=self.timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            self.__exit__()
            where = self.scheduler or "the local cluster"
            raise SettingsError(f"the Dask scheduler {where} did not answer within {self.timeout:g} s "
                                f"({type(exc).__name__})", ("scheduler",)) from None
        except ValueError as exc:
            self.__exit__()
            raise SettingsError(f"bad Dask scheduler address {self.scheduler!r}: {exc}", ("scheduler",)) from None
        return self

    def __exit__(self, *exc) -> None:
        for obj in (self._client, self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # closing a half-open cluster must not hide the error that closed it
                    pass
        self._client = self._cluster = None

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
    from .runs import run_chunk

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
