"""The native vectorised ``sipfbm/Balance-v0``: all environments advanced in one compiled call.

The physics of every environment is one compiled call per step: with one rig
and no knock, :func:`sipfbm._lockstep.step_lanes`; with domain randomization
(a rig per copy) or knocks, :func:`sipfbm.envs._lanes.step_lanes_p` (the same RK4
with each lane's parameters and the knock force). Both are the RK4 of
:func:`sipfbm._kernels.dynamics_rows` in SIMD lanes, equal to round-off. The
sensor sample and the events are the single environment's compiled rows
(:mod:`sipfbm.envs._rows`). Each environment has its own generator, seeded
``seed + i`` as :class:`gymnasium.vector.SyncVectorEnv` seeds its copies, and
draws in the single environment's order (rig, start, sensor noise), so that the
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
from ..disturbances import force_schedule, knock_arm
from ..errors import SettingsError
from ..stops import SINGULARITY_LIMIT, StopCode
from ._lanes import step_lanes_p
from ._rows import measure_rows, stop_rows
from .balance import BRANCH, BalanceEnv, _start
from .config import (Q_BOUND, check_action, check_knocks, check_options, check_ranges, initial_state,
                     make_config, reward, sample_params)

#: The autoreset modes the native vector env offers.
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(mode: Any) -> AutoresetMode:
    """``mode`` (an AutoresetMode or its value) as one of :data:`AUTORESET_MODES`."""
    try:
        mode = AutoresetMode(mode)
    except ValueError:
        mode = None
    if mode not in AUTORESET_MODES:
        raise SettingsError(f"autoreset_mode must be one of {[m.value for m in AUTORESET_MODES]}, got {mode!r}",
                            ("autoreset_mode",))
    return mode


class BalanceVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`BalanceEnv` stepped together.

    Everything :class:`BalanceEnv` takes is taken here, with the meaning it has for
    :class:`gymnasium.vector.SyncVectorEnv` of single environments: ``randomize``
    (constructor or ``reset`` option) gives each copy its own rig, drawn from its
    generator at each of its resets, autoresets included; ``reset(options=...)``'s
    ``knocks`` and ``z0`` hold for the episodes that this ``reset`` starts (an
    autoreset, like SyncVectorEnv's ``env.reset()``, starts an episode without them).

    Autoreset (``autoreset_mode``): ``"NextStep"`` (default): after an episode ends,
    the next ``step`` resets that copy and ignores its action, returning its first
    observation with reward 0. ``"SameStep"``: the step that ends an episode returns
    the new episode's first observation, the last one in ``info["final_obs"]`` and
    that step's info in ``info["final_info"]`` (Gymnasium's conventions; the form
    Stable-Baselines3's VecEnv expects).

    ``info["t"]`` is each copy's time, s, and ``info["stop"]`` its :class:`sipfbm.StopCode` as an
    int (``StopCode(code).word`` is the word a single environment's info holds).

    Parameters
    ----------
    num_envs : int
        Number of environments, >= 1.
    render_mode : None
        Rendering is not supported (use single environments).
    autoreset_mode : {"NextStep", "SameStep"} or AutoresetMode
        See above.
    **kwargs : dict
        The keyword arguments of :class:`BalanceEnv`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, **kwargs: Any) -> None:
        if not (isinstance(num_envs, int) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise SettingsError(f"num_envs must be a positive integer, got {num_envs!r}", ("num_envs",))
        if render_mode is not None:
            raise SettingsError("the native vector env does not render; use single environments", ("render_mode",))
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.config = make_config(**kwargs)
        self.num_envs, self.render_mode = num_envs, None
        single = BalanceEnv(**kwargs)
        self.single_observation_space, self.single_action_space = single.observation_space, single.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs_low, self._obs_high = self.config.observation_bounds()
        self._ranges = dict(self.config.randomize)
        n = num_envs
        self._p = self.config.params.as_array()
        self._P = np.tile(self._p, (n, 1))
        self._z = np.tile(np.asarray(S.PAPER_EQUILIBRIUM, dtype=float), (n, 1))
        self._y_prev, self._v = np.zeros((n, S.N_Q)), np.zeros((n, S.N_Q))
        self._y, self._noise = np.empty((n, S.N_STATE)), np.zeros((n, S.N_Q))
        self._status, self._codes = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._held = np.zeros((n, S.N_INPUT))
        self._autoreset = np.zeros(n, dtype=bool)
        self._knocks: tuple = ()
        self._knocked, self._arm = np.zeros(n, dtype=bool), np.zeros(n)
        self._rngs: list[np.random.Generator] | None = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start every environment's episode.

        Parameters
        ----------
        seed : int or list of int, optional
            An int seeds environment ``i`` with ``seed + i``; a list gives each its seed.
        options : dict, optional
            ``knocks``, ``randomize``, ``z0``, as :meth:`BalanceEnv.reset` (the same for every copy).

        Returns
        -------
        tuple
            ``(observations, info)``.
        """
        opts = check_options(options)
        ranges = check_ranges(self.config.params, opts["randomize"]) if "randomize" in opts else self._ranges
        knocks = check_knocks(opts.get("knocks", ()))
        z0 = _start(opts["z0"]) if "z0" in opts else None
        self._seed(seed)
        self._ranges, self._knocks = ranges, knocks
        every = np.ones(self.num_envs, dtype=bool)
        self._start(every, z0=z0, knocks=knocks)
        self._autoreset[:] = False
        return self._observe(every, every), self._info()

    def _seed(self, seed) -> None:
        """Seed each environment's generator as SyncVectorEnv does."""
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            try:
                seeds = list(seed)
            except TypeError:
                seeds = []
            if len(seeds) != n:
                raise SettingsError(f"seed must be an int or a list of {n} seeds, got {seed!r}", ("seed",))
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def _start(self, rows: np.ndarray, *, z0: np.ndarray | None = None, knocks: tuple = ()) -> None:
        """New episodes for ``rows`` (a mask): rig, then start, drawn from their generators (BalanceEnv's order)."""
        for i in np.flatnonzero(rows):
            params = sample_params(self.config, self._ranges, self._rngs[i])
            self._P[i] = params.as_array()
            self._arm[i] = knock_arm(knocks, params.lcp)
            self._z[i] = initial_state(self.config, self._rngs[i])
            if z0 is not None:
                self._z[i] = z0
        self._knocked[rows] = bool(knocks)
        self._steps[rows] = 0
        self._held[rows] = 0.0

    def _observe(self, rows: np.ndarray, first: np.ndarray) -> np.ndarray:
        """Sample the sensors of ``rows`` (a mask; ``first``: first samples of episodes); all observations."""
        sens, dt = self.config.sensors, self.config.control_dt
        std = np.asarray(sens.noise_std)
        idx = np.flatnonzero(rows)
        if np.any(std):
            for i in idx:
                self._noise[i] = self._rngs[i].standard_normal(S.N_Q) * std
        if idx.size == self.num_envs:
            measure_rows(self._z, sens.steps, self._noise, sens.velocity == "filtered", sens.alpha(dt), dt, first,
                         self._y_prev, self._v, self._y)
        else:
            y_prev, v, y = self._y_prev[idx], self._v[idx], self._y[idx]
            measure_rows(self._z[idx], sens.steps, self._noise[idx], sens.velocity == "filtered", sens.alpha(dt),
                         dt, first[idx], y_prev, v, y)
            self._y_prev[idx], self._v[idx], self._y[idx] = y_prev, v, y
        return np.clip(self._y, self._obs_low, self._obs_high).astype(np.float32)

    def _physics(self, tau: np.ndarray) -> None:
        """One control period of every lane into ``_z`` and ``_status``."""
        cfg = self.config
        if not (self._ranges or self._knocked.any()):
            _lockstep.step_lanes(self._z, tau, self._p, BRANCH, cfg.physics_dt, cfg.substeps, self._z, self._status)
            return
        force = np.zeros((cfg.substeps, 3))
        if self._knocked.any():  # knocked lanes are in the episode of the last reset: one clock
            t = self._steps[np.flatnonzero(self._knocked)[0]] * cfg.control_dt
            force = force_schedule(self._knocks, t + cfg.physics_dt * np.arange(cfg.substeps), cfg.physics_dt)
        step_lanes_p(self._z, tau, self._P, force, self._arm, self._knocked, BRANCH, cfg.physics_dt, self._z,
                     self._status)

    def step(self, actions):
        """Step every environment (in ``"NextStep"`` mode, those that ended on the previous step restart instead).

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
        if self._rngs is None:
            raise SettingsError("step() before reset(): call reset()", ("reset",))
        if cfg.delay:
            tau, self._held = self._held, tau
        self._physics(tau)
        stop_rows(self._z, self._status, self._P, BRANCH, cfg.fall_limit, SINGULARITY_LIMIT, Q_BOUND, self._codes)
        self._steps += 1
        rewards = reward(cfg, self._z, tau)
        terminated = self._codes != StopCode.OK
        truncated = ~terminated & (self._steps >= cfg.max_steps)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._same_step(rewards, terminated, truncated)
        reset = self._autoreset
        if reset.any():
            self._start(reset)
            rewards[reset], terminated[reset], truncated[reset] = 0.0, False, False
            self._codes[reset] = StopCode.OK
        obs = self._observe(np.ones(self.num_envs, dtype=bool), reset)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, self._info()

    def _same_step(self, rewards, terminated, truncated):
        """The end of a ``"SameStep"`` step: ended copies restart now, their last observation in the info."""
        every = np.ones(self.num_envs, dtype=bool)
        obs = self._observe(every, ~every)
        ended = terminated | truncated
        if not ended.any():
            return obs, rewards, terminated, truncated, self._info()
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = obs[i]
        final_info = self._info(ended)
        self._start(ended)
        self._codes[ended] = StopCode.OK
        obs = self._observe(ended, ended)
        info = {**self._info(), "final_obs": final_obs, "_final_obs": ended.copy(),
                "final_info": final_info, "_final_info": ended.copy()}
        return obs, rewards, terminated, truncated, info

    def _info(self, mask: np.ndarray | None = None) -> dict[str, Any]:
        """Vector info: time (s) and stop code of each environment, with Gymnasium's masks."""
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else mask.copy()
        return {"t": self._steps * self.config.control_dt, "_t": mask, "stop": self._codes.copy(), "_stop": mask}
