"""``sipfbm/Balance-v0``: keep the spherical pendulum upright on the five-bar (Gymnasium 1.x)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from sipfbm.engine import kernels as _kernels
from sipfbm.core import state as S
from sipfbm.scenario.disturbances import force_schedule, knock_arm
from sipfbm.core.errors import SettingsError
from sipfbm.core.extras import MissingExtraError, install_hint, missing_message
from sipfbm.core.stops import SINGULARITY_LIMIT, StopCode
from sipfbm.envs.config import (
    Q_BOUND,
    check_action,
    check_knocks,
    check_options,
    check_ranges,
    initial_state,
    config_of,
    reward,
    sample_params,
)
from sipfbm.envs._lanes import advance_row_ext
from sipfbm.envs._rows import measure_rows, stop_rows

#: Assembly branch of the environments' five-bar (that of :class:`sipfbm.SIPFBM` by default).
BRANCH = 1


class BalanceEnv(gymnasium.Env):
    """Balance the spherical inverted pendulum on the planar five-bar (Soto & Campa 2015).

    ## Description
    The two base motors of a five-bar carry a pendulum on a universal joint; the
    task is to hold it upright at the paper's equilibrium (q1 = 0, q2 = pi/2) from
    a small random tilt, against knocks and a randomized rig if asked. The plant is
    the reduced model of :mod:`sipfbm` integrated by RK4 at ``physics_dt``; a rig with
    model extensions (``params=``: friction, rotor inertia, actuator lag) is integrated
    as :func:`sipfbm.simulate` integrates it (the sampled simulator's extended step).

    ## Observation space
    The measured state, ``Box(low, high, (8,), float32)``, in the order of :mod:`sipfbm.core.state`.
    With ideal sensors (default) it is the true state; with a sensor model
    (``sensors=``) the angles are noisy and quantized and the rates are
    filtered differences. Observations are clipped to the bounds below.

    =====  ==========  =====  =====  ====
    index  name        unit   min    max
    =====  ==========  =====  =====  ====
    0      ``q1``      rad    -2 pi  2 pi
    1      ``phi``     rad    -pi/2  pi/2
    2      ``theta``   rad    -pi/2  pi/2
    3      ``q2``      rad    -2 pi  2 pi
    4      ``dq1``     rad/s  -100   100
    5      ``dphi``    rad/s  -100   100
    6      ``dtheta``  rad/s  -100   100
    7      ``dq2``     rad/s  -100   100
    =====  ==========  =====  =====  ====

    ## Action space
    ``Box(-1, 1, (2,), float32)``: ``[tau1, tau2] / torque_limit``; the torque is
    ``torque_limit * a`` N m, held over the control period (zero-order hold); with ``delay=1`` the
    torque of a step is that of the previous action (zero on an episode's first step). With an
    actuator lag (``Parameters.T_act > 0``) that torque is the command: the applied torque trails it,
    ``T_act da/dt = u - a``, from zero at the start of an episode (:attr:`applied_torque`; the
    observation does not hold it).
    Finite actions outside [-1, 1] are clipped; a wrong shape, a non-floating
    dtype or NaN/inf raise :class:`sipfbm.StateError`.

    ## Reward
    In [0, 1]: ``1 - min(c / c_ref, 1)`` with ``c`` the LQR cost ``e'Qe + tau'G tau`` of the
    paper's Q and G at the state after the step, ``tau`` the torque commanded over the step (after
    the delay), ``c_ref`` the cost of a tilt at the fall limit (see :mod:`sipfbm.envs.config`).

    ## Starting state
    The equilibrium with phi and theta uniform in ``[-init_tilt, init_tilt]`` (default 3 deg), or
    ``options["z0"]``.

    ## Episode end
    ``terminated``: ``|phi|`` or ``|theta|`` past ``fall_limit`` (default 30 deg), within
    :data:`sipfbm.core.stops.SINGULARITY_LIMIT` of a parallel singularity, the five-bar
    cannot assemble or ``|q1|``, ``|q2|`` reach 2 pi (left the workspace), or a non-finite step
    (the state stays the last finite one). ``truncated``: ``time_limit`` (default 5 s).
    ``info["stop"]`` is the :class:`sipfbm.StopCode` word, ``info["t"]`` the time, s.

    ## Arguments
    ``gymnasium.make("sipfbm/Balance-v0", **kwargs)`` with the keywords below.

    Parameters
    ----------
    render_mode : {"rgb_array"} or None
        ``"rgb_array"`` renders through :class:`sipfbm.viz.render.RigRenderer` (the ``[viz]`` extra).
    **kwargs : dict
        The settings below (:func:`sipfbm.envs.config.make_config`):
    scenario : str, optional
        A scenario (name or TOML path): its rig, torque limit and fall limit become the defaults.
    params : Parameters or str or os.PathLike, optional
        The rig, or a Parameters TOML file (what ``sipfbm identify`` writes), model extensions
        included: default the scenario's rig, else Table 1's. Anything else, or a missing or
        invalid file, raises :class:`sipfbm.SettingsError` naming ``params``.
    sensors : Sensors or "scenario" or None
        Sensor model of the observation; None: the true state.
    control_dt : float
        Control period, s, 1 ms to 100 ms (default 10 ms).
    physics_dt : float
        RK4 step, s, at most 1 ms, dividing ``control_dt``.
    torque_limit : float, optional
        N m per unit of action: default the scenario's, else 1 N m.
    time_limit : float
        Episode length, s.
    fall_limit : float, optional
        rad (default the scenario's, 30 deg).
    init_tilt : float
        rad (default 3 deg).
    randomize : dict, optional
        Domain randomization ``{Parameters field: (low, high)}``, SI units, sampled at every reset
        from the env's generator (any field, the model extensions' too); ranges that make an
        invalid rig raise :class:`sipfbm.SettingsError`.
    delay : {0, 1}, optional
        Actuation delay, control periods: default the scenario's with ``sensors="scenario"``, else 0.

    Notes
    -----
    ``reset(options=...)`` takes ``knocks`` (a sequence of :class:`sipfbm.Knock` or their dicts, times
    from the start of the episode), ``randomize`` (ranges for this and later resets) and ``z0``
    (a start state, shape (8,)); any other key raises :class:`sipfbm.SettingsError`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise SettingsError(f"render_mode must be None or 'rgb_array', got {render_mode!r}", ("render_mode",))
        self.render_mode = render_mode
        self.config = config_of(kwargs)
        low, high = self.config.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (S.N_INPUT,), dtype=np.float32)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config.control_dt))}
        self._ranges = dict(self.config.randomize)
        self._work = _kernels.new_work()
        self._renderer = None
        self._set_params(self.config.params)
        self._z = np.array(S.PAPER_EQUILIBRIUM, dtype=float)
        self._knocks, self._arm = (), 0.0
        self._t, self._steps, self._done = 0.0, 0, True

    def _set_params(self, params) -> None:
        self.params = params
        self._p = params.as_array()
        self._x = np.array(params.extensions())
        self._extended = params.extended

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (Gymnasium's ``reset``).

        Parameters
        ----------
        seed : int, optional
            Seeds the env's generator (starts, randomization, noise).
        options : dict, optional
            ``knocks``, ``randomize``, ``z0``; see the class docstring.

        Returns
        -------
        tuple
            ``(observation, info)``.
        """
        super().reset(seed=seed)
        opts = check_options(options)
        if "randomize" in opts:
            self._ranges = check_ranges(self.config.params, opts["randomize"])
        self._set_params(sample_params(self.config, self._ranges, self.np_random))
        self._knocks = check_knocks(opts.get("knocks", ()))
        self._arm = knock_arm(self._knocks, self.params.lcp)
        self._z = self._initial_state()
        if "z0" in opts:
            self._z = _start(opts["z0"])
        self._t, self._steps, self._done = 0.0, 0, False
        self._held = np.zeros(S.N_INPUT)
        self._a = np.zeros(S.N_INPUT)
        self._y_prev, self._v = np.zeros((1, S.N_Q)), np.zeros((1, S.N_Q))
        return self._observe(first=True), {"t": 0.0, "stop": StopCode.OK.word}

    def step(self, action):
        """Apply ``action`` for one control period (Gymnasium's ``step``).

        Parameters
        ----------
        action : numpy.ndarray, shape (2,)
            Torques scaled to [-1, 1].

        Returns
        -------
        tuple
            ``(observation, reward, terminated, truncated, info)``.
        """
        if self._done:
            raise SettingsError("step() after the episode ended (or before reset()): call reset()", ("reset",))
        tau = check_action(action) * self.config.torque_limit
        if self.config.delay:
            tau, self._held = self._held, tau
        status = self._advance(tau)
        codes = np.zeros(1, dtype=np.int64)
        stop_rows(self._z[None], np.array([status]), self._p[None], BRANCH, self.config.fall_limit, SINGULARITY_LIMIT,
                  Q_BOUND, codes)
        self._steps += 1
        self._t = self._steps * self.config.control_dt
        terminated = bool(codes[0] != StopCode.OK)
        truncated = not terminated and self._steps >= self.config.max_steps
        self._done = terminated or truncated
        r = self._reward(tau)
        return self._observe(first=False), r, terminated, truncated, {"t": self._t,
                                                                       "stop": StopCode(int(codes[0])).word}

    def _advance(self, tau: np.ndarray) -> int:
        """Integrate one control period under ``tau`` and the knocks; the physics status.

        On a failed RK4 step the state is the one before that step (as :func:`sipfbm.engine.lockstep.step_lanes`).
        """
        cfg, n = self.config, self.config.substeps
        h = cfg.physics_dt
        force = np.zeros((n, 3))
        if self._knocks:
            force = force_schedule(self._knocks, self._t + h * np.arange(n), h)
        if self._extended:
            return self._advance_ext(tau, force)
        self._a = tau
        z, tau2 = self._z[None].copy(), tau[None]
        status = np.zeros(1, dtype=np.int64)
        if not np.any(force):
            _kernels.dynamics_rows(z, tau2, force[:1], self._arm, self._p, BRANCH, h, n, z, status, self._work)
        if np.any(force) or status[0] != StopCode.OK:  # step by step: knocks, or find the failing step
            z = self._z[None].copy()
            for k in range(n):
                _kernels.dynamics_rows(z, tau2, force[k:k + 1], self._arm, self._p, BRANCH, h, 1, z, status,
                                       self._work)
                if status[0] != StopCode.OK:
                    break
        self._z = z[0]
        return int(status[0])

    def _advance_ext(self, tau: np.ndarray, force: np.ndarray) -> int:
        """:meth:`_advance` of a rig with model extensions (:func:`sipfbm.envs._lanes.advance_row_ext`).

        Parameters
        ----------
        tau : numpy.ndarray, shape (2,)
            The command, held over the period, N m.
        force : numpy.ndarray, shape (substeps, 3)
            The knock force of each RK4 step, N.

        Returns
        -------
        int
            The physics status (the applied torque of the lag advanced when OK).
        """
        cfg = self.config
        z = np.empty(S.N_STATE)
        status = advance_row_ext(self._z, np.ascontiguousarray(tau, dtype=float), self._a, force, float(self._arm),
                                 self._p, self._x, BRANCH, (cfg.physics_dt, cfg.control_dt), z)
        self._z = z
        return int(status)

    @property
    def applied_torque(self) -> np.ndarray:
        """The torques the drives apply now, N m, shape (2,), a copy.

        The command of the last step (after the delay) trailed by the actuator lag ``T_act``:
        equal to it without a lag; zero at the start of an episode.
        """
        return np.array(self._a, dtype=float)

    def _initial_state(self) -> np.ndarray:
        """A start drawn from the env's generator (:func:`sipfbm.envs.config.initial_state`)."""
        return initial_state(self.config, self.np_random)

    def _reward(self, tau: np.ndarray) -> float:
        """The reward of the step that reached the current state under ``tau`` (N m)."""
        return float(reward(self.config, self._z, tau))

    def _observe(self, *, first: bool) -> np.ndarray:
        """The measured state (float32, clipped to the bounds)."""
        sens = self.config.sensors
        std = np.asarray(sens.noise_std)
        noise = (self.np_random.standard_normal(S.N_Q) * std)[None] if np.any(std) else np.zeros((1, S.N_Q))
        y = np.empty((1, S.N_STATE))
        measure_rows(self._z[None], sens.steps, noise, sens.velocity == "filtered", sens.alpha(self.config.control_dt),
                     self.config.control_dt, np.array([first]), self._y_prev, self._v, y)
        low, high = self.config.observation_bounds()
        return np.clip(y[0], low, high).astype(np.float32)

    @property
    def state(self) -> np.ndarray:
        """The true state, shape (8,), a copy (see :mod:`sipfbm.core.state`)."""
        return self._z.copy()

    def render(self):
        """An RGB image of the rig, shape (height, width, 3), uint8; None without ``render_mode``.

        Returns
        -------
        numpy.ndarray or None
        """
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode: pass render_mode='rgb_array' to make()")
            return None
        if self._renderer is None:
            self._renderer = _renderer(self.params)
        from sipfbm.model.dynamics import SIPFBM

        rho = SIPFBM(self.params, branch=BRANCH).full_coordinates(self._z)[:S.N_RHO]
        return self._renderer.render(rho)

    def close(self) -> None:
        """Free the renderer (if one was made)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _start(z0: Any) -> np.ndarray:
    """A start state from ``options["z0"]``: 8 finite numbers."""
    z = np.asarray(z0, dtype=float) if np.ndim(z0) == 1 else np.empty(0)
    if z.shape != (S.N_STATE,) or not np.all(np.isfinite(z)):
        raise SettingsError(f"options['z0'] must be 8 finite numbers ({', '.join(S.STATE_NAMES)}), got {z0!r}",
                            ("z0",))
    return z


class RenderPackageMissing(gymnasium.error.DependencyNotInstalled, MissingExtraError):
    """``render_mode='rgb_array'`` without the ``[viz]`` extra: Gymnasium's error and ``MissingExtraError``.

    Parameters
    ----------
    message : str
        One line: what is missing and ``pip install 'sipfbm[viz]'``.
    missing : str or None
        The missing distribution (``"mujoco"``), if known.
    """


def _renderer(params):
    """A :class:`sipfbm.viz.render.RigRenderer`, or a DependencyNotInstalled naming the extra.

    A missing package raises :class:`RenderPackageMissing` (also a ``MissingExtraError``); a renderer
    that does not work here (no OpenGL back end) Gymnasium's ``DependencyNotInstalled``.
    """
    from sipfbm.viz.deps import VizError

    try:
        from sipfbm.viz.render import RigRenderer

        return RigRenderer(params)
    except (ImportError, VizError) as exc:
        if isinstance(exc, MissingExtraError):  # viz.deps.MissingVizPackage: the message of every extra
            raise RenderPackageMissing(missing_message("render_mode='rgb_array'", exc.missing, "viz"),
                                       exc.missing) from exc
        message = f"render_mode='rgb_array' needs MuJoCo and an OpenGL back end: {install_hint('viz')} ({exc})"
        if isinstance(exc, ImportError):  # a failed import inside sipfbm.viz.render
            raise RenderPackageMissing(message, exc.name) from exc
        raise gymnasium.error.DependencyNotInstalled(message) from exc
