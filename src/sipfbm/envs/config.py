"""What a balance environment is: its rig, periods, limits, sensors, reward and start; shared by the
single and the vectorised environment so that both follow one rule.

The reward of a step is shaped like the LQR cost of :data:`sipfbm.PAPER_Q`, :data:`sipfbm.PAPER_G`:

.. math::

    c = e^T Q e + \\tau^T G \\tau, \\quad e = z - z_{eq}, \\qquad
    r = 1 - \\min(c / c_{ref}, 1), \\quad c_{ref} = Q_{\\phi\\phi}\\, \\phi_{max}^2

with ``z`` the true state after the step, ``tau`` the torques held over the step (N m: the
command after the delay; with an actuator lag ``T_act`` the applied torque trails it) and
``phi_max`` the fall limit: r is in [0, 1], 1 at the upright equilibrium with no
torque, 0 for a cost as large as a tilt at the fall limit (finite everywhere).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import is_real
from sipfbm.control.lqr import PAPER_G, PAPER_Q
from sipfbm.scenario.disturbances import Knock
from sipfbm.core.errors import ParameterError, SettingsError
from sipfbm.core.params import EXTENSION_NAMES, PARAM_NAMES, Parameters
from sipfbm.scenario.sensors import Sensors
from sipfbm.core.stops import FALL_LIMIT
from sipfbm.envs._rows import reward_rows

#: Torque limit when neither the caller nor the scenario gives one, N m (the rig supervisor's default).
DEFAULT_TORQUE_LIMIT = 1.0
#: Largest physics step, s.
MAX_PHYSICS_DT = 1e-3
#: Smallest and largest control period, s.
MIN_CONTROL_DT, MAX_CONTROL_DT = 1e-3, 0.1
#: Bound of the observed q1 and q2, rad: the base angles stay in (-2 pi, 2 pi) or the episode ends.
Q_BOUND = 2.0 * math.pi
#: Bound of the observed rates, rad/s (observations are clipped to it; Gymnasium wants finite bounds).
RATE_BOUND = 100.0
_EQUILIBRIUM = np.array(S.PAPER_EQUILIBRIUM, dtype=float)
_COLUMN = {name: j for j, name in enumerate(PARAM_NAMES)}
_EXT_COLUMN = {name: j for j, name in enumerate(EXTENSION_NAMES + ("v_s",))}
#: Keys of ``reset(options=...)``.
RESET_OPTIONS = ("knocks", "randomize", "z0")


def _positive(value: Any, name: str, lo: float, hi: float) -> float:
    if not (is_real(value) and lo <= value <= hi):
        raise SettingsError(f"{name} must be a number from {lo:g} to {hi:g}, got {value!r}", (name,))
    return float(value)


@dataclass(frozen=True)
class EnvConfig:
    """Settings of a balance environment, validated once.

    Attributes
    ----------
    params : Parameters
        The nominal rig (Table 1, the scenario's, or the one given as ``params=``), model
        extensions (friction, rotor inertia, actuator lag) included.
    control_dt : float
        Control period, s, from 1 ms to 100 ms (default 10 ms).
    physics_dt : float
        RK4 step of the plant, s, at most 1 ms; ``control_dt`` must be a whole multiple of it.
    torque_limit : float
        The torque of an action of 1, N m (action ``a`` applies ``torque_limit * a``).
    time_limit : float
        Episode length, s; the episode is truncated there.
    fall_limit : float
        Largest ``|phi|``, ``|theta|``, rad; terminated beyond.
    init_tilt : float
        The start's phi and theta are uniform in ``[-init_tilt, init_tilt]``, rad.
    sensors : Sensors
        Sensor model of the observation (its ``seed`` is unused: noise comes from the env's generator).
    randomize : dict
        ``{Parameters field: (low, high)}``, SI units: each sampled uniformly at every reset (the
        model extensions' fields too).
    delay : {0, 1}
        Actuation delay, control periods: with 1, a step applies the previous step's action
        (zero torque on the first step of an episode).
    """

    params: Parameters = field(default_factory=Parameters)
    control_dt: float = 0.01
    physics_dt: float = 0.001
    torque_limit: float = DEFAULT_TORQUE_LIMIT
    time_limit: float = 5.0
    fall_limit: float = FALL_LIMIT
    init_tilt: float = math.radians(3.0)
    sensors: Sensors = field(default_factory=Sensors)
    randomize: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    delay: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.params, Parameters):
            raise SettingsError(f"params must be a Parameters, got {self.params!r}", ("params",))
        if not isinstance(self.sensors, Sensors):
            raise SettingsError(f"sensors must be a Sensors, got {self.sensors!r}", ("sensors",))
        cdt = _positive(self.control_dt, "control_dt", MIN_CONTROL_DT, MAX_CONTROL_DT)
        pdt = _positive(self.physics_dt, "physics_dt", 1e-6, MAX_PHYSICS_DT)
        if abs(cdt / pdt - round(cdt / pdt)) > 1e-9 * cdt / pdt:
            raise SettingsError(f"control_dt ({cdt:g} s) must be a whole multiple of physics_dt ({pdt:g} s)",
                                ("control_dt", "physics_dt"))
        object.__setattr__(self, "control_dt", cdt)
        object.__setattr__(self, "physics_dt", cdt / round(cdt / pdt))
        object.__setattr__(self, "torque_limit", _positive(self.torque_limit, "torque_limit", 1e-6, 1e3))
        object.__setattr__(self, "time_limit", _positive(self.time_limit, "time_limit", cdt, 1e6))
        object.__setattr__(self, "fall_limit", _positive(self.fall_limit, "fall_limit", 1e-4, math.pi / 2))
        object.__setattr__(self, "init_tilt", _positive(self.init_tilt, "init_tilt", 0.0, self.fall_limit))
        object.__setattr__(self, "randomize", check_ranges(self.params, self.randomize))
        if not (isinstance(self.delay, int) and not isinstance(self.delay, bool) and self.delay in (0, 1)):
            raise SettingsError(f"delay must be 0 or 1 control periods, got {self.delay!r}", ("delay",))

    @property
    def substeps(self) -> int:
        """RK4 steps per control period."""
        return round(self.control_dt / self.physics_dt)

    @property
    def max_steps(self) -> int:
        """Control steps of an episode before truncation."""
        return int(math.floor(self.time_limit / self.control_dt + 1e-9))

    @property
    def cost_ref(self) -> float:
        """The cost of a tilt at the fall limit, the cost of a zero reward."""
        return float(PAPER_Q[S.PHI, S.PHI] * self.fall_limit**2)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the observation (float32), see :class:`sipfbm.envs.BalanceEnv`'s table.

        Returns
        -------
        tuple of numpy.ndarray
            ``(low, high)``, shape (8,) each.
        """
        high = np.full(S.N_STATE, RATE_BOUND, dtype=np.float32)
        high[[S.Q1, S.Q2]] = Q_BOUND
        high[[S.PHI, S.THETA]] = math.pi / 2
        return -high, high


def check_ranges(params: Parameters, ranges: Any) -> dict[str, tuple[float, float]]:
    """Validate domain-randomization ranges: known fields, finite ``low <= high``, a valid rig at both ends.

    Parameters
    ----------
    params : Parameters
        The nominal rig (fields not randomized keep its values).
    ranges : Mapping
        ``{field: (low, high)}``, SI units.

    Returns
    -------
    dict
        The ranges as floats.

    Raises
    ------
    SettingsError
        Not a mapping, an unknown field, a range that is not two finite numbers in order;
        or a rig that is invalid somewhere in the box of the ranges (``exc.settings`` names ``randomize``).
    """
    if not isinstance(ranges, Mapping):
        raise SettingsError(f"randomize must be a mapping {{field: (low, high)}}, got {ranges!r}", ("randomize",))
    names = {f.name for f in fields(Parameters)}
    out = {}
    for name, rng in ranges.items():
        if name not in names:
            raise SettingsError(f"randomize: unknown Parameters field {name!r}", ("randomize",))
        try:
            lo, hi = rng
        except (TypeError, ValueError):
            lo = hi = None
        if not (is_real(lo) and is_real(hi) and lo <= hi):
            raise SettingsError(f"randomize[{name!r}] must be (low, high), finite with low <= high, got {rng!r}",
                                ("randomize",))
        out[str(name)] = (float(lo), float(hi))
    # Parameters bounds each field alone and asks lc_i <= L: a rig valid at these four corners is
    # valid in the whole box (all low, all high, and L at one end with the rest at the other).
    corners = {"low": lambda k: 0, "high": lambda k: 1, "low L, the rest high": lambda k: 0 if k == "L" else 1,
               "high L, the rest low": lambda k: 1 if k == "L" else 0}
    for where, end in corners.items():
        try:
            params.replace(**{k: v[end(k)] for k, v in out.items()})
        except ParameterError as exc:
            raise SettingsError(f"randomize: the rig at the corner of the ranges with {where} is invalid: {exc}",
                                ("randomize",)) from exc
    return out


def sample_params(config: EnvConfig, ranges: Mapping[str, tuple[float, float]], rng: np.random.Generator):
    """The rig of an episode: the nominal one with each randomized field drawn uniformly.

    Parameters
    ----------
    config : EnvConfig
        The environment's settings.
    ranges : Mapping
        Validated ranges (:func:`check_ranges`); empty: the nominal rig, and nothing is drawn.
    rng : numpy.random.Generator
        The environment's generator.

    Returns
    -------
    Parameters
    """
    if not ranges:
        return config.params
    return config.params.replace(**{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()})


def sample_rig_arrays(ranges: Mapping[str, tuple[float, float]], rng: np.random.Generator, nominal: np.ndarray,
                      nominal_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p.as_array(), p.extensions())`` of ``p = sample_params(config, ranges, rng)`` without building ``p``.

    The vector env's resets. The same draws in the same order; no validation, which
    :func:`check_ranges` has done for the whole box of the ranges.

    Parameters
    ----------
    ranges : Mapping
        Validated ranges (:func:`check_ranges`).
    rng : numpy.random.Generator
        The environment's generator.
    nominal : numpy.ndarray, shape (18,)
        ``config.params.as_array()``.
    nominal_x : numpy.ndarray, shape (16,)
        ``numpy.array(config.params.extensions())``.

    Returns
    -------
    tuple of numpy.ndarray
        The parameters, shape (18,) (SI units, :data:`sipfbm.core.params.PARAM_NAMES`), and the
        extensions, shape (16,) (:data:`sipfbm.core.params.EXTENSION_NAMES`, then ``v_s``).
    """
    row, xrow = nominal.copy(), nominal_x.copy()
    for name, (lo, hi) in ranges.items():
        value = float(rng.uniform(lo, hi))
        if name in _COLUMN:
            row[_COLUMN[name]] = value
        else:
            xrow[_EXT_COLUMN[name]] = value
    return row, xrow


def extended_rig(params: Parameters, ranges: Mapping[str, tuple[float, float]]) -> bool:
    """Whether a rig drawn from ``ranges`` around ``params`` can have a model extension.

    Parameters
    ----------
    params : Parameters
        The nominal rig.
    ranges : Mapping
        Validated ranges (:func:`check_ranges`).

    Returns
    -------
    bool
        ``params.extended``, or a randomized extension field (friction, rotors, lag) whose range
        reaches above 0 (``v_s`` alone extends nothing).
    """
    return params.extended or any(name in EXTENSION_NAMES and hi > 0.0 for name, (_, hi) in ranges.items())


def initial_state(config: EnvConfig, rng: np.random.Generator) -> np.ndarray:
    """A start: the paper's equilibrium with phi and theta uniform in ``[-init_tilt, init_tilt]``.

    Parameters
    ----------
    config : EnvConfig
        The environment's settings.
    rng : numpy.random.Generator
        The environment's generator (two draws).

    Returns
    -------
    numpy.ndarray, shape (8,)
    """
    z = _EQUILIBRIUM.copy()
    z[S.PHI], z[S.THETA] = rng.uniform(-config.init_tilt, config.init_tilt, size=2)
    return z


def check_knocks(knocks: Any) -> tuple[Knock, ...]:
    """Knocks of an episode from ``Knock`` objects or their dicts (:meth:`Knock.from_dict`).

    Parameters
    ----------
    knocks : sequence of Knock or dict

    Returns
    -------
    tuple of Knock

    Raises
    ------
    SettingsError
        Not a sequence, or an invalid knock.
    """
    if isinstance(knocks, (str, bytes, Mapping)) or not hasattr(knocks, "__iter__"):
        raise SettingsError(f"knocks must be a sequence of Knock (or their dicts), got {knocks!r}", ("knocks",))
    return tuple(k if isinstance(k, Knock) else Knock.from_dict(k) for k in knocks)


def check_options(options: Any) -> dict[str, Any]:
    """The options of ``reset``: None or a dict with keys of :data:`RESET_OPTIONS` only.

    Parameters
    ----------
    options : dict or None

    Returns
    -------
    dict

    Raises
    ------
    SettingsError
        Not a dict, or an unknown key.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise SettingsError(f"options must be a dict or None, got {options!r}", ("options",))
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise SettingsError(f"unknown reset option(s) {unknown}; known: {', '.join(RESET_OPTIONS)}", ("options",))
    return dict(options)


def check_action(action: Any, n: int | None = None, *, clip: bool = True) -> np.ndarray:
    """The action(s) as float64 in [-1, 1]: shape (2,) (or (n, 2)), a floating dtype, finite.

    Finite values outside [-1, 1] are clipped (the torque saturates).

    Parameters
    ----------
    action : array_like
    n : int, optional
        Number of environments of a vectorised action; None for one.
    clip : bool
        Clip to [-1, 1] here (False: the caller's compiled step clips; the values are returned as float64).

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    StateError
        Wrong shape, a non-floating dtype, or a NaN/inf entry.
    """
    from sipfbm.core.errors import StateError

    a = np.asarray(action)
    shape = (S.N_INPUT,) if n is None else (n, S.N_INPUT)
    if a.shape != shape:
        raise StateError(f"action must have shape {shape} (tau1, tau2 scaled to [-1, 1]), got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.floating):
        raise StateError(f"action must be floating point (float32 or float64), got dtype {a.dtype}")
    a = a.astype(np.float64, order="C")  # a writable C-ordered copy: one type for the compiled step
    if not np.isfinite(a).all():
        raise StateError(f"action must be finite, got {a.tolist()}")
    return np.clip(a, -1.0, 1.0) if clip else a


def reward(config: EnvConfig, z: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The reward of the module docstring, for a state (8,) or states (N, 8) and their torques.

    Parameters
    ----------
    config : EnvConfig
        The environment's settings.
    z : numpy.ndarray, shape (8,) or (N, 8)
        True states after the step.
    tau : numpy.ndarray, shape (2,) or (N, 2)
        Applied torques, N m.

    Returns
    -------
    numpy.ndarray
        Rewards in [0, 1] (0 where the cost is not finite).
    """
    single = np.ndim(z) == 1
    zz, tt = np.atleast_2d(np.asarray(z, dtype=float)), np.atleast_2d(np.asarray(tau, dtype=float))
    out = np.empty(zz.shape[0])
    reward_rows(zz, tt, np.asarray(S.PAPER_EQUILIBRIUM, dtype=float), PAPER_Q, PAPER_G, config.cost_ref, out)
    return out[0] if single else out


def config_of(options: Mapping[str, Any]) -> EnvConfig:
    """:func:`make_config` of an environment's keyword options, an unknown one refused by name.

    Parameters
    ----------
    options : mapping
        The options given to ``gymnasium.make`` (or an environment's constructor).

    Returns
    -------
    EnvConfig

    Raises
    ------
    SettingsError
        ``unknown option 'foo' (the options are: scenario, sensors, ...)``, or as :func:`make_config`.
    """
    import inspect

    known = list(inspect.signature(make_config).parameters)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise SettingsError(f"unknown option {unknown[0]!r} (the options are: {', '.join(known)})", (unknown[0],))
    return make_config(**options)


def make_config(*, scenario: str | None = None, params: Any = None, sensors: Any = None,
                control_dt: float = 0.01, physics_dt: float = 0.001, torque_limit: float | None = None,
                time_limit: float = 5.0, fall_limit: float | None = None, init_tilt: float = math.radians(3.0),
                randomize: Mapping[str, tuple[float, float]] | None = None, delay: int | None = None) -> EnvConfig:
    """The settings of an environment from its keyword arguments (see :class:`sipfbm.envs.BalanceEnv`).

    Parameters
    ----------
    scenario : str, optional
        A shipped scenario's name or a TOML file: its rig, torque limit and fall limit become the defaults.
    params : Parameters or str or os.PathLike, optional
        The rig, or a Parameters TOML file (:meth:`sipfbm.Parameters.from_toml`, what ``sipfbm identify``
        writes); model extensions included. Default the scenario's rig, else Table 1's.
    sensors : Sensors or "scenario" or None
        The observation's sensor model: None, exact; ``"scenario"``, the scenario's.
    control_dt : float
        Control period, s.
    physics_dt : float
        RK4 step, s.
    torque_limit : float, optional
        N m per unit of action; default the scenario's, else :data:`DEFAULT_TORQUE_LIMIT`.
    time_limit : float
        Episode length, s.
    fall_limit : float, optional
        rad; default the scenario's, else :data:`sipfbm.core.stops.FALL_LIMIT`.
    init_tilt : float
        Half-width of the start's phi and theta, rad.
    randomize : Mapping, optional
        ``{Parameters field: (low, high)}``.
    delay : {0, 1}, optional
        Actuation delay, control periods; default the scenario's with ``sensors="scenario"``, else 0.

    Returns
    -------
    EnvConfig

    Raises
    ------
    SettingsError
        An invalid option (``exc.settings`` names it): e.g. ``params`` neither a Parameters nor a
        readable, valid Parameters TOML file.
    """
    rig, tau, fall, sens, lag = Parameters(), None, FALL_LIMIT, Sensors(), 0
    if scenario is not None:
        from sipfbm.scenario.spec import load

        sc = load(scenario)
        rig, tau, fall, sens, lag = sc.params, sc.tau_limit, sc.fall_limit, sc.sensors, sc.delay
    if params is not None:
        rig = params_of(params)
    if sensors is None:
        sens, lag = Sensors(), 0
    elif not (isinstance(sensors, str) and sensors == "scenario"):
        sens, lag = sensors, 0
    elif scenario is None:
        raise SettingsError("sensors='scenario' needs a scenario", ("sensors",))
    return EnvConfig(params=rig, control_dt=control_dt, physics_dt=physics_dt,
                     torque_limit=torque_limit if torque_limit is not None else (tau or DEFAULT_TORQUE_LIMIT),
                     time_limit=time_limit, fall_limit=fall if fall_limit is None else fall_limit,
                     init_tilt=init_tilt, sensors=sens, randomize={} if randomize is None else randomize,
                     delay=lag if delay is None else delay)


def params_of(value: Any) -> Parameters:
    """The rig of the ``params=`` option: a Parameters, or the Parameters TOML file at a path.

    Parameters
    ----------
    value : Parameters or str or os.PathLike
        The rig, or its file (:meth:`sipfbm.Parameters.from_toml`: ``name = value`` pairs, SI units,
        at top level or in a ``[parameters]`` table).

    Returns
    -------
    Parameters

    Raises
    ------
    SettingsError
        Another type, or a file that is missing, unreadable or holds an invalid rig (``exc.settings``
        is ``("params",)``; the message names the file and the field).
    """
    if isinstance(value, Parameters):
        return value
    if not isinstance(value, (str, os.PathLike)):
        raise SettingsError(f"params must be a sipfbm.Parameters or the path of a Parameters TOML file, "
                            f"got {value!r}", ("params",))
    try:
        return Parameters.from_toml(value)
    except ParameterError as exc:
        raise SettingsError(f"params: {exc}", ("params",)) from None
