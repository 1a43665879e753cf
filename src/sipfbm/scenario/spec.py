"""Scenarios as data: TOML files describing a run (start, control, sensors, knocks).

The package ships ``paper-simulation``, ``paper-experiment`` and ``free-fall``
(``sipfbm scenarios`` lists them); a user's own file works the same way.

Keys (all optional but ``z0_deg``, which a tracking scenario may leave out)::

    description = "..."
    t_final = 5.0                    # s
    dt = "continuous" | 0.001        # s, sampling period of the controller
    method = "fast" | "reference"    # plant integrator for sampled control
    substeps = 1                     # RK4 steps per sample
    gains = "paper" | "lqr" | "dlqr" | "zero"
    controller = "ppo" | "nmpc" | "package.module:factory" | ...   # instead of gains (not both):
                                     # any controller of sipfbm.scenario.controllers
    tau_limit = 1.0                  # N m, torque saturation (default: none)
    delay = 0 | 1                    # actuation delay, samples
    fall_limit_deg = 30.0
    z0_deg = [q1, phi, theta, q2, dq1, dphi, dtheta, dq2]   # deg and deg/s
    [parameters]  ...                # any sipfbm.Parameters fields
    [sensors]     counts_per_rev = [..4], noise_std_deg = [..4], velocity = "true"|"filtered",
                  cutoff_hz = 50.0, seed = 0
    [[knocks]]    t = 6.0, duration = 0.02, force = [Fx, Fy], arm = 0.31 (optional, m)
    [reference]   kind = "circle", center_mm = [127, 127], radius_mm = 30, period = 4.0, ...
                  (a tracking run: see :mod:`sipfbm.tracking.config` for the keys)

A ``controller`` of the form ``package.module:factory`` would import and run that code: a
scenario is a data file, so it is refused unless the user allows it (``--allow-scenario-code``
on the command line, ``allow_code=True`` here). Naming the same controller on the command line
(``--controller package.module:factory``) needs no permission: the user typed it.

A ``controller`` other than the LQR family is sampled: a continuous scenario runs it at 1 ms ZOH
(:func:`with_controller`, which also runs a plan with TVLQR from the plan's start).

A scenario with a ``[reference]`` table is a tracking run: the controller follows the reference
(:func:`sipfbm.tracking.config.build_controller`), and its trajectory records the reference beside the state.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core.checks import real
from sipfbm.control.design import GAINS, design_controller
from sipfbm.scenario.disturbances import Knock
from sipfbm.core.errors import ParameterError, SettingsError, SipfbmError
from sipfbm.core.params import Parameters
from sipfbm.scenario.sensors import Sensors
from sipfbm.core.stops import FALL_LIMIT, MIN_FALL_LIMIT

_TOP_KEYS = {"description", "t_final", "dt", "method", "substeps", "gains", "controller", "tau_limit", "delay",
             "fall_limit_deg", "z0_deg", "parameters", "sensors", "knocks", "reference"}
_SENSOR_KEYS = {"counts_per_rev", "noise_std_deg", "velocity", "cutoff_hz", "seed"}
_KNOCK_KEYS = {"t", "duration", "force", "arm"}


class ScenarioError(SipfbmError, ValueError):
    """A scenario file or name is invalid; the message names the key."""


@dataclass(frozen=True)
class Scenario:
    """A run described as data. See the module docstring for the TOML keys.

    Attributes
    ----------
    name : str
        The scenario's name (a shipped name, or the path of its file).
    z0 : numpy.ndarray, shape (8,)
        Initial state, rad and rad/s, in the order of :mod:`sipfbm.core.state`
        (the file gives it in deg and deg/s as ``z0_deg``).
    t_final : float
        Duration, s.
    dt : float or None
        Sampling period of the controller, s; None for continuous control.
    method : {"fast", "reference"}
        Plant integrator for sampled control.
    substeps : int
        RK4 steps of the plant per sample (``method = "fast"``).
    gains : str
        Which controller, one of :data:`sipfbm.control.design.GAINS`.
    tau_limit : float or None
        Torque saturation, N m; None for none.
    delay : {0, 1}
        Actuation delay, samples.
    fall_limit : float
        A run stops when ``|phi|`` or ``|theta|`` exceeds this, rad (the file
        gives ``fall_limit_deg``).
    params : Parameters
        The rig's physical parameters.
    sensors : Sensors
        Sensor model (quantization, noise, velocity estimate).
    knocks : tuple of Knock
        Impulsive disturbances on the pendulum.
    description : str
        One line saying what the run shows.
    reference : ReferenceSpec or None
        The ``[reference]`` table of a tracking run (:class:`sipfbm.tracking.config.ReferenceSpec`); None otherwise.
    controller : str or None
        A controller of :mod:`sipfbm.scenario.controllers` (a built-in name or ``module:factory``) used
        instead of ``gains``; None: ``gains``.
    """

    name: str
    z0: np.ndarray
    t_final: float = 5.0
    dt: float | None = None
    method: str = "fast"
    substeps: int = 1
    gains: str = "paper"
    tau_limit: float | None = None
    delay: int = 0
    fall_limit: float = FALL_LIMIT
    params: Parameters = field(default_factory=Parameters)
    sensors: Sensors = field(default_factory=Sensors)
    knocks: tuple[Knock, ...] = ()
    description: str = ""
    reference: Any = None
    controller: str | None = None


def _number(data: dict, key: str, where: str, *, positive=False, integer=False, default=None,
            minimum=None, maximum=None):
    if key not in data:
        return default
    return real(data[key], f"{where}: key {key!r}", error=ScenarioError, positive=positive, integer=integer,
                minimum=minimum, maximum=maximum)


def _vector(data: dict, key: str, where: str, n: int):
    v = data.get(key)
    if not isinstance(v, list) or len(v) != n:
        text = repr(v)
        raise ScenarioError(f"{where}: key {key!r} must be a list of {n} finite numbers, got "
                            f"{text if len(text) <= 80 else text[:77] + '...'}")
    return [real(x, f"{where}: key {key!r}[{i}]", error=ScenarioError, maximum=1e12, minimum=-1e12)
            for i, x in enumerate(v)]


def _unknown(data: dict, allowed: set, where: str) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        raise ScenarioError(f"{where}: unknown key {extra[0]!r} (known: {', '.join(sorted(allowed))})")


def from_dict(data: dict[str, Any], name: str = "scenario", base_dir: str | Path | None = None, *,
              allow_code: bool = False) -> Scenario:
    """Build a :class:`Scenario` named ``name`` from ``data`` (parsed TOML), checking every key.

    Parameters
    ----------
    data : dict
        The parsed TOML document; its keys are those of the module docstring.
    name : str
        Name of the scenario, used in it and in every error message.
    base_dir : str or pathlib.Path, optional
        Directory that relative file names in the ``[reference]`` table are taken from (the
        scenario file's; default the working directory).
    allow_code : bool
        Accept a ``controller = "package.module:factory"`` (imported here, so its module's code runs);
        default False: refused, since a data file must not run code unless its user says so.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        An unknown, missing or invalid key, or code in ``controller`` without ``allow_code``; the message
        names it.
    """
    where = name
    _unknown(data, _TOP_KEYS, where)
    if "z0_deg" not in data and "reference" not in data:
        raise ScenarioError(f"{where}: missing key 'z0_deg' (initial state, deg and deg/s)")
    z0 = np.radians(_vector(data, "z0_deg", where, 8)) if "z0_deg" in data else None
    params = _parameters(data, where)
    reference = _reference(data, where, z0, params, base_dir)
    if z0 is None:
        z0 = _start_of(reference, params, where)
    t_final = _number(data, "t_final", where, positive=True,
                      default=5.0 if reference is None else _tracking_duration(reference))
    dt_raw = data.get("dt", "continuous")
    if dt_raw == "continuous":
        dt = None
    else:
        dt = _number(data, "dt", where, positive=True)
        if dt > t_final:
            raise ScenarioError(f"{where}: key 'dt' = {dt!r} s is longer than t_final = {t_final!r} s")
    method = data.get("method", "fast")
    if method not in ("fast", "reference"):
        raise ScenarioError(f"{where}: key 'method' must be 'fast' or 'reference', got {method!r}")
    gains = data.get("gains", "paper")
    if gains not in GAINS:
        raise ScenarioError(f"{where}: key 'gains' must be one of {', '.join(GAINS)}, got {gains!r}")
    controller = _controller_key(data, where, allow_code)
    delay = _number(data, "delay", where, integer=True, default=0)
    if delay not in (0, 1):
        raise ScenarioError(f"{where}: key 'delay' must be 0 or 1 (samples), got {delay!r}")
    if dt is None and delay:
        raise ScenarioError(f"{where}: key 'delay' needs a sampling period 'dt'")
    sensors = Sensors()
    if "sensors" in data:
        s = data["sensors"]
        if not isinstance(s, dict):
            raise ScenarioError(f"{where}: key 'sensors' must be a table")
        _unknown(s, _SENSOR_KEYS, f"{where}: [sensors]")
        if dt is None:
            raise ScenarioError(f"{where}: [sensors] needs a sampling period 'dt'")
        sw = f"{where}: [sensors]"
        counts = _vector(s, "counts_per_rev", sw, 4) if "counts_per_rev" in s else None
        noise = np.radians(_vector(s, "noise_std_deg", sw, 4)) if "noise_std_deg" in s else (0.0,) * 4
        seed = _number(s, "seed", sw, integer=True, default=0, minimum=0, maximum=2**63 - 1)
        try:
            sensors = Sensors(counts_per_rev=counts, noise_std=tuple(noise), velocity=s.get("velocity", "true"),
                              cutoff_hz=_number(s, "cutoff_hz", sw, positive=True, default=50.0), seed=seed)
        except SettingsError as exc:
            raise ScenarioError(f"{sw}: {exc}") from None
    knocks = []
    raw_knocks = data.get("knocks", [])
    if not isinstance(raw_knocks, list):
        raise ScenarioError(f"{where}: 'knocks' must be an array of tables ([[knocks]])")
    for i, k in enumerate(raw_knocks):
        kw = f"{where}: knocks[{i}]"
        if not isinstance(k, dict):
            raise ScenarioError(f"{kw} must be a table")
        _unknown(k, _KNOCK_KEYS, kw)
        for key in ("t", "duration", "force"):
            if key not in k:
                raise ScenarioError(f"{kw}: missing key {key!r}")
        try:
            knocks.append(Knock(t=_number(k, "t", kw), duration=_number(k, "duration", kw, positive=True),
                                force=tuple(_vector(k, "force", kw, 2)), arm=_number(k, "arm", kw, positive=True)))
        except SettingsError as exc:
            raise ScenarioError(f"{kw}: {exc}") from None
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{where}: key 'description' must be a string")
    return Scenario(
        name=name, z0=z0, t_final=float(t_final), dt=None if dt is None else float(dt), method=method,
        substeps=_number(data, "substeps", where, positive=True, integer=True, default=1), gains=gains,
        tau_limit=_number(data, "tau_limit", where, positive=True), delay=delay,
        fall_limit=math.radians(_number(data, "fall_limit_deg", where, default=30.0,
                                        minimum=math.degrees(MIN_FALL_LIMIT), maximum=180.0)),
        params=params, sensors=sensors, knocks=tuple(knocks), description=description, reference=reference,
        controller=controller,
    )


def _controller_key(data: dict, where: str, allow_code: bool) -> str | None:
    """The ``controller`` key, checked against the registry (a ``module:factory`` is imported here, if allowed)."""
    if "controller" not in data:
        return None
    from sipfbm.scenario.controllers import factory_of

    spec = data["controller"]
    if isinstance(spec, str) and ":" in spec and not allow_code:
        raise ScenarioError(f"{where}: key 'controller' = {spec!r} would import and run code from a data file; "
                            "refused (allow it with --allow-scenario-code, or allow_code=True in Python)")
    if "gains" in data:
        raise ScenarioError(f"{where}: give key 'gains' or key 'controller', not both")
    if "reference" in data:
        raise ScenarioError(f"{where}: key 'controller': a [reference] scenario runs its tracking controller")
    try:
        factory_of(data["controller"])
    except SettingsError as exc:
        raise ScenarioError(f"{where}: key 'controller': {exc}") from None
    return data["controller"]


def _parameters(data: dict, where: str) -> Parameters:
    try:
        return Parameters.from_dict(data.get("parameters", {}), source=f"{where}: [parameters]")
    except ParameterError as exc:
        raise ScenarioError(str(exc)) from None


def _reference(data: dict, where: str, z0, params: Parameters, base_dir):
    """The ``[reference]`` table as a :class:`~sipfbm.tracking.config.ReferenceSpec`, or None."""
    if "reference" not in data:
        return None
    from sipfbm.model import kinematics as kin
    from sipfbm.core.errors import KinematicsError
    from sipfbm.tracking.config import spec_from_table

    start_base = None
    if z0 is not None:
        try:
            start_base = kin.direct(z0[0], z0[3], params)
        except KinematicsError as exc:
            raise ScenarioError(f"{where}: key 'z0_deg': the start cannot be assembled: {exc}") from None
    return spec_from_table(data["reference"], f"{where}: [reference]", error=ScenarioError, start_base=start_base,
                           base_dir=None if base_dir is None else Path(base_dir))


def _start_of(spec, params: Parameters, where: str) -> np.ndarray:
    """Balanced at rest where the reference starts (a tracking scenario without ``z0_deg``)."""
    from sipfbm.model import kinematics as kin
    from sipfbm.core import state as S
    from sipfbm.core.errors import KinematicsError

    xb, yb = spec.reference.position(0.0)
    try:
        q1, q2 = kin.inverse(xb, yb, params)
    except KinematicsError as exc:
        raise ScenarioError(f"{where}: [reference]: its start is out of reach: {exc}") from None
    return S.upright_state(q1, q2)


def _tracking_duration(spec) -> float:
    from sipfbm.tracking.config import SETTLE_TIME

    return float(spec.reference.end + SETTLE_TIME)


def shipped() -> dict[str, str]:
    """The scenarios shipped with the package: name -> description."""
    out = {}
    for entry in sorted(resources.files(__package__ + ".shipped").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            name = entry.name[: -len(".toml")]
            out[name] = load(name).description
    return out


def shipped_text(name: str) -> str:
    """The TOML text of a shipped scenario, to start a file of one's own from.

    Parameters
    ----------
    name : str
        A shipped name (:func:`shipped` lists them).

    Returns
    -------
    str

    Raises
    ------
    ScenarioError
        No shipped scenario has that name (the message lists them).
    """
    names = list(shipped())
    if name not in names:
        raise ScenarioError(f"no shipped scenario is named {name!r}; the shipped ones: {', '.join(names)}")
    return (resources.files(__package__ + ".shipped") / f"{name}.toml").read_text(encoding="utf-8")


def load(name_or_path: str | Path, *, allow_code: bool = False) -> Scenario:
    """A shipped scenario by name, or a user's TOML file by path (``name_or_path``).

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A shipped name (``sipfbm scenarios`` lists them) or the path of a
        ``.toml`` file.
    allow_code : bool
        Accept a ``controller = "package.module:factory"`` in the file (see :func:`from_dict`).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unknown name, unreadable or malformed file, an invalid key, or code without ``allow_code``.
    """
    from sipfbm.core.tomlfiles import read_toml

    path = Path(name_or_path)
    shipped_dir = resources.files(__package__ + ".shipped")
    candidate = shipped_dir.joinpath(f"{name_or_path}.toml")
    if isinstance(name_or_path, str) and "/" not in name_or_path and not name_or_path.endswith(".toml") \
            and candidate.is_file():
        return from_dict(tomllib.loads(candidate.read_text(encoding="utf-8")), str(name_or_path))
    if path.suffix == ".toml" or path.exists():
        return from_dict(read_toml(path, ScenarioError, "scenario file"), str(path), base_dir=path.parent,
                         allow_code=allow_code)
    names = [e.name[:-5] for e in shipped_dir.iterdir() if e.name.endswith(".toml")]
    raise ScenarioError(f"unknown scenario {str(name_or_path)!r} (shipped: {', '.join(sorted(names))}; "
                        "or give the path of a .toml file)")


def controller_for(scenario: Scenario, gains: str | None = None):
    """The controller a scenario asks for (or ``gains`` instead of its own choice).

    Parameters
    ----------
    scenario : Scenario
    gains : str, optional
        Overrides ``scenario.gains``; see :func:`sipfbm.control.design_controller`
        (``dlqr`` is designed at the scenario's ``dt``, 1 ms if continuous).

    Returns
    -------
    controller
        An :class:`~sipfbm.control.LQRController`, or for a tracking scenario a
        :class:`~sipfbm.control.schedule.TrackingController` (an infeasible reference is refused with
        :class:`~sipfbm.tracking.references.InfeasibleReferenceError`, before any run). A scenario whose
        ``controller`` key names another controller gets that (:func:`with_controller`) when no ``gains``
        is given.
    """
    if gains is None and scenario.controller is not None and scenario.reference is None:
        return with_controller(scenario).controller
    if scenario.reference is not None:
        from sipfbm.tracking.config import build_controller

        return build_controller(scenario.reference, scenario.params, gains=gains or scenario.gains, dt=scenario.dt,
                                tau_limit=scenario.tau_limit)
    try:
        return design_controller(gains or scenario.gains, scenario.params, scenario.dt, scenario.tau_limit)
    except SettingsError as exc:
        raise ScenarioError(str(exc)) from None


def run(scenario: Scenario, *, gains: str | None = None, t_final: float | None = None, controller=None,
        z_eq=None):
    """Simulate a scenario; returns the :class:`~sipfbm.sim.trajectory.Trajectory`.

    Parameters
    ----------
    scenario : Scenario
        The run to simulate.
    gains : str, optional
        Overrides the scenario's choice of controller (see :func:`controller_for`).
    t_final : float, optional
        Overrides the scenario's duration, s.
    controller : object, optional
        The controller to use, already built by :func:`controller_for` (e.g. to refuse an infeasible
        reference before preparing outputs); default: chosen here (:func:`with_controller`).
    z_eq : array_like, shape (8,), optional
        The state the run's errors are measured against (e.g. a plan's goal, :attr:`Controlled.z_eq`);
        default the scenario's equilibrium.

    Returns
    -------
    Trajectory
        The run, with ``meta`` naming the scenario, its gains and description.

    Raises
    ------
    ScenarioError
        If the scenario's start cannot be assembled (unreachable or singular).
    """
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.core.errors import KinematicsError
    from sipfbm.model.dynamics import check_start
    from sipfbm.sim.simulation import simulate

    model = SIPFBM(scenario.params)
    if controller is None:
        chosen = with_controller(scenario, gains=gains)
        scenario, controller = chosen.scenario, chosen.controller
    if t_final is not None and not (math.isfinite(t_final) and t_final > 0):
        raise ScenarioError(f"t_final must be a positive number of seconds, got {t_final!r}")
    try:
        check_start(model, scenario.z0)
    except KinematicsError as exc:
        raise ScenarioError(f"{scenario.name}: key 'z0_deg': the start cannot be assembled: {exc}") from None
    traj = simulate(model, controller, scenario.z0, t_final or scenario.t_final, scenario.dt,
                    sensors=scenario.sensors, delay=scenario.delay, knocks=scenario.knocks,
                    fall_limit=scenario.fall_limit, method=scenario.method, substeps=scenario.substeps)
    traj.meta.update({"scenario": scenario.name, "gains": gains or scenario.gains,
                      "description": scenario.description})
    if z_eq is not None:
        traj.z_eq = np.array(z_eq, dtype=float)
    if scenario.reference is not None:
        from sipfbm.control.schedule import describe

        traj.reference = scenario.reference.reference.position(traj.t)
        end = scenario.reference.reference.end + 1.0
        traj.z_eq = np.array(controller.plan.at(end)[0])  # errors against where the reference ends
        traj.meta.update({"reference": scenario.reference.describe(), "tracking": describe(controller)})
    return traj


#: After a plan's end, a scenario run with the plan lasts at least this long (holding the goal), s.
PLAN_HOLD = 1.0
#: The sampling period of a sampled controller in a continuous scenario, s.
SAMPLED_DT = 1e-3


@dataclass(frozen=True)
class Controlled:
    """A scenario as it will run with its chosen controller (:func:`with_controller`).

    Attributes
    ----------
    scenario : Scenario
        The scenario, moved to a plan's start and sampled where the controller needs it.
    controller : object
        ``reset()`` and ``__call__(t, y) -> tau``.
    name : str
        What runs: the spec (``"paper"``, ``"ppo"``, ``"pkg.mod:factory"``) or ``"plan + TVLQR"``.
    plan : Plan or None
        The plan executed, if any.
    note : str
        How the scenario was changed for the controller ("" if it was not).
    """

    scenario: Scenario
    controller: Any
    name: str
    plan: Any = None
    note: str = ""

    @property
    def z_eq(self) -> np.ndarray | None:
        """Where the run should end: the plan's goal state (None: the scenario's usual equilibrium)."""
        return None if self.plan is None else np.array(self.plan.z[-1])

    def extra(self, t, z, tau) -> dict[str, Any]:
        """The summary's lines about the controller: its name, its own ``summary()``, the plan's execution.

        Parameters
        ----------
        t : numpy.ndarray, shape (n,)
            Times of the run, s.
        z : numpy.ndarray, shape (n, 8)
            States of the run (true or measured).
        tau : numpy.ndarray, shape (n, 2)
            Torques, N m.

        Returns
        -------
        dict
            ``controller``, and ``controller_summary`` and ``plan`` where they exist.
        """
        from sipfbm.scenario.controllers import summary_of

        out: dict[str, Any] = {"controller": self.name}
        own = summary_of(self.controller)
        if own is not None:
            out["controller_summary"] = own
        if self.plan is not None:
            from sipfbm.optimal.execute import report

            out["plan"] = report(self.plan, t, z, tau, self.scenario.params)
        if callable(getattr(self.controller, "estimation_error", None)):  # an estimator and the true states
            out["estimation_rms"] = self.controller.estimation_error(z)
        if self.note:
            out["controller_note"] = self.note
        return out


class _Clipped:
    """A controller's torque clipped to ``+-tau_limit`` (a scenario's saturation), its ``summary()`` kept."""

    def __init__(self, controller, tau_limit: float) -> None:
        self.controller, self.tau_limit = controller, float(tau_limit)

    def reset(self) -> None:
        self.controller.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(self.controller(t, y), dtype=float), -self.tau_limit, self.tau_limit)


def with_controller(scenario: Scenario, *, gains: str | None = None, controller: str | None = None,
                    plan=None) -> Controlled:
    """The one place that chooses what a scenario runs: ``gains``, a registry ``controller``, or a ``plan``.

    Precedence: a ``plan`` (TVLQR along it), else ``controller`` or ``gains`` (not both), else the
    scenario's ``controller`` key, else its ``gains``. The LQR family is designed as
    :func:`controller_for` always did; any other controller is built by
    :func:`sipfbm.scenario.controllers.build` for the scenario's rig at its ``dt`` (a continuous scenario is
    run at :data:`SAMPLED_DT` ZOH instead, and :attr:`Controlled.note` says so), clipped to the
    scenario's ``tau_limit``. A plan is checked against the scenario's rig, the run starts at the
    plan's start state and lasts at least the plan plus :data:`PLAN_HOLD`.

    Parameters
    ----------
    scenario : Scenario
    gains : str, optional
        One of :data:`sipfbm.control.design.GAINS`.
    controller : str, optional
        A built-in name or ``module:factory`` (:mod:`sipfbm.scenario.controllers`).
    plan : str, pathlib.Path or Plan, optional
        A plan written by ``sipfbm plan`` (needs CasADi to run).

    Returns
    -------
    Controlled

    Raises
    ------
    ControllerError
        Both ``gains`` and ``controller``, an unknown controller, a failing factory (settings ``gains``,
        ``controller``).
    SettingsError
        A plan with ``gains`` or ``controller``, a file that is not a plan, or a plan for another rig
        (settings ``plan``); a tracking scenario with a controller or a plan.
    ScenarioError
        A bad design for the scenario.
    """
    import sipfbm.scenario.controllers as registry

    spec = registry.choose(gains, controller, plan=plan)
    check_tracking(scenario, spec, plan)
    if scenario.reference is not None:
        return Controlled(scenario, controller_for(scenario, spec), spec or scenario.gains)
    if plan is not None:
        return _with_plan(scenario, plan)
    spec = spec or scenario.controller or scenario.gains
    if registry.is_gains(spec):
        return Controlled(scenario, controller_for(scenario, spec), spec)
    note = ""
    if scenario.dt is None:
        scenario = _replace(scenario, dt=SAMPLED_DT)
        note = f"the scenario is continuous; {spec!r} runs sampled at {SAMPLED_DT:g} s ZOH"
    built = registry.build(spec, scenario.params, scenario.dt)
    if scenario.tau_limit is not None:
        built = _Clipped(built, scenario.tau_limit)
    return Controlled(scenario, built, spec, note=note)


def estimated(chosen: Controlled, estimator: str | None) -> Controlled:
    """``chosen`` with its controller fed a state estimator (:mod:`sipfbm.estimation`), or ``chosen`` for None.

    The estimator runs at the scenario's sampling period on its sensors, with its rig and actuation
    delay; a continuous scenario is run sampled at :data:`SAMPLED_DT` instead (the note says so).

    Parameters
    ----------
    chosen : Controlled
        From :func:`with_controller`.
    estimator : {"filter", "kalman", "ekf"} or None
        :data:`sipfbm.estimation.ESTIMATORS`.

    Returns
    -------
    Controlled

    Raises
    ------
    SettingsError
        An unknown estimator (settings ``estimator``), or a controller that does not run every sample.
    """
    if estimator is None:
        return chosen
    from sipfbm.estimation import with_estimator

    scenario, note = chosen.scenario, chosen.note
    if scenario.dt is None:
        scenario = _replace(scenario, dt=SAMPLED_DT)
        note = note or f"the scenario is continuous; the estimator and its controller run at {SAMPLED_DT:g} s ZOH"
    controller = with_estimator(chosen.controller, estimator, scenario.params, scenario.dt, scenario.sensors,
                                delay=scenario.delay)
    import dataclasses

    return dataclasses.replace(chosen, scenario=scenario, controller=controller, name=f"{chosen.name} + {estimator}",
                               note=note)


def check_tracking(scenario: Scenario, spec: str | None, plan=None) -> None:
    """Refuse a controller other than the LQR family, or a plan, for a tracking scenario.

    Parameters
    ----------
    scenario : Scenario
    spec : str or None
        The controller asked for.
    plan : object, optional
        A plan asked for.

    Raises
    ------
    SettingsError
        Naming ``plan`` or ``controller``: a scenario with a ``[reference]`` runs its tracking controller.
    """
    from sipfbm.scenario.controllers import is_gains

    if scenario.reference is not None and (plan is not None or not (spec is None or is_gains(spec))):
        raise SettingsError(f"{scenario.name} is a tracking scenario ([reference]): it runs its tracking "
                            "controller, with gains at most", ("plan" if plan is not None else "controller",))


def _replace(scenario: Scenario, **changes) -> Scenario:
    import dataclasses

    return dataclasses.replace(scenario, **changes)


def _with_plan(scenario: Scenario, plan) -> Controlled:
    """TVLQR along ``plan`` from its start, the scenario sampled and long enough."""
    from sipfbm.optimal.execute import check_plan, load_plan, plan_controller

    plan = load_plan(plan, scenario.params) if isinstance(plan, (str, Path)) else check_plan(plan, scenario.params)
    dt = SAMPLED_DT if scenario.dt is None else scenario.dt
    moved = _replace(scenario, z0=np.array(plan.z[0]), dt=dt, t_final=max(scenario.t_final, plan.duration + PLAN_HOLD))
    note = "" if scenario.dt is not None else f"the scenario is continuous; the plan runs at {dt:g} s ZOH"
    return Controlled(moved, plan_controller(plan, dt, scenario.tau_limit), "plan + TVLQR", plan=plan, note=note)
