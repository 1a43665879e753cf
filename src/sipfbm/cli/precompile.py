"""``sipfbm compile``: the numba kernels compiled into numba's disk cache before their first use.

The compiled kernels of this package are cached on disk by numba
(:mod:`sipfbm.engine.jitcache`): a machine compiles each once, and every later
process loads machine code in milliseconds. That one compilation costs tens of
seconds of CPU. ``sipfbm compile`` pays it at install time rather than in the
first simulation, and on several cores at once: each :data:`TASKS` entry runs a
tiny piece of real work through the public API (so that exactly the
specialisations a command uses get compiled) in its own fresh process.

The tasks only run the library; they write nothing but numba's cache (inside
the installed package's ``__pycache__``, or where ``NUMBA_CACHE_DIR`` says).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from sipfbm.core.children import die_with_parent

__all__ = ["TASKS", "precompile"]


def _continuous() -> None:
    """The main job: the paper's simulation (continuous control) and its summary."""
    from sipfbm.scenario import spec as sc

    sc.run(sc.load("paper-simulation"), t_final=0.02).summary()


def _sampled() -> None:
    """The experiment: sampled control with the sensor model, delay and a knock."""
    from sipfbm.scenario import spec as sc

    sc.run(sc.load("paper-experiment"), t_final=0.02).summary()


def _lockstep() -> None:
    """Many runs side by side: ``sweep`` (and the vectorised environment's stepping)."""
    import numpy as np

    from sipfbm.engine import lockstep as _lockstep
    from sipfbm.control import LQRController, PAPER_K
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.core.params import Parameters
    from sipfbm.core.state import PAPER_EQUILIBRIUM
    from sipfbm.sim.sweep import sweep

    model = SIPFBM(Parameters())
    z0s = np.tile(PAPER_EQUILIBRIUM, (2, 1))
    sweep(model, LQRController(PAPER_K), z0s, t_final=0.01, dt=1e-3, workers=1)
    z = np.ascontiguousarray(z0s)
    tau = np.zeros((2, 2))
    _lockstep.step_lanes(z, tau, Parameters().as_array(), 1, 1e-3, 1, np.empty_like(z), np.zeros(2, dtype=np.int64))


def _batch() -> None:
    """Forward dynamics of one state and of a batch, and the observables of a batch."""
    import numpy as np

    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.core.params import Parameters
    from sipfbm.core.state import PAPER_EQUILIBRIUM

    model = SIPFBM(Parameters())
    z = np.array(PAPER_EQUILIBRIUM, dtype=float)
    model.forward_dynamics(z, np.zeros(2))
    model.forward_dynamics(np.tile(z, (3, 1)), np.zeros((3, 2)))
    model.observables(np.tile(z, (3, 1)))


def _envs() -> None:
    """The Gymnasium environments' compiled steps, single and vectorised (with the ``[rl]`` extra; else nothing)."""
    import importlib.util

    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium as gym
    import numpy as np

    import sipfbm.envs  # noqa: F401  (registers the environments)

    env = gym.make("sipfbm/Balance-v0")
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    env.close()
    vec = gym.make_vec("sipfbm/Balance-v0", num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec.step(np.zeros((2, 2), dtype=np.float32))
    vec.close()


#: What ``sipfbm compile`` compiles, by name, the longest first.
TASKS = {"lockstep": _lockstep, "continuous": _continuous, "envs": _envs, "sampled": _sampled, "batch": _batch}


def _timed(name: str) -> tuple[str, float]:
    start = time.perf_counter()
    TASKS[name]()
    return name, time.perf_counter() - start


def precompile(jobs: int = 2, tasks: tuple[str, ...] | None = None) -> dict[str, float]:
    """Compile (or load from the cache) the kernels of ``tasks``, in ``jobs`` fresh processes.

    Parameters
    ----------
    jobs : int
        Processes to compile in (each task in one process; at most one per task).
    tasks : tuple of str, optional
        Keys of :data:`TASKS`; default all.

    Returns
    -------
    dict of str to float
        Wall time of each task in its process, s (about 0.1-1 s each when the cache is warm).

    Raises
    ------
    SettingsError
        ``jobs`` not a positive integer, or an unknown task.
    """
    from sipfbm.core.errors import SettingsError

    names = tuple(TASKS) if tasks is None else tuple(tasks)
    unknown = [n for n in names if n not in TASKS]
    if unknown:
        raise SettingsError(f"unknown compile task(s) {unknown}; known: {', '.join(TASKS)}", ("tasks",))
    if not (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1):
        raise SettingsError(f"jobs must be a positive integer, got {jobs!r}", ("jobs",))
    if jobs == 1:
        return dict(_timed(n) for n in names)
    with ProcessPoolExecutor(max_workers=min(jobs, len(names)), mp_context=get_context("spawn"),
                             initializer=die_with_parent, initargs=(os.getpid(),)) as pool:  # they die with us
        return dict(pool.map(_timed, names))
