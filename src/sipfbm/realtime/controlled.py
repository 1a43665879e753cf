"""A real-time run with any controller: a registry name, ``module:factory``, or a plan with TVLQR.

:class:`ControlledRunConfig` is :class:`~sipfbm.realtime.config.RunConfig` whose
controller is chosen by :func:`sipfbm.scenario.spec.with_controller` (the same rule
as ``sipfbm simulate``): ``--controller SPEC`` or ``--gains NAME`` (not both),
else the scenario's ``controller`` key, else its ``gains``; or ``--plan FILE``,
which moves the simulated rig's start to the plan's start state and runs TVLQR
along the plan from t = 0. :class:`SummaryLog` adds the controller's own
``summary()`` (NMPC solve times) and a plan's execution report to the summary
in the log's ``LOG.json``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sipfbm.scenario.controllers import choose, factory_of, is_gains
from sipfbm.core.errors import SettingsError
from sipfbm.scenario.spec import Controlled, check_tracking, with_controller
from sipfbm.realtime.config import RunConfig


def run_config(*, gains: str | None = None, controller: str | None = None, plan=None,
               **settings: Any) -> "ControlledRunConfig":
    """The run's configuration with its controller chosen from ``gains``, ``controller`` or ``plan``.

    Parameters
    ----------
    gains : str, optional
        One of :data:`sipfbm.control.design.GAINS`.
    controller : str, optional
        A built-in name or ``module:factory`` (:mod:`sipfbm.scenario.controllers`).
    plan : str, pathlib.Path or Plan, optional
        A plan written by ``sipfbm plan``.
    **settings : object
        The other fields of :class:`~sipfbm.realtime.config.RunConfig` (``scenario`` among them).

    Returns
    -------
    ControlledRunConfig

    Raises
    ------
    SettingsError
        Both ``gains`` and ``controller``, a plan with either, an unknown controller, a file that is not a
        plan or a plan for another rig (settings ``gains``, ``controller``, ``plan``), or any setting of
        :class:`~sipfbm.realtime.config.RunConfig`.
    """
    spec = choose(gains, controller, plan=plan)
    scenario = settings.get("scenario")
    if spec is None and plan is None:  # the scenario's own choice, as simulate takes it: controller, else gains
        spec = getattr(scenario, "controller", None) or getattr(scenario, "gains", None)
    lqr = spec if spec is None or is_gains(spec) else None
    return ControlledRunConfig(gains=lqr or "paper", controller_spec=None if lqr or spec is None else spec,
                               plan=plan, **settings)


@dataclass(frozen=True)
class ControlledRunConfig(RunConfig):
    """:class:`~sipfbm.realtime.config.RunConfig` with a registry controller or a plan.

    Attributes
    ----------
    scenario, plant, duration_s, period_s, gains, params, cutoff_hz, tau_limit, tilt_limit, tracking_limit : object
        As in :class:`~sipfbm.realtime.config.RunConfig` (``gains`` is the LQR family's name, ``"paper"``
        when another controller runs; ``scenario`` starts at a plan's start).
    watchdog_s, latency_s, loss, seed, calibration, rt_priority, spin_s, lock_memory, log_path, overwrite : object
        As in :class:`~sipfbm.realtime.config.RunConfig`.
    controller_spec : str or None
        A controller of :mod:`sipfbm.scenario.controllers` other than the LQR family (None: :attr:`gains`).
    plan : Plan or str or None
        The plan run with TVLQR (loaded and checked against the rig when the configuration is made).
    """

    controller_spec: str | None = None
    plan: Any = None
    _chosen: list = field(init=False, repr=False, compare=False, default_factory=list)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.controller_spec is not None:
            factory_of(self.controller_spec)  # an unknown name fails now, before the plant is touched
        check_tracking(self.scenario, self.controller_spec, self.plan)
        if self.plan is not None:
            from sipfbm.optimal.execute import check_plan, load_plan

            plan = self.plan
            plan = check_plan(plan, self.rig_params) if hasattr(plan, "z") else load_plan(plan, self.rig_params)
            object.__setattr__(self, "plan", plan)
            object.__setattr__(self, "scenario", dataclasses.replace(self.scenario, z0=np.array(plan.z[0])))

    @property
    def name(self) -> str:
        """What runs: the spec, the gains' name, or ``"plan + TVLQR"``."""
        return "plan + TVLQR" if self.plan is not None else (self.controller_spec or self.gains)

    def chosen(self) -> Controlled:
        """The scenario (for this rig, at the run's period) with its controller, built once."""
        if not self._chosen:
            if self.plan is None and self.controller_spec is None:
                self._chosen.append(Controlled(self.scenario, RunConfig.controller(self), self.gains))
            else:
                base = dataclasses.replace(self.scenario, params=self.rig_params, dt=self.period_s, tau_limit=None)
                self._chosen.append(with_controller(base, controller=self.controller_spec, plan=self.plan))
        return self._chosen[0]

    def controller(self):
        """The run's controller (:meth:`chosen`)."""
        return self.chosen().controller

    def description(self) -> dict[str, Any]:
        """:meth:`RunConfig.description` with ``controller`` (and ``gains`` None when another one runs)."""
        out = super().description()
        out["controller"] = self.name
        if self.plan is not None or self.controller_spec is not None:
            out["gains"] = None
        if self.plan is not None:
            out["plan"] = {"duration_s": self.plan.duration, "start_mm": [1e3 * v for v in self.plan.start],
                           "goal_mm": [1e3 * v for v in self.plan.goal]}
        return out


class SummaryLog:
    """A run log whose summary (in ``LOG.json``) also has the controller's lines.

    Every attribute but :meth:`finish` is the wrapped :class:`~sipfbm.realtime.log.LogWriter`'s.

    Parameters
    ----------
    log : LogWriter
    config : ControlledRunConfig

    Attributes
    ----------
    extra : dict
        What :meth:`finish` added (``controller``, ``controller_summary``, ``plan``); empty before.
    """

    def __init__(self, log, config: ControlledRunConfig) -> None:
        self._log, self._config, self.extra = log, config, {}

    def __getattr__(self, name: str):
        return getattr(self._log, name)

    def finish(self, summary) -> None:
        """Write ``summary`` with :attr:`extra` (computed now, from the closed log for a plan).

        Parameters
        ----------
        summary : mapping
        """
        self.extra = run_extra(self._config, self._log.path)
        self._log.finish({**summary, **self.extra})


def run_extra(config: ControlledRunConfig, log_path) -> dict[str, Any]:
    """The controller's summary lines for a run; a plan's report from the log's measured states.

    Parameters
    ----------
    config : ControlledRunConfig
    log_path : str or pathlib.Path
        The run's CSV log (read for a plan's report).

    Returns
    -------
    dict
    """
    chosen = config.chosen()
    if chosen.plan is None:
        return chosen.extra(None, None, None)
    from sipfbm.core.errors import SipfbmError
    from sipfbm.analysis.readers import read_log

    try:
        traj = read_log(log_path, params=config.rig_params)
    except SipfbmError as exc:
        return {"controller": chosen.name, "plan": {"error": f"the log could not be read: {exc}"}}
    if len(traj.t) == 0:
        return {"controller": chosen.name, "plan": {"error": "the log has no rows"}}
    return chosen.extra(traj.t, traj.z, traj.tau)
