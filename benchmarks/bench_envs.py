"""Environment steps per second of sipfbm/Balance-v0 at a 1 ms control period, with MuJoCo's mj_step as
the outside baseline, in one process; prints a table.

Rows: one environment (``gymnasium.make``, with its wrappers); ``gymnasium.make_vec(...,
vectorization_mode="sync")`` with 1024 copies; the native vector env (:class:`sipfbm.envs.BalanceVectorEnv`)
with 1024 copies on one numba thread and on all, and on one thread with domain randomization (a rig per
copy, :func:`sipfbm.envs._lanes.step_lanes_p`); ``mujoco.mj_step`` on ``sipfbm.export.mjcf.mjcf()`` (1 ms).
Control period = physics step = 1 ms (one RK4 step per environment step), ideal sensors, random actions
in [-0.1, 0.1] (episodes that end are reset, and those steps count). Best of a few repeats.

Run: .venv/bin/python benchmarks/bench_envs.py
"""

from __future__ import annotations

import os
import time

import numpy as np

N_VEC = 1024
KW = {"control_dt": 1e-3, "physics_dt": 1e-3}


def _best(fn, repeat: int = 3) -> float:
    """Best wall time of ``fn()`` over ``repeat`` runs, s."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def single(steps: int) -> float:
    """Steps/s of one wrapped environment."""
    import gymnasium as gym

    env = gym.make("sipfbm/Balance-v0", **KW)
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, (steps, 2)).astype(np.float32)
    env.reset(seed=0)

    def go():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return steps / _best(go)


def vector(mode: str, steps: int, **kwargs) -> float:
    """Environment steps/s of a vector env of N_VEC copies (``mode``: "sync" or "vector_entry_point")."""
    import gymnasium as gym

    vec = gym.make_vec("sipfbm/Balance-v0", num_envs=N_VEC, vectorization_mode=mode, **KW, **kwargs)
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, (steps, N_VEC, 2)).astype(np.float32)
    vec.reset(seed=0)
    vec.step(actions[0])

    def go():
        for a in actions:
            vec.step(a)

    return N_VEC * steps / _best(go)


def mujoco_steps(steps: int) -> float:
    """mj_step calls/s on the exported rig at 1 ms."""
    import mujoco

    from sipfbm.export.mjcf import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf(timestep=1e-3))
    d = mujoco.MjData(m)

    def go():
        mujoco.mj_resetData(m, d)
        for _ in range(steps):
            mujoco.mj_step(m, d)

    return steps / _best(go)


def main() -> None:
    """Print the table."""
    import numba

    import sipfbm
    import sipfbm.envs  # noqa: F401  (registers the ids)

    rows = [("one env (gymnasium.make)", single(20_000)),
            (f"make_vec sync, {N_VEC} copies", vector("sync", 30))]
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    rows.append((f"native vector env, {N_VEC} copies, 1 thread", vector("vector_entry_point", 2000)))
    p = sipfbm.Parameters()
    ranges = {"mp": (0.8 * p.mp, 1.2 * p.mp), "lcp": (0.9 * p.lcp, 1.1 * p.lcp), "I2": (0.8 * p.I2, 1.2 * p.I2)}
    rows.append(("  the same, a randomized rig per copy", vector("vector_entry_point", 2000, randomize=ranges)))
    numba.set_num_threads(threads)
    rows.append((f"native vector env, {N_VEC} copies, {threads} threads", vector("vector_entry_point", 2000)))
    rows.append(("MuJoCo mj_step on the exported MJCF (1 ms)", mujoco_steps(20_000)))
    sync = rows[1][1]
    print(f"Balance-v0 at a 1 ms control period (1 RK4 step of 1 ms per env step); {os.cpu_count()} CPUs")
    print(f"{'':52s} {'steps/s':>14s} {'x sync':>8s}")
    for name, rate in rows:
        print(f"{name:52s} {rate:14,.0f} {rate / sync:8.1f}")


if __name__ == "__main__":
    main()
