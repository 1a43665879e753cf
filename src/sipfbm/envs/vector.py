"""The native vectorised ``sipfbm/Balance-v0``: all environments advanced in one compiled call.

The physics of every environment is one :func:`sipfbm._lockstep.step_lanes`
call per step (the RK4 of :func:`sipfbm._kernels.dynamics_rows`, in SIMD lanes,
equal to round-off); the sensor sample and the events are the single
environment's compiled rows (:mod:`sipfbm.envs._rows`). Each environment has its
own generator, seeded ``seed + i`` as :class:`gymnasium.vector.SyncVectorEnv`
seeds its copies, and draws in the single environment's order, so that the
trajectories are those of N :class:`BalanceEnv` with those seeds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _lockstep
from .. import state as S
from ..errors import SettingsError
from ..stops import SINGULARITY_LIMIT, StopCode
from .config import (Q_BOUND, check_action, check_options, initial_state, make_config, reward)
from ._rows import measure_rows, stop_rows
from .balance import BRANCH, BalanceEnv, _start


class BalanceVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`BalanceEnv` stepped together (autoreset: next step).

    One rig for all copies: domain randomization and knocks are refused (use
    ``gymnasium.make_vec(..., vectorization_mode="sync")`` for them).
    After an episode ends, the next ``step`` resets that copy and ignores its
    action, returning its first observation with reward 0 (Gymnasium's
    ``AutoresetMode.NEXT_STEP``).

    Parameters
    ----------
    num_envs : int
        Number of environments, >= 1.
    render_mode : None
        Rendering is not supported (use single environments).
    **kwargs : dict
        The keyword arguments of :class:`BalanceEnv` (``randomize`` must be empty).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise SettingsError(f"num_envs must be a positive integer, got {num_envs!r}", ("num_envs",))
        if render_mode is not None:
            raise SettingsError("the native vector env does not render; use single environments", ("render_mode",))
        self.config = make_config(**kwargs)
        if self.config.randomize:
            raise SettingsError("the native vector env has one rig: no randomize (use vectorization_mode='sync')",
                                ("randomize",))
        self.num_envs, self.render_mode = num_envs, None
        single = BalanceEnv(**kwargs)
        self.single_observation_space, self.single_action_space = single.observation_space, single.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._p = self.config.params.as_array()
        n = num_envs
        self._z = np.tile(np.asarray(S.PAPER_EQUILIBRIUM, dtype=float), (n, 1))
        self._y_prev, self._v = np.zeros((n, S.N_Q)), np.zeros((n, S.N_Q))
        self._y, self._noise = np.empty((n, S.N_STATE)), np.zeros((n, S.N_Q))
        self._status, self._codes = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._held = np.zeros((n, S.N_INPUT))
        self._autoreset = np.zeros(n, dtype=bool)
        self._rngs: list[np.random.Generator] | None = None
        self._z0: np.ndarray | None = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start every environment's episode.

        Parameters
        ----------
        seed : int or list of int, optional
            An int seeds environment ``i`` with ``seed + i``; a list gives each its seed.
        options : dict, optional
            Only ``z0`` (one start for all).

        Returns
        -------
        tuple
            ``(observations, info)``.
        """
        opts = check_options(options)
        for key in ("knocks", "randomize"):
            if key in opts:
                raise SettingsError(f"the native vector env does not take {key!r} (use vectorization_mode='sync')",
                                    (key,))
        self._z0 = _start(opts["z0"]) if "z0" in opts else None
        self._seed(seed)
        self._start(np.ones(self.num_envs, dtype=bool))
        self._autoreset[:] = False
        return self._observe(np.ones(self.num_envs, dtype=bool)), self._info()

    def _seed(self, seed) -> None:
        """Seed each environment's generator as SyncVectorEnv does."""
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise SettingsError(f"seed must be an int or a list of {n} seeds, got {len(seeds)}", ("seed",))
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def _start(self, rows: np.ndarray) -> None:
        """New starts for ``rows`` (a mask), drawn from their generators."""
        for i in np.flatnonzero(rows):
            self._z[i] = initial_state(self.config, self._rngs[i]) if self._z0 is None else self._z0
        self._steps[rows] = 0
        self._held[rows] = 0.0

    def _observe(self, first: np.ndarray) -> np.ndarray:
        """Measured states (float32) of all rows; ``first`` marks first samples of episodes."""
        sens = self.config.sensors
        std = np.asarray(sens.noise_std)
        if np.any(std):
            for i, rng in enumerate(self._rngs):
                self._noise[i] = rng.standard_normal(S.N_Q) * std
        dt = self.config.control_dt
        measure_rows(self._z, sens.steps, self._noise, sens.velocity == "filtered", sens.alpha(dt), dt, first,
                     self._y_prev, self._v, self._y)
        low, high = self.single_observation_space.low, self.single_observation_space.high
        return np.clip(self._y, low, high).astype(np.float32)

    def step(self, actions):
        """Step every environment (those that ended on the previous step restart instead).

        Parameters
        ----------
        actions : numpy.ndarray, shape (num_envs, 2)
            Torques scaled to [-1, 1].

        Returns
        -------
        tuple
            ``(observations, rewards, terminations, truncations, info)``.
        """
        cfg = self.config
        tau = check_action(actions, self.num_envs) * cfg.torque_limit
        if cfg.delay:
            tau, self._held = self._held, tau
        _lockstep.step_lanes(self._z, tau, self._p, BRANCH, cfg.physics_dt, cfg.substeps, self._z, self._status)
        stop_rows(self._z, self._status, self._p, BRANCH, cfg.fall_limit, SINGULARITY_LIMIT, Q_BOUND, self._codes)
        self._steps += 1
        rewards = reward(cfg, self._z, tau)
        terminated = self._codes != StopCode.OK
        truncated = ~terminated & (self._steps >= cfg.max_steps)
        reset = self._autoreset
        if reset.any():
            self._start(reset)
            rewards[reset], terminated[reset], truncated[reset] = 0.0, False, False
            self._codes[reset] = StopCode.OK
        obs = self._observe(reset)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        """Vector info: time (s) and stop code of each environment, with Gymnasium's masks."""
        mask = np.ones(self.num_envs, dtype=bool)
        return {"t": self._steps * self.config.control_dt, "_t": mask, "stop": self._codes.copy(), "_stop": mask}
