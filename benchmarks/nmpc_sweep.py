"""The 1,000-run sweep with the RTI NMPC: every start, resumable, in shards (one process a core).

The starts are the sweep's (``sipfbm sweep --runs 1000``: tilts up to 5 deg, seed 0, 10 s at 1 kHz,
ideal state feedback); the RTI NMPC with its defaults (N = 30 intervals of 10 ms, torque limit
1 N m, singularity margin 0.2); a solve is late (and the LQR torque used instead, counted) when it
takes longer than the 10 ms period on the thread's CPU clock (``--clock cpu``, the default: the
machine running this is shared) or on the wall clock (``--clock wall``).

    python benchmarks/nmpc_sweep.py run --shard 0/2 --out DIR &    # one process a core
    python benchmarks/nmpc_sweep.py run --shard 1/2 --out DIR
    python benchmarks/nmpc_sweep.py report --out DIR               # the table, from every shard's rows

Each finished run is one JSON line in ``DIR/shard-K.jsonl``; a restarted shard skips the runs it has.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.sim.sweep import random_tilts, sweep

RUNS, TILT_DEG, SEED, T_FINAL, DT = 1000, 5.0, 0, 10.0, 1e-3
BALANCED_DEG = 0.5  # final tilt below this: balanced


def _done(path: Path) -> set[int]:
    if not path.exists():
        return set()
    return {json.loads(line)["run"] for line in path.read_text().splitlines() if line.strip()}


def run_shard(shard: int, shards: int, out: Path, clock: str) -> None:
    from sipfbm.optimal.nmpc import NMPCController, NMPCOptions

    z0s = random_tilts(RUNS, math.radians(TILT_DEG), SEED)
    path = out / f"shard-{shard}.jsonl"
    done = _done(path)
    model = sipfbm.SIPFBM()
    ctrl = NMPCController(options=NMPCOptions(), clock=time.thread_time if clock == "cpu" else time.perf_counter)
    with path.open("a") as f:
        for i in range(shard, RUNS, shards):
            if i in done:
                continue
            ctrl.reset()
            traj = sipfbm.simulate(model, ctrl, z0s[i], T_FINAL, DT)
            m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
            final = math.degrees(abs(traj.z[-1, [S.PHI, S.THETA]]).max())
            row = {"run": int(i), "status": traj.status, "final_tilt_deg": final,
                   "balanced": bool(traj.status == "completed" and final < BALANCED_DEG),
                   "peak_tilt_deg": math.degrees(abs(traj.z[:, [S.PHI, S.THETA]]).max()),
                   "peak_tau": float(abs(traj.tau).max()),
                   "min_measure": float(min(m.serial.min(), m.parallel.min())),
                   "late": int(ctrl.stats.late), "failed": int(ctrl.stats.failed),
                   "solve_us": [round(1e6 * t) for t in ctrl.stats.times]}
            f.write(json.dumps(row) + "\n")
            f.flush()


def report(out: Path) -> None:
    rows = {}
    for p in sorted(out.glob("shard-*.jsonl")):
        for line in p.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                rows[r["run"]] = r
    z0s = random_tilts(RUNS, math.radians(TILT_DEG), SEED)
    lqr = sweep(sipfbm.SIPFBM(), sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=1.0), z0s, T_FINAL, DT)
    runs = np.array(sorted(rows))
    t = np.concatenate([np.asarray(rows[i]["solve_us"], float) for i in runs]) / 1e3
    fallbacks = sum(rows[i]["late"] + rows[i]["failed"] for i in runs)
    balanced = sum(rows[i]["balanced"] for i in runs)
    lqr_fail = np.flatnonzero(lqr.code != 0)
    print(f"RTI NMPC sweep: {runs.size} of {RUNS} runs done (tilts up to {TILT_DEG:g} deg, seed {SEED}, "
          f"{T_FINAL:g} s at 1 kHz, 1 N m, margin 0.2)")
    print(f"{'controller':34s} {'balanced':>10s} {'peak tilt':>9s} {'|tau|':>6s} {'min meas':>8s} "
          f"{'fallbacks':>9s} {'p50 ms':>7s} {'p99 ms':>7s} {'worst':>7s}")
    lqr_ok = int(((lqr.code == 0) & np.isfinite(lqr.settling_time))[runs].sum())
    print(f"{'paper K, 1 N m limit':34s} {lqr_ok:5d}/{runs.size:<4d} {math.degrees(lqr.peak_tilt[runs].max()):9.2f} "
          f"{lqr.peak_torque[runs].max():6.3f}")
    print(f"{'RTI NMPC':34s} {balanced:5d}/{runs.size:<4d} {max(rows[i]['peak_tilt_deg'] for i in runs):9.2f} "
          f"{max(rows[i]['peak_tau'] for i in runs):6.3f} {min(rows[i]['min_measure'] for i in runs):8.3f} "
          f"{fallbacks:9d} {np.percentile(t, 50):7.2f} {np.percentile(t, 99):7.2f} {t.max():7.2f}")
    print(f"LQR's failures {lqr_fail.tolist()}: NMPC " +
          ", ".join(f"{i}: {'balanced' if rows[i]['balanced'] else rows[i]['status']}" for i in lqr_fail if i in rows))
    bad = [i for i in runs if not rows[i]["balanced"]]
    print(f"NMPC runs not balanced: {bad}")
    print(f"[{os.cpu_count()} cores; solve times on the clock named when run]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=["run", "report"])
    parser.add_argument("--shard", default="0/1", help="K/N: runs K, K+N, K+2N, ...")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--clock", choices=["cpu", "wall"], default="cpu")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.action == "run":
        k, n = (int(v) for v in args.shard.split("/"))
        run_shard(k, n, args.out, args.clock)
    else:
        report(args.out)


if __name__ == "__main__":
    main()
