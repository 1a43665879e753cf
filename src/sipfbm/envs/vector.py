"""The native vectorised ``sipfbm/Balance-v0``: all environments advanced in one compiled call.

A step is one call of :func:`sipfbm.envs._lanes.step_envs` (``step_envs_pushed`` while a knock pushes): the RK4 of every
environment (each with its rig, the knock force on the knocked ones; the RK4 of
:func:`sipfbm.engine.kernels.dynamics_rows` in SIMD lanes, equal to round-off), then the
single environment's rules of :mod:`sipfbm.envs._rows` (stop code, reward, sensor
sample) written into the float32 observations. What stays in Python is what the
generators draw: each environment has its own, seeded ``seed + i`` as
:class:`gymnasium.vector.SyncVectorEnv` seeds its copies, and draws in the single
environment's order (rig, start, sensor noise), so that the trajectories are those
of N :class:`BalanceEnv` with those seeds; the actions are checked once per call,
vectorised.

A rig with model extensions (friction, rotor inertia, actuator lag), nominal or reachable
by the randomization, is stepped by :func:`sipfbm.envs._lanes.step_envs_ext` instead, each
copy with its own parameters, extensions and applied torque (the lag's state); Table 1's
rigs keep :func:`~sipfbm.envs._lanes.step_envs`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from sipfbm.core import state as S
from sipfbm.control.lqr import PAPER_G, PAPER_Q
from sipfbm.scenario.disturbances import force_schedule, knock_arm
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import PARAM_NAMES
from sipfbm.core.stops import SINGULARITY_LIMIT, StopCode
from sipfbm.envs._lanes import observe_envs, settings, step_envs, step_envs_ext, step_envs_pushed
from sipfbm.envs.balance import BRANCH, BalanceEnv, _start
from sipfbm.envs.config import (
    Q_BOUND,
    check_action,
    check_knocks,
    check_options,
    check_ranges,
    config_of,
    extended_rig,
    initial_state,
    sample_rig_arrays,
)

#: Most copies one vector env may hold (about 1 kB of state each).
MAX_NUM_ENVS = 2**20

#: The autoreset modes the native vector env offers.
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
_LCP = PARAM_NAMES.index("lcp")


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
    generator at each of its resets, autoresets included (the model extensions' fields too:
    friction, rotors and lag per copy); ``reset(options=...)``'s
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
        if not (isinstance(num_envs, int) and not isinstance(num_envs, bool) and 1 <= num_envs <= MAX_NUM_ENVS):
            raise SettingsError(f"num_envs must be an integer from 1 to {MAX_NUM_ENVS} (about 1 kB of state each), "
                                f"got {num_envs!r}", ("num_envs",))
        if render_mode is not None:
            raise SettingsError("the native vector env does not render; use single environments", ("render_mode",))
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.config = config_of(kwargs)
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
        self._x = np.array(self.config.params.extensions())
        self._X = np.tile(self._x, (n, 1))
        self._applied = np.zeros((n, S.N_INPUT))
        self._extended = extended_rig(self.config.params, self._ranges)
        self._z = np.tile(np.asarray(S.PAPER_EQUILIBRIUM, dtype=float), (n, 1))
        self._y_prev, self._v = np.zeros((n, S.N_Q)), np.zeros((n, S.N_Q))
        self._y, self._noise = np.empty((n, S.N_STATE)), np.zeros((n, S.N_Q))
        self._codes = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._held = np.zeros((n, S.N_INPUT))
        self._autoreset = np.zeros(n, dtype=bool)
        self._none = np.zeros(n, dtype=bool)
        self._knocks: tuple = ()
        self._knocked, self._arm = np.zeros(n, dtype=bool), np.zeros(n)
        self._rngs: list[np.random.Generator] | None = None
        self._settings = settings(self.config, BRANCH, SINGULARITY_LIMIT, Q_BOUND)
        self._consts = tuple(np.array(c, dtype=float, order="C") for c in (  # writable copies: one compiled type
            S.PAPER_EQUILIBRIUM, PAPER_Q, PAPER_G, self.config.sensors.steps, self._obs_low, self._obs_high))
        self._std = np.asarray(self.config.sensors.noise_std, dtype=float)
        self._no_force = np.zeros((self.config.substeps, 3))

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
        if knocks:  # all knocks of an episode act at one point (raises before anything changes)
            knock_arm(knocks, self.config.params.lcp)
        z0 = _start(opts["z0"]) if "z0" in opts else None
        self._seed(seed)
        self._ranges, self._knocks = ranges, knocks
        self._extended = extended_rig(self.config.params, ranges)
        if not ranges:
            self._P[:] = self._p
            self._X[:] = self._x
        every = np.ones(self.num_envs, dtype=bool)
        self._start(every, z0=z0, knocks=knocks)
        self._autoreset[:] = False
        self._codes[:] = StopCode.OK
        obs = np.empty((self.num_envs, S.N_STATE), dtype=np.float32)
        self._observe(every, obs)
        return obs, self._info()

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
        cfg, ranges = self.config, self._ranges
        idx = np.flatnonzero(rows)
        for i in idx:
            rng = self._rngs[i]
            if ranges:  # else every row holds the nominal rig since the last reset()
                self._P[i], self._X[i] = sample_rig_arrays(ranges, rng, self._p, self._x)
            if knocks:
                self._arm[i] = knock_arm(knocks, self._P[i, _LCP])
            z = initial_state(cfg, rng)  # drawn under z0 too, as BalanceEnv draws it
            self._z[i] = z if z0 is None else z0
        self._knocked[idx] = bool(knocks)
        self._steps[idx] = 0
        self._held[idx] = 0.0
        self._applied[idx] = 0.0

    def _draw_noise(self, rows: np.ndarray | None) -> None:
        """This sample's angle noise of ``rows`` (a mask; None: every copy) from their generators."""
        if not self._std.any():
            return
        for i in (range(self.num_envs) if rows is None else np.flatnonzero(rows)):
            self._noise[i] = self._rngs[i].standard_normal(S.N_Q) * self._std

    def _observe(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """The first samples of the episodes of ``rows`` (a mask) into their rows of ``obs``."""
        self._draw_noise(rows)
        observe_envs(self._z, np.flatnonzero(rows), self._noise, self._y_prev, self._v, self._settings,
                     self._consts, self._y, obs)

    def _force(self) -> np.ndarray:
        """The knock force of each RK4 step of this period, N, shape (substeps, 3) (zeros: no knocked copy)."""
        if not (self._knocks and self._knocked.any()):
            return self._no_force
        cfg = self.config  # knocked copies are in the episode of the last reset: one clock
        t = self._steps[np.flatnonzero(self._knocked)[0]] * cfg.control_dt
        force = force_schedule(self._knocks, t + cfg.physics_dt * np.arange(cfg.substeps), cfg.physics_dt)
        return force if force.any() else self._no_force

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
        a = check_action(actions, self.num_envs, clip=False)
        if self._rngs is None:
            raise SettingsError("step() before reset(): call reset()", ("reset",))
        fresh = self._none
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            fresh = self._autoreset
            if fresh.any():
                self._start(fresh)
        self._draw_noise(None)
        n = self.num_envs
        obs, rewards = np.empty((n, S.N_STATE), dtype=np.float32), np.empty(n)
        terminated, truncated, self._codes = np.empty(n, dtype=bool), np.empty(n, dtype=bool), np.empty(n, np.int64)
        force = self._force()
        if self._extended:
            step_envs_ext(a, force, self._settings, self._consts,
                          (self._z, self._held, self._P, self._arm, self._knocked, fresh, self._noise, self._y_prev,
                           self._v, self._steps, self._X, self._applied),
                          (self._y, obs, rewards, terminated, truncated, self._codes))
        else:
            kernel = step_envs if force is self._no_force else step_envs_pushed
            kernel(self._z, a, self._held, self._P, self._arm, self._knocked, fresh, force, self._noise,
                   self._y_prev, self._v, self._steps, self._settings, self._consts, self._y, obs, rewards,
                   terminated, truncated, self._codes)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._same_step(obs, rewards, terminated, truncated)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, self._info()

    def _same_step(self, obs, rewards, terminated, truncated):
        """The end of a ``"SameStep"`` step: ended copies restart now, their last observation in the info."""
        ended = terminated | truncated
        if not ended.any():
            return obs, rewards, terminated, truncated, self._info()
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = obs[i].copy()
        final_info = self._info(ended)
        self._start(ended)
        self._codes[ended] = StopCode.OK
        self._observe(ended, obs)
        info = {**self._info(), "final_obs": final_obs, "_final_obs": ended.copy(),
                "final_info": final_info, "_final_info": ended.copy()}
        return obs, rewards, terminated, truncated, info

    def _info(self, mask: np.ndarray | None = None) -> dict[str, Any]:
        """Vector info: time (s) and stop code of each environment, with Gymnasium's masks."""
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else mask.copy()
        return {"t": self._steps * self.config.control_dt, "_t": mask, "stop": self._codes.copy(), "_stop": mask}
