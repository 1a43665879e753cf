"""Timing of the 1 kHz loop against the simulated rig, with the controller and the log in the loop.

Run: .venv/bin/python benchmarks/bench_realtime.py [--runs 3] [--duration 10] [--rt-priority 50] [--lock-memory]
Prints one row per run (the machine is shared and noisy: look at the spread): the timing figures, and
the run's honest report (deadlines missed: skipped after overruns or lost to read timeouts; the
effective rate, commands sent per second of elapsed time).

Before the loop it measures the machine itself: a bare busy loop that reads
``perf_counter_ns`` as fast as it can and records every gap between two
reads. A gap there is time the process was not running at all (preempted by
the kernel, or the whole VM descheduled by the hypervisor); no user-space
runtime can start a cycle on time across it, so the largest gap is the floor
under the loop's worst lateness.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.scheduling import fifo_scheduling, locked_memory, wait_until
from sipfbm.realtime.sim import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor


def spin_gaps(duration_s: float) -> tuple[float, int, int]:
    """Busy-read the clock for ``duration_s``; return (largest gap in us, gaps > 100 us, gaps > 1 ms)."""
    clock = time.perf_counter_ns
    end = clock() + int(duration_s * 1e9)
    prev = clock()
    worst = 0
    over_100us = over_1ms = 0
    while prev < end:
        now = clock()
        gap = now - prev
        if gap > 100_000:
            over_100us += 1
            if gap > 1_000_000:
                over_1ms += 1
            if gap > worst:
                worst = gap
        prev = now
    return worst / 1e3, over_100us, over_1ms


def empty_loop(duration_s: float, spin_s: float = 3e-4) -> np.ndarray:
    """The loop's own timing method (``wait_until`` on absolute 1 ms deadlines) with no work; lateness, us."""
    period_ns = 1_000_000
    n = int(round(duration_s * 1e3))
    late = np.empty(n)
    t0 = time.perf_counter_ns()
    for k in range(n):
        deadline = t0 + k * period_ns
        late[k] = (wait_until(deadline, int(spin_s * 1e9)) - deadline) / 1e3
    return late


def baseline(args) -> None:
    """What the machine allows before any work: a bare busy loop, then the empty 1 kHz loop."""
    print(f"machine baseline, {args.duration:g} s each")
    print("  busy loop: the largest time between two clock reads (the process not running), SCHED_OTHER")
    print("  (a busy loop under SCHED_FIFO would measure the kernel's RT throttling instead:"
          " it takes away 50 ms of every second from a real-time task that never sleeps)")
    print(f"{'run':>3}  {'largest gap':>11}  {'gaps >100 us':>12}  {'gaps >1 ms':>10}")
    for i in range(args.runs):
        worst, n100, n1000 = spin_gaps(args.duration)
        print(f"{i:3d}  {worst:9.0f}us  {n100:12d}  {n1000:10d}")
    with fifo_scheduling(args.rt_priority) as policy, locked_memory(args.lock_memory) as memory:
        note = f", {memory}" if memory else ""
        print(f"  empty 1 kHz loop: sleep, then spin the last {args.spin_us:g} us to each deadline; no I/O, no work; "
              f"{policy}{note}")
        print(f"{'run':>3}  {'late p50':>8}  {'late p99':>8}  {'worst late':>10}  {'>1 ms late':>10}")
        for i in range(args.runs):
            late = empty_loop(args.duration, args.spin_us * 1e-6)
            print(f"{i:3d}  {np.percentile(late, 50):6.1f}us  {np.percentile(late, 99):6.1f}us  "
                  f"{late.max():8.0f}us  {int((late > 1000).sum()):10d}")
    print()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rt-priority", type=int, default=None, help="SCHED_FIFO priority (default: none)")
    ap.add_argument("--spin-us", type=float, default=300.0,
                    help="the loop sleeps until this long before each deadline, then spins (>= 1000: never sleeps)")
    ap.add_argument("--lock-memory", action="store_true", help="mlockall for the loop's runs")
    ap.add_argument("--no-baseline", action="store_true", help="skip the bare busy-loop measurement")
    args = ap.parse_args()
    if not args.no_baseline:
        baseline(args)
    z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
    # Generous watchdog so that a stall is measured, not turned into a stop.
    limits = Limits(read_timeout=0.1, max_late_periods=100)
    print(f"{'run':>3}  {'stop':>9}  {'cycles':>6}  {'period p50':>10}  {'p99 |err|':>9}  {'late p99':>8}  "
          f"{'worst late':>10}  {'>1 ms late':>10}  {'overruns':>8}  {'lost':>4}  {'missed':>6}  {'rate':>7}  "
          f"{'ctrl p99':>8}")
    targets = "targets: p99 period error <= 100 us, no cycle later than 1 ms"
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            log = LogWriter(Path(tmp) / f"run{i}.csv")
            rig = SimPlant(RigConfig(z0=z0, watchdog_s=limits.read_timeout))  # the rig as patient as the loop
            r = run_loop(rig, sipfbm.LQRController(sipfbm.PAPER_K), Supervisor(limits, params=sipfbm.Parameters()),
                         duration_s=args.duration, log=log, rt_priority=args.rt_priority,
                         lock_memory=args.lock_memory, spin_s=args.spin_us * 1e-6)
            s = r.summary()
            print(f"{i:3d}  {s['stop_reason'][:9]:>9}  {s['cycles']:6d}  {s['period_p50_us']:8.1f}us  "
                  f"{s['period_error_p99_us']:7.1f}us  {s['late_p99_us']:6.1f}us  {s['worst_late_us']:8.0f}us  "
                  f"{int((r.late_us > 1000).sum()):10d}  {s['overruns']:8d}  {s['packets_lost']:4d}  "
                  f"{s['deadlines_missed']:6d}  {s['effective_rate_hz']:5.0f}Hz  {s['compute_p99_us']:6.1f}us")
    print(f"scheduler: {r.scheduler}; {targets}")


if __name__ == "__main__":
    main()
