"""Optimal-control benchmark (issue 15): plan wall times, a planned 60 mm move with TVLQR beside the same move
by gain-scheduled tracking, NMPC (RTI and IPOPT) solve times, and a sweep of NMPC runs from random tilts.

All runs at 1 ms ZOH. Tables:

1. trajectory optimization (IPOPT) wall times, including the NLP's construction on a first call;
2. the 60 mm move (97, 127) -> (157, 127) mm, 2 s, under the paper-experiment sensor model (4096-count encoders,
   20 Hz filtered-difference velocities, one-sample delay): plan + TVLQR vs feedforward + gain schedule
   (the tracking issue) on a minimum-jerk step of the same length;
3. NMPC solve times (p50 / p99 / worst) from the sweep's hardest starts (the 5 of 1,000 where the paper's K
   with a 1 N m limit goes singular or falls), RTI with and without the compiled linearization, and IPOPT;
   wall-clock times (``time.perf_counter``, what the lateness rule uses) and, for RTI, the thread's CPU time
   (``time.thread_time``: the solve's own cost, without the time the scheduler gave to other processes);
4. the sweep: ``--runs`` of the 1,000 starts (tilts up to 5 deg, seed 0) with RTI NMPC (1 N m, margin 0.2),
   the LQR-failing ones included, beside the paper's K with the same 1 N m limit on the same starts.

Not a timed test: run by hand, ``.venv/bin/python benchmarks/bench_optimal.py [--runs N] [--t-final S]``.
The machine's load average is printed with the timings: on a shared 2-core machine they vary with it.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.scenario import spec as sc
from sipfbm.core import state as S
from sipfbm.optimal.nmpc import NMPCController, NMPCOptions
from sipfbm.optimal.plan import PlanOptions, plan_move
from sipfbm.optimal.tvlqr import TVLQRController
from sipfbm.sim.sweep import random_tilts, sweep

L = 0.127
START, GOAL = (0.097, 0.127), (0.157, 0.127)
SENSORS = dict(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=20.0, seed=2015)


def _load() -> str:
    return "load average " + ", ".join(f"{v:.1f}" for v in os.getloadavg())


def plans() -> None:
    print(f"\n1. trajectory optimization (multiple shooting, IPOPT)   [{_load()}]")
    print(f"{'request':52s} {'status':16s} {'T s':>6s} {'iter':>5s} {'wall s':>7s} {'|tau| N m':>9s} {'tilt deg':>8s}")
    cases = [("60 mm, min effort, 2 s, N=40 (first: builds the NLP)", START, GOAL, PlanOptions()),
             ("60 mm, min effort, 2 s, N=40 (NLP built)", START, GOAL, PlanOptions()),
             ("60 mm, min time, N=40", START, GOAL, PlanOptions(objective="time", duration=1.0)),
             ("(40, 60) -> (215, 110) mm, min effort, 3 s, N=60", (0.04, 0.06), (0.215, 0.11),
              PlanOptions(duration=3.0, intervals=60)),
             ("(40, 60) -> (215, 110) mm, min time, N=60", (0.04, 0.06), (0.215, 0.11),
              PlanOptions(objective="time", duration=3.0, intervals=60))]
    for label, a, b, o in cases:
        t0 = time.perf_counter()
        try:
            p = plan_move(a, b, options=o)
        except sipfbm.core.errors.SipfbmError as exc:
            print(f"{label:52s} {str(exc)[:80]}")
            continue
        wall = time.perf_counter() - t0
        print(f"{label:52s} {p.status:16s} {p.duration:6.3f} {p.iterations:5d} {wall:7.2f} "
              f"{np.abs(p.tau).max():9.3f} {math.degrees(np.abs(p.z[:, [S.PHI, S.THETA]]).max()):8.2f}")


def _row(label, traj, goal, t_ref=None):
    err = 1e3 * np.hypot(traj.base[:, 0] - goal[0], traj.base[:, 1] - goal[1])
    m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
    tilt = math.degrees(np.abs(traj.z[:, [S.PHI, S.THETA]]).max())
    last = traj.t >= traj.t[-1] - 0.5
    print(f"{label:40s} {traj.status:10s} {err[-1]:9.3f} {err[last].max():10.3f} {tilt:8.2f} "
          f"{np.abs(traj.tau).max():9.3f} {min(m.serial.min(), m.parallel.min()):8.3f}")


def move() -> None:
    print(f"\n2. the 60 mm move (97, 127) -> (157, 127) mm in 2 s from t = 0.5 s, 1 ms ZOH, paper-experiment "
          f"sensors, 4.5 s   [{_load()}]")
    print(f"{'controller':40s} {'status':10s} {'final mm':>9s} {'last .5s mm':>10s} {'tilt deg':>8s} "
          f"{'|tau| N m':>9s} {'min meas':>8s}")
    plan = plan_move(START, GOAL)
    model = sipfbm.SIPFBM()
    traj = sipfbm.simulate(model, TVLQRController(plan, t0=0.5), plan.z[0], 4.5, 1e-3,
                           sensors=sipfbm.Sensors(**SENSORS), delay=1)
    _row("plan (min effort) + TVLQR", traj, GOAL)
    data = {"dt": 1e-3, "gains": "lqr", "delay": 1, "t_final": 4.5, "sensors": {**SENSORS, "counts_per_rev": [4096] * 4},
            "reference": {"kind": "step", "from_mm": [97.0, 127.0], "to_mm": [157.0, 127.0], "duration": 2.0,
                          "start": 0.5, "feedforward": True, "schedule": True}}
    scen = sc.from_dict(data, "move-60mm")
    _row("min-jerk step, feedforward + schedule", sc.run(scen), GOAL)


def _timed(ctrl, z0s, t_final) -> tuple[dict, list]:
    model = sipfbm.SIPFBM()
    times, statuses = [], []
    for z0 in z0s:
        ctrl.reset()
        traj = sipfbm.simulate(model, ctrl, z0, t_final, 1e-3)
        times.extend(ctrl.stats.times)
        statuses.append(traj.status)
        s = ctrl.summary()
    t = 1e3 * np.asarray(times)
    return {"solves": t.size, "p50": np.percentile(t, 50), "p99": np.percentile(t, 99), "worst": t.max(),
            "late": s["late"]}, statuses


def solve_times(hard: np.ndarray, t_final: float) -> None:
    print(f"\n3. NMPC solve times, N = 30 intervals of 10 ms (0.3 s horizon), 1 N m, margin 0.2, from the 5 "
          f"hardest starts, {t_final:g} s each   [{_load()}]")
    print(f"{'variant':44s} {'solves':>6s} {'p50 ms':>7s} {'p99 ms':>7s} {'worst':>7s} {'rate Hz':>7s}  statuses")
    cases = [("RTI (linearization compiled to C)", NMPCOptions(deadline=10.0), hard, time.perf_counter),
             ("RTI (compiled), CPU time of the thread", NMPCOptions(deadline=10.0), hard, time.thread_time),
             ("RTI (CasADi virtual machine)", NMPCOptions(deadline=10.0, compile=False), hard[:1], time.perf_counter),
             ("full NMPC (IPOPT, warm-started)", NMPCOptions(variant="full", deadline=10.0), hard[:1],
              time.perf_counter)]
    for label, o, z0s, clock in cases:
        ctrl = NMPCController(options=o, clock=clock)
        r, statuses = _timed(ctrl, z0s, t_final if o.variant == "rti" and o.compile else min(t_final, 1.0))
        print(f"{label:44s} {r['solves']:6d} {r['p50']:7.2f} {r['p99']:7.2f} {r['worst']:7.1f} "
              f"{1e3 / r['p50']:7.0f}  {', '.join(statuses)}")


def nmpc_sweep(runs: int, t_final: float, clock: str) -> None:
    z0s = random_tilts(1000, math.radians(5.0), 0)
    model = sipfbm.SIPFBM()
    lqr = sweep(model, sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=1.0), z0s, 10.0, 1e-3)
    failing = np.flatnonzero(lqr.code != 0)
    others = np.setdiff1d(np.arange(1000), failing)
    pick = np.concatenate([failing, np.random.default_rng(1).choice(others, max(0, runs - failing.size),
                                                                     replace=False)])[:runs]
    print(f"\n4. sweep: {pick.size} of the 1,000 starts (tilts up to 5 deg, seed 0): all {failing.size} where the "
          f"paper's K with 1 N m fails, {pick.size - failing.size} drawn from the rest; RTI NMPC (1 N m, margin "
          f"0.2), {t_final:g} s each, lateness (> 10 ms: LQR fallback) on the {clock} clock   [{_load()}]")
    ctrl = NMPCController(options=NMPCOptions(), clock=time.perf_counter if clock == "wall" else time.thread_time)
    t0 = time.perf_counter()
    outcome, times, late, tilts, taus, meas = [], [], 0, [], [], []
    for i in pick:
        ctrl.reset()
        traj = sipfbm.simulate(model, ctrl, z0s[i], t_final, 1e-3)
        m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
        outcome.append(traj.status == "completed" and abs(traj.z[-1, [S.PHI, S.THETA]]).max() < math.radians(0.5))
        times.extend(ctrl.stats.times)
        late += ctrl.stats.late + ctrl.stats.failed
        tilts.append(math.degrees(abs(traj.z[:, [S.PHI, S.THETA]]).max()))
        taus.append(abs(traj.tau).max())
        meas.append(min(m.serial.min(), m.parallel.min()))
    wall = time.perf_counter() - t0
    t = 1e3 * np.asarray(times)
    lqr_ok = int(((lqr.code == 0) & np.isfinite(lqr.settling_time))[pick].sum())
    print(f"{'controller':36s} {'balanced':>9s} {'peak tilt':>9s} {'|tau|':>6s} {'min meas':>8s} {'fallbacks':>9s} "
          f"{'p50 ms':>7s} {'p99 ms':>7s}")
    print(f"{'paper K, 1 N m limit (same starts)':36s} {lqr_ok:4d}/{pick.size:<4d} "
          f"{math.degrees(lqr.peak_tilt[pick].max()):9.2f} {lqr.peak_torque[pick].max():6.3f} {'':>8s} {'':>9s}")
    print(f"{'RTI NMPC (fallbacks: late or failed)':36s} {sum(outcome):4d}/{pick.size:<4d} {max(tilts):9.2f} {max(taus):6.3f} {min(meas):8.3f} "
          f"{late:9d} {np.percentile(t, 50):7.2f} {np.percentile(t, 99):7.2f}")
    per_run = wall / pick.size
    print(f"wall {wall:.0f} s ({per_run:.1f} s a run): all 1,000 runs of 10 s would take about "
          f"{1000 * per_run * 10 / t_final / 3600:.1f} h on this machine")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="NMPC sweep runs (the LQR failures first)")
    parser.add_argument("--t-final", type=float, default=3.0, help="Length of each NMPC run, s")
    parser.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                        help="sweep: time solves on the wall clock or on the thread's CPU time")
    parser.add_argument("--skip", nargs="*", default=[], choices=["plans", "move", "solve", "sweep"])
    args = parser.parse_args()
    z0s = random_tilts(1000, math.radians(5.0), 0)
    if "plans" not in args.skip:
        plans()
    if "move" not in args.skip:
        move()
    if "solve" not in args.skip:
        solve_times(z0s[[234, 364, 919, 921, 996]], args.t_final)
    if "sweep" not in args.skip:
        nmpc_sweep(args.runs, args.t_final, args.clock)


if __name__ == "__main__":
    main()
