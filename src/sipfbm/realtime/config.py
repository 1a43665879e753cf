"""One real-time run, described as data: checked once, and the one place that builds its pieces.

:class:`RunConfig` holds every setting of ``sipfbm run`` in SI units, refuses a
bad one with a :class:`~sipfbm.core.errors.SettingsError` naming the field, derives
the supervisor's limits and the controller, builds the plant, opens the log,
and writes the run's description (the ``LOG.json`` beside the log).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sipfbm.core.checks import is_real
from sipfbm.control.design import GAINS, design_controller
from sipfbm.scenario.disturbances import knock_arm
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.scenario.spec import Scenario
from sipfbm.core.outputs import OutputError, check_replaceable
from sipfbm.core.columns import sidecar_path
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import check_spin, check_timing
from sipfbm.realtime.supervisor import DEFAULT_TRACKING_LIMIT, Limits, Supervisor

#: Longest watchdog accepted, s: beyond it a silent plant or a stuck loop would go unnoticed for minutes.
MAX_WATCHDOG_S = 10.0
#: Longest spin before a deadline, s: the longest period (a spin of at least the period never sleeps).
MAX_SPIN_S = 1.0
#: The plants a run can drive.
PLANTS = ("sim", "comedi")
#: A reading is waited for at most this share of the period (the loop's read timeout is
#: ``min(watchdog, READ_TIMEOUT_SHARE x period)``): the rest of the period is the cycle's.
READ_TIMEOUT_SHARE = 0.8


def _positive(value: Any, name: str, unit: str) -> None:
    if not (is_real(value) and value > 0):
        raise SettingsError(f"{name} must be a positive number of {unit}, got {value!r}", (name,))


def _non_negative(value: Any) -> bool:
    return is_real(value) and value >= 0


@dataclass(frozen=True)
class RunConfig:
    """Everything a real-time run needs, in SI units; checked when made.

    Attributes
    ----------
    scenario : Scenario
        Start, encoders and knocks of the simulated rig, and the rig's parameters.
    plant : {"sim", "comedi"}
        A simulated rig in its own process, or a Sensoray 626 board.
    duration_s, period_s : float
        Length of the run and sampling period, s.
    gains : {"paper", "lqr", "dlqr", "zero"}
        The controller (see :func:`sipfbm.control.design_controller`; ``dlqr`` at ``period_s``).
    params : Parameters or None
        The rig's physics; None: the scenario's.
    cutoff_hz : float
        Velocity-estimate filter, Hz.
    tau_limit : float
        The supervisor's torque limit, N m.
    tilt_limit : float
        The supervisor's tilt limit, rad.
    tracking_limit : float
        A tracking run's largest distance of the base from its reference, m (the supervisor trips past it;
        default :data:`~sipfbm.realtime.supervisor.DEFAULT_TRACKING_LIMIT`; unused without a reference).
    watchdog_s : float
        Stop when no reading arrives, or a cycle runs late, for this long, s;
        the simulated rig's own watchdog (no command for this long) too.
    latency_s, loss, seed : float, float, int
        The simulated rig's answer latency (s), packet-loss probability and its seed.
    calibration : str or None
        The comedi plant's calibration TOML.
    rt_priority : int
        SCHED_FIFO priority of the loop (0: ordinary scheduling).
    spin_s : float
        The loop spins this long before each deadline, s.
    lock_memory : bool
        Lock the process's memory for the run.
    log_path : str or None
        The CSV log; None: ``sipfbm-run-YYYYmmdd-HHMMSS.csv`` in the working directory.
    overwrite : bool
        Allow an existing log (and its description) to be replaced.
    """

    scenario: Scenario
    plant: str = "sim"
    duration_s: float = 10.0
    period_s: float = 1e-3
    gains: str = "paper"
    params: Parameters | None = None
    cutoff_hz: float = 20.0
    tau_limit: float = 1.0
    tilt_limit: float = math.radians(20.0)
    tracking_limit: float = DEFAULT_TRACKING_LIMIT
    watchdog_s: float = 20e-3
    latency_s: float = 0.0
    loss: float = 0.0
    seed: int = 0
    calibration: str | None = None
    rt_priority: int = 50
    spin_s: float = 3e-4
    lock_memory: bool = False
    log_path: str | None = None
    overwrite: bool = False
    _limits: Limits = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario):
            raise SettingsError(f"scenario must be a sipfbm Scenario, got {type(self.scenario).__name__}",
                                ("scenario",))
        if self.plant not in PLANTS:
            raise SettingsError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}", ("plant",))
        if self.gains not in GAINS:
            raise SettingsError(f"gains must be one of {', '.join(GAINS)}, got {self.gains!r}", ("gains",))
        if self.params is not None and not isinstance(self.params, Parameters):
            raise SettingsError(f"params must be a sipfbm.Parameters, got {type(self.params).__name__}",
                                ("params",))
        for name, unit in (("duration_s", "s"), ("period_s", "s"), ("cutoff_hz", "Hz"), ("tau_limit", "N m"),
                           ("tilt_limit", "rad"), ("watchdog_s", "s"), ("tracking_limit", "m")):
            _positive(getattr(self, name), name, unit)
        if self.watchdog_s > MAX_WATCHDOG_S:
            raise SettingsError(f"watchdog_s must be at most {MAX_WATCHDOG_S:g} s (a rig left uncommanded longer is "
                                f"no longer watched), got {self.watchdog_s!r}", ("watchdog_s",))
        check_timing(self.duration_s, self.period_s)
        if not (_non_negative(self.spin_s) and self.spin_s <= MAX_SPIN_S):
            raise SettingsError(f"spin_s must be in [0, {MAX_SPIN_S:g}] s (at least the period: never sleep), got "
                                f"{self.spin_s!r}", ("spin_s",))
        check_spin(self.spin_s, self.period_s, self.rt_priority)
        self._check_rig()
        limits = Limits(tau_limit=self.tau_limit, tilt_limit=self.tilt_limit, read_timeout=self.watchdog_s,
                        tracking_limit=self.tracking_limit,
                        max_late_periods=max(1, int(round(self.watchdog_s / self.period_s))))
        object.__setattr__(self, "_limits", limits)

    def _check_rig(self) -> None:
        if not _non_negative(self.latency_s):
            raise SettingsError(f"latency_s must be a non-negative number of s, got {self.latency_s!r}",
                                ("latency_s",))
        if self.latency_s >= READ_TIMEOUT_SHARE * self.period_s:
            raise SettingsError(f"a latency of {self.latency_s * 1e6:g} us is not shorter than the loop's read "
                                f"timeout ({READ_TIMEOUT_SHARE:g} x the period = "
                                f"{READ_TIMEOUT_SHARE * self.period_s * 1e6:g} us): every reading would time out",
                                ("latency_s", "period_s"))
        if not (is_real(self.loss) and 0.0 <= self.loss < 1.0):
            raise SettingsError(f"loss must be a probability in [0, 1), got {self.loss!r}", ("loss",))
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**63):
            raise SettingsError(f"seed must be an integer in [0, 2**63), got {self.seed!r}", ("seed",))
        if not (isinstance(self.rt_priority, int) and 0 <= self.rt_priority <= 99):
            raise SettingsError(f"rt_priority must be an integer in [0, 99], got {self.rt_priority!r}",
                                ("rt_priority",))
        if self.plant == "comedi" and self.calibration is None:
            raise SettingsError("the comedi plant needs a calibration file", ("calibration",))
        knock_arm(self.scenario.knocks, self.rig_params.lcp)

    # ----------------------------------------------------------- derived
    @property
    def rig_params(self) -> Parameters:
        """The rig's parameters: :attr:`params`, else the scenario's."""
        return self.params if self.params is not None else self.scenario.params

    @property
    def limits(self) -> Limits:
        """The supervisor's limits; the watchdog's late-cycle count is ``watchdog_s / period_s``."""
        return self._limits

    def controller(self):
        """The controller of :attr:`gains`, designed for :attr:`rig_params` at :attr:`period_s`.

        For a scenario with a ``[reference]`` table, its tracking controller (feedforward and
        scheduled gains for this rig); an infeasible reference is refused here, before the plant
        is touched (:class:`~sipfbm.tracking.references.InfeasibleReferenceError`, a SettingsError).
        """
        if self.scenario.reference is not None:
            from sipfbm.tracking.config import build_controller

            return build_controller(self.scenario.reference, self.rig_params, gains=self.gains, dt=self.period_s)
        return design_controller(self.gains, self.rig_params, self.period_s)

    def supervisor(self) -> Supervisor:
        """A fresh supervisor with :attr:`limits` for :attr:`rig_params` (and the scenario's reference, if any)."""
        from sipfbm.tracking.references import Tabulated

        spec = self.scenario.reference  # tabulated over the run (the plant's clock starts at 0), at its period
        table = None if spec is None else Tabulated(spec.reference, step=self.period_s, until=self.duration_s + 1.0)
        return Supervisor(limits=self.limits, params=self.rig_params, reference=table)

    def check_start(self) -> None:
        """Refuse a simulated rig whose start cannot be assembled (the five-bar's closure).

        Raises
        ------
        SettingsError
            Naming ``scenario``, with the kinematics error's message.
        """
        from sipfbm.model.dynamics import SIPFBM, check_start
        from sipfbm.core.errors import SipfbmError

        if self.plant != "sim":
            return
        try:
            check_start(SIPFBM(self.rig_params), self.scenario.z0)
        except SipfbmError as exc:
            raise SettingsError(f"{self.scenario.name}: the start cannot be assembled: {exc}",
                                ("scenario",)) from None

    def make_plant(self):
        """The plant: a :class:`~sipfbm.realtime.sim.client.SimPlant` or a
        :class:`~sipfbm.realtime.comedi.ComediPlant` (comedilib is imported here: a missing one is an error now,
        not in the loop)."""
        if self.plant == "sim":
            from sipfbm.realtime.sim import RigConfig, SimPlant

            self.check_start()
            scenario = dataclasses.replace(self.scenario, params=self.rig_params)
            return SimPlant(RigConfig.for_scenario(scenario, duration_s=self.duration_s, latency_s=self.latency_s,
                                                   loss=self.loss, seed=self.seed, watchdog_s=self.watchdog_s))
        from sipfbm.realtime.calibration import Calibration
        from sipfbm.realtime.comedi import ComediPlant, import_comedi

        plant = ComediPlant(Calibration.from_toml(self.calibration))
        import_comedi()
        return plant

    def description(self) -> dict[str, Any]:
        """What the run is, JSON-ready: the ``run`` part of ``LOG.json``."""
        from sipfbm import __version__

        arm = knock_arm(self.scenario.knocks, self.rig_params.lcp)
        knocks = [dict(k.to_dict(), arm=arm) for k in self.scenario.knocks] if self.plant == "sim" else []
        return {"sipfbm": __version__, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "plant": self.plant,
                "gains": self.gains, "scenario": self.scenario.name, "period_s": self.period_s,
                "duration_s": self.duration_s, "knocks": knocks, "params": dataclasses.asdict(self.rig_params),
                "reference": None if self.scenario.reference is None else self.scenario.reference.describe()}

    def resolved_log_path(self) -> Path:
        """The log's path: :attr:`log_path`, or a timestamped name."""
        return Path(self.log_path if self.log_path is not None else time.strftime("sipfbm-run-%Y%m%d-%H%M%S.csv"))

    def open_log(self) -> LogWriter:
        """Create the log and its description, refusing to replace either unless :attr:`overwrite`.

        Raises
        ------
        SettingsError
            An existing file without ``overwrite``, or a target that is not a regular file (``log_path``).
        OSError
            The log cannot be written.
        """
        path = self.resolved_log_path()
        for existing in (path, sidecar_path(path)):
            try:
                if not check_replaceable(existing).exists():
                    continue
            except OutputError as exc:
                raise SettingsError(str(exc), ("log_path",)) from None
            if not self.overwrite:
                raise SettingsError(f"{str(existing)!r} exists (a run log is not overwritten; pass --overwrite)",
                                    ("log_path",))
        return LogWriter(path, self.description(), tracking=self.scenario.reference is not None)
