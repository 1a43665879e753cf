"""Speed of the robustness benchmark (``sipfbm benchmark``): the default benchmark of the LQR family locally,
through a 2-worker local Dask cluster (its overhead), and its scaling with 1 and 2 workers.

The default benchmark is ``lqr`` and ``dlqr`` on all eight criteria, 640 runs per criterion, 5 s per run at
1 kHz: 10,240 runs, 51.2 M plant steps. Every configuration computes the same records (checked here); the
table gives wall times of warm runs (and, for the local ones, the CPU time of this process: on a
machine shared with other work, wall time measures the machine's load as much as the code) (numba's kernels compiled and cached before; the first, compiling run is
shown on its own line). The outside baseline is MuJoCo's ``mj_step`` on the exported rig at 1 ms, one thread,
timed in this run and scaled to the same 51.2 M steps (no controller, sensor or event logic in it).

Run: ``.venv/bin/python benchmarks/bench_robustness.py [--runs-per-criterion N]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sipfbm.benchmark import Plan, run_benchmark
from sipfbm.benchmark.engine import DaskExecutor, LocalExecutor


_CPU = {}


def _timed(plan, executor):
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_benchmark(plan, executor)
    wall = time.perf_counter() - t0
    _CPU[id(result)] = time.process_time() - c0  # this process only (a Dask worker's CPU is not in it)
    return wall, result


def _same(a, b) -> bool:
    return all(np.array_equal(a.records[k][n], b.records[k][n]) for k in a.records for n in a.records[k])


def mujoco_seconds(steps: int, sample: int = 20_000) -> float | None:
    """Seconds MuJoCo's mj_step takes for ``steps`` steps of the exported rig at 1 ms (timed on ``sample``)."""
    try:
        import mujoco
    except ImportError:
        return None
    from sipfbm.export.mjcf import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf(timestep=1e-3))
    d = mujoco.MjData(m)
    best = float("inf")
    for _ in range(3):
        mujoco.mj_resetData(m, d)
        t0 = time.perf_counter()
        for _ in range(sample):
            mujoco.mj_step(m, d)
        best = min(best, time.perf_counter() - t0)
    return best / sample * steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs-per-criterion", type=int, default=640)
    args = ap.parse_args()
    plan = Plan(controllers=("lqr", "dlqr"), runs_per_criterion=args.runs_per_criterion)
    rows = []
    t_first, _ = _timed(Plan(controllers=("lqr",), runs_per_criterion=16, t_final=0.2), LocalExecutor(2))
    rows.append(("first call in this process (compiles or loads the kernels), 256 short runs", t_first, None))
    t2, ref = _timed(plan, LocalExecutor(2))
    rows.append(("local, 2 threads (the default)", t2, True))
    cpu = {"local, 2 threads (the default)": _CPU[id(ref)]}
    t1, r1 = _timed(plan, LocalExecutor(1))
    rows.append(("local, 1 thread", t1, _same(ref, r1)))
    cpu["local, 1 thread"] = _CPU[id(r1)]
    for n in (1, 2):
        t_start = time.perf_counter()
        with DaskExecutor(local_workers=n, timeout=60) as ex:
            start = time.perf_counter() - t_start
            warm, _ = _timed(Plan(controllers=("lqr",), runs_per_criterion=16, t_final=0.2), ex)
            td, rd = _timed(plan, ex)
        rows.append((f"Dask LocalCluster, {n} worker process(es): cluster start", start, None))
        rows.append((f"Dask LocalCluster, {n} worker(s): first call (workers load the kernels)", warm, None))
        rows.append((f"Dask LocalCluster, {n} worker(s): the benchmark", td, _same(ref, rd)))
    mj = mujoco_seconds(plan.total_runs * plan.samples)
    print(f"default benchmark: {plan.total_runs} runs x {plan.samples} samples = "
          f"{plan.total_runs * plan.samples / 1e6:.1f} M steps; {os.cpu_count()} CPUs; load average "
          f"{os.getloadavg()[0]:.2f} at the end")
    print(f"{'configuration':<78} {'wall s':>8} {'runs/s':>8} {'CPU s':>7}  same records")
    for name, t, same in rows:
        rate = f"{plan.total_runs / t:8.0f}" if same is not None else f"{'':8}"
        c = f"{cpu[name]:7.2f}" if name in cpu else f"{'':7}"
        print(f"{name:<78} {t:8.2f} {rate} {c}  {'' if same is None else ('yes' if same else 'NO')}")
    if mj is not None:
        print(f"{'MuJoCo mj_step, same number of plant steps, 1 thread (scaled from 20,000 steps)':<78} {mj:8.2f}")
    dask2 = next(t for n, t, s in rows if n.startswith("Dask LocalCluster, 2 worker(s): the benchmark"))
    print(f"Dask overhead (2 workers vs 2 local threads, warm): {dask2 - t2:+.2f} s; scaling 1 -> 2: local "
          f"{t1 / t2:.2f}x, Dask {next(t for n, t, s in rows if n.startswith('Dask LocalCluster, 1 worker(s): the'))/dask2:.2f}x")
    print()
    print(ref.table())


if __name__ == "__main__":
    main()
