"""The RTI NMPC for ``sipfbm benchmark`` on a shared machine: lateness judged on the thread's CPU time.

``sipfbm.optimal.nmpc.benchmark_factory`` judges a solve late on the wall clock, as a rig would; on a
machine shared with other jobs that counts the other jobs' time against the NMPC (a late solve falls back
to the LQR torque). This factory is the same controller with its solves timed on ``time.thread_time``:

    PYTHONPATH=benchmarks sipfbm benchmark nmpc_factory:cpu_clock --runs-per-criterion 160 --dask-local 2 -o DIR
"""

from __future__ import annotations

import time

from sipfbm.optimal.nmpc import NMPCController, NMPCOptions
from sipfbm.core.params import Parameters


def cpu_clock(params: Parameters, dt: float) -> NMPCController:
    """RTI, N = 30, 1 N m, margin 0.2, the period the multiple of ``dt`` nearest 10 ms; CPU-time lateness."""
    period = dt * max(1, round(0.01 / dt))
    return NMPCController(params, NMPCOptions(period=period), clock=time.thread_time)
