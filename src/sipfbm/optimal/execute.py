"""Executing a saved plan: load it for a rig, build its TVLQR, and say how the execution went.

``sipfbm simulate --plan plan.npz`` and ``sipfbm run --plan plan.npz`` run
:class:`~sipfbm.optimal.tvlqr.TVLQRController` along a plan written by ``sipfbm plan``,
from the plan's start state, holding the goal after the plan's end. This module
is the one place that checks a plan file against the rig it is run on and
computes the execution report (:func:`report`): the base's distance to the
goal at the end, mm, and the peak constraint values (torque, tilt, smallest
singularity measures) against the plan's own limits.

Loading a plan needs NumPy only; building its controller needs CasADi.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.core.params import COULOMB_NAMES
from sipfbm.model.casadi_form import parameter_vector, parameters_of

#: A plan's rig and the run's rig agree when every parameter agrees to this relative tolerance.
PARAMS_RTOL = 1e-12
#: The assembly branch of the simulator's and the real-time loop's model.
RUN_BRANCH = 1
#: An execution "reaches the goal" within this distance of it at the end, m.
GOAL_TOLERANCE = 1e-3


def load_plan(path: str | Path, params: Parameters):
    """The plan in ``path``, checked to be for the rig ``params`` and the run's assembly branch.

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.npz`` written by ``sipfbm plan`` (:meth:`sipfbm.optimal.plan.Plan.save`).
    params : Parameters
        The rig the plan will run on.

    Returns
    -------
    Plan

    Raises
    ------
    SettingsError
        Naming ``plan``: not a plan file, a plan for other parameters (the first differing field is named),
        or a plan on the other assembly branch.
    """
    from sipfbm.optimal.plan import Plan

    try:
        plan = Plan.load(path)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:  # arrays right, description not (SettingsError passes)
        if isinstance(exc, SettingsError):
            raise
        raise SettingsError(f"{str(path)!r} is not a valid sipfbm plan file ({type(exc).__name__}: {exc})",
                            ("plan",)) from None
    return check_plan(plan, params, repr(str(path)))


def check_plan(plan, params: Parameters, source: str = "the plan"):
    """``plan`` itself if it is for the rig ``params`` and the run's assembly branch.

    Parameters
    ----------
    plan : Plan
    params : Parameters
        The rig the plan will run on.
    source : str
        How messages name the plan (e.g. its file's name).

    Returns
    -------
    Plan

    Raises
    ------
    SettingsError
        Naming ``plan``: a plan for other parameters (the first differing field is named), or on the
        other assembly branch.
    """
    parameter_vector(params)  # TVLQR along the plan runs on the CasADi model: a rig it cannot carry is refused
    planned = parameters_of(plan.params)
    coulomb = any(getattr(r, n) for r in (planned, params) for n in COULOMB_NAMES)
    for name in Parameters.__dataclass_fields__:
        a, b = getattr(planned, name), getattr(params, name)
        if name == "v_s" and not coulomb:
            continue  # the Coulomb terms' smoothing, of no effect without them
        if not math.isclose(float(a), float(b), rel_tol=PARAMS_RTOL, abs_tol=0.0):
            raise SettingsError(f"the plan {source} is for other parameters than this rig's ({name} = {a:.9g} "
                                f"in the plan, {b:.9g} here); plan again with this rig's --params", ("plan",))
    if plan.branch != RUN_BRANCH:
        raise SettingsError(f"the plan {source} is on assembly branch {plan.branch:+d}; runs use branch "
                            f"{RUN_BRANCH:+d}", ("plan",))
    return plan


def plan_controller(plan, dt: float, tau_limit: float | None = None):
    """TVLQR along ``plan`` at the period ``dt``, from the plan's start at t = 0, then LQR at its goal.

    Parameters
    ----------
    plan : Plan
    dt : float
        Controller period, s.
    tau_limit : float, optional
        Clip of ``|tau_i|``, N m; default the plan's torque limit.

    Returns
    -------
    TVLQRController

    Raises
    ------
    OptionalDependencyError
        CasADi is not installed (``pip install 'sipfbm[optimal]'``).
    """
    from sipfbm.optimal.deps import require_casadi
    from sipfbm.optimal.tvlqr import TVLQRController

    require_casadi("running a plan (TVLQR)")
    return TVLQRController(plan, dt=dt, tau_limit=tau_limit)


def report(plan, t: np.ndarray, z: np.ndarray, tau: np.ndarray, params: Parameters) -> dict:
    """How an execution of ``plan`` went: end distance to the goal and peak constraint values.

    Parameters
    ----------
    plan : Plan
    t : numpy.ndarray, shape (n,)
        Times of the execution, s (t = 0 at the plan's start).
    z : numpy.ndarray, shape (n, 8)
        States (true in a simulation, measured in a real-time run), :mod:`sipfbm.core.state`.
    tau : numpy.ndarray, shape (n, 2)
        Applied torques, N m.
    params : Parameters
        The rig (for the base position and the singularity measures).

    Returns
    -------
    dict
        ``goal_mm``, ``final_base_mm``, ``final_goal_distance_mm``, ``reached_goal`` (within
        :data:`GOAL_TOLERANCE` at the end of a run that outlasted the plan), ``plan_duration_s``,
        ``ran_s``, ``peak_torque_Nm``, ``peak_tilt_deg``, ``min_serial_measure``, ``min_parallel_measure``,
        the plan's ``limits`` and ``within_limits`` (every peak within them).
    """
    z, tau = np.asarray(z, dtype=float), np.asarray(tau, dtype=float)
    end = kin.direct(z[-1, S.Q1], z[-1, S.Q2], params, branch=plan.branch)
    distance = float(1e3 * math.hypot(end[0] - plan.goal[0], end[1] - plan.goal[1]))
    m = kin.singularity_measure(z[:, S.Q1], z[:, S.Q2], params, plan.branch)
    opts = plan.options
    peaks = {"peak_torque_Nm": float(np.abs(tau).max()) if tau.size else 0.0,
             "peak_tilt_deg": float(math.degrees(np.abs(z[:, [S.PHI, S.THETA]]).max())),
             "min_serial_measure": float(np.min(m.serial)), "min_parallel_measure": float(np.min(m.parallel))}
    limits = {"tau_limit_Nm": opts.tau_limit, "tilt_limit_deg": math.degrees(opts.tilt_limit), "margin": opts.margin}
    within = (peaks["peak_torque_Nm"] <= opts.tau_limit + 1e-12
              and peaks["peak_tilt_deg"] <= limits["tilt_limit_deg"]
              and min(peaks["min_serial_measure"], peaks["min_parallel_measure"]) >= opts.margin)
    ran = float(t[-1] - t[0]) if len(t) else 0.0
    return {"goal_mm": [1e3 * v for v in plan.goal], "final_base_mm": [1e3 * float(v) for v in end],
            "final_goal_distance_mm": distance,
            "reached_goal": bool(ran >= plan.duration and distance <= 1e3 * GOAL_TOLERANCE),
            "plan_duration_s": plan.duration, "ran_s": ran, **peaks, "limits": limits, "within_limits": bool(within)}
