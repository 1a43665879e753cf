"""Where a slow controller should run beside the 1 kHz loop: a thread or a process (numbers, not a test).

Runs ``sipfbm run --plant sim --controller nmpc`` as the CLI does (the simulated
rig in its own process, SCHED_FIFO when permitted), with the NMPC hosted by
:class:`sipfbm.realtime.multirate.MultiRate` in a worker thread and in a worker
process, alternately, ``--repeats`` times each, and prints one table row per
run: the loop's timing (deadlines missed, overruns, worst start lateness) and
the slow controller's (updates, stale cycles, solve times). Baseline: the
paper's LQR in the cycle.

    python benchmarks/bench_multirate.py [--duration 3] [--repeats 2] [--rt-priority 50]

The machine's load matters: run it as the loop will run (the numbers in
docs/realtime.md were measured on a shared 2-core VM with other work running).
"""

from __future__ import annotations

import argparse
import os
import tempfile

from sipfbm.scenario import spec as sc
from sipfbm.realtime import multirate
from sipfbm.realtime.controlled import run_config
from sipfbm.realtime.runner import run_loop


def one_run(controller: str, worker: str, duration: float, rt_priority: int) -> dict:
    """One CLI-equivalent run; its summary."""
    multirate.DEFAULT_WORKER = worker
    with tempfile.TemporaryDirectory() as tmp:
        config = run_config(controller=controller, scenario=sc.load("paper-experiment"), plant="sim",
                            duration_s=duration, rt_priority=rt_priority, log_path=os.path.join(tmp, "r.csv"))
        plant, ctrl, sup = config.make_plant(), config.controller(), config.supervisor()
        result = run_loop(plant, ctrl, sup, duration_s=config.duration_s, period_s=config.period_s,
                          rt_priority=config.rt_priority or None, spin_s=config.spin_s)
    return result.summary()


def row(name: str, s: dict) -> str:
    slow = s.get("slow_controller") or {}
    fmt = (lambda v: "-" if v is None else f"{v:.1f}")
    return (f"| {name} | {s['stop_reason'][:40]} | {s['deadlines_missed']} | {s['overruns']} | "
            f"{s['worst_late_us'] / 1e3:.1f} | {slow.get('updates', '-')} | {slow.get('stale_cycles', '-')} | "
            f"{fmt(slow.get('solve_p50_ms'))} | {fmt(slow.get('solve_worst_ms'))} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--rt-priority", type=int, default=50)
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; {args.duration:g} s runs, "
          f"rt priority {args.rt_priority}")
    print("| host | stop | deadlines missed | overruns | worst late ms | updates | stale cycles | "
          "solve p50 ms | solve worst ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for _ in range(args.repeats):
        print(row("LQR in the cycle", one_run("paper", "thread", args.duration, args.rt_priority)), flush=True)
        for worker in ("thread", "process"):
            print(row(f"NMPC, {worker}", one_run("nmpc", worker, args.duration, args.rt_priority)), flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
