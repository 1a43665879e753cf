"""A robustness benchmark of balancing controllers, region-of-attraction estimates, and the engine that runs them.

* :mod:`.criteria` -- what each criterion varies, over which grid;
* :mod:`sipfbm.scenario.controllers` -- the registry of built-in controllers and ``module:factory``;
* :mod:`.plan`, :mod:`.runs`, :mod:`.engine`, :mod:`.store` -- the plan, one chunk's runs,
  the executors (threads, Dask), the resume files; :mod:`.move` -- a planned move run by its TVLQR;
* :mod:`.score` -- success fractions and the leaderboard; :mod:`.roa` -- region of attraction;
* :mod:`.plots` -- figures.

Nothing heavy is imported here (numba kernels, Dask and matplotlib load on use).
"""

from __future__ import annotations

import time

from sipfbm.scenario.controllers import CONTROLLERS, ControllerError
from sipfbm.benchmark.criteria import CRITERIA, Criterion, Setting
from sipfbm.benchmark.plan import Plan
from sipfbm.benchmark.score import BenchmarkResult

__all__ = ["CONTROLLERS", "CRITERIA", "BenchmarkResult", "ControllerError", "Criterion", "Plan", "Setting",
           "run_benchmark"]


def run_benchmark(plan: Plan, executor=None, store=None, progress=None) -> BenchmarkResult:
    """Run (or, with a ``store``, finish) a benchmark and score it.

    Parameters
    ----------
    plan : Plan
    executor : LocalExecutor or DaskExecutor, optional
        Default: :class:`~sipfbm.benchmark.engine.LocalExecutor` on every CPU. Entered here (one the
        caller entered already stays as it is: the CLI connects before it draws its progress bar).
    store : ChunkStore, optional
        Chunk files (read back and written); its damaged chunks (:attr:`ChunkStore.damaged`) run again.
    progress : callable, optional
        Called with the number of runs finished.

    Returns
    -------
    BenchmarkResult

    Raises
    ------
    ControllerError
        A controller that cannot be built (checked before any run).
    """
    from sipfbm.benchmark.engine import LocalExecutor, run_plan
    from sipfbm.benchmark.move import controller_of
    from sipfbm.benchmark.score import assemble

    for spec in plan.controllers:
        controller_of(spec, plan.parameters(), plan.dt, plan.move)
    executor = executor or LocalExecutor()
    t0 = time.perf_counter()
    with executor:
        chunks = run_plan(plan, executor, store, progress)
    return assemble(plan, chunks, time.perf_counter() - t0, repr(executor))
