"""One chunk of a benchmark, run: the settings of its runs, then the lockstep or the Python path.

The LQR family (:func:`sipfbm.scenario.controllers.is_linear`) runs compiled:
runs whose loop is ideal (only the plant and the start differ) through
:func:`sipfbm.engine.lockstep.sweep_linear`, the others through
:func:`sipfbm.benchmark._lanes.run_lanes`, grouped by plant. Any other
controller runs through :func:`sipfbm.sim.simulation.simulate` (sampled, ZOH at
``dt``) wrapped in :class:`sipfbm.benchmark.actuator.Actuator`. Every path
returns the same records per run (:data:`RECORDS`).

A plant with model extensions (an identified rig's friction, rotor inertia or actuator lag, or a
criterion's: ``lag``, ``friction``, ``rotor``) runs on each path's extended model:
:func:`sipfbm.engine.lockstep.sweep_linear_ext`, the extended lanes of :func:`~sipfbm.benchmark._lanes.run_lanes`,
and :func:`~sipfbm.sim.simulation.simulate` (which simulates the extensions of a sampled loop); Table 1's
plant runs the kernels it always ran.
"""

from __future__ import annotations

import math

import numpy as np

from sipfbm.core import state as S
from sipfbm.scenario.disturbances import Knock, force_schedule
from sipfbm.scenario.sensors import Sensors, filter_gain
from sipfbm.core.stops import SINGULARITY_LIMIT, StopCode
from sipfbm.scenario.controllers import build, is_linear
from sipfbm.benchmark.criteria import CRITERIA, CUTOFF_HZ, KNOCK_DURATION, KNOCK_T, Setting, condition_of, run_draws
from sipfbm.benchmark.move import GOAL_TOLERANCE, controller_of, goal_distance
from sipfbm.benchmark.move import start_state as move_start
from sipfbm.benchmark.plan import Chunk, Plan

#: The records of every run: StopCode, samples done, peak tilt (rad), peak commanded ``|tau_i|`` (N m),
#: last sample whose tilt is outside the plan's end band (-1: none), the base's distance from a planned
#: move's goal at the end (m; NaN without a move, or where the compiled paths ran).
RECORDS = ("code", "done", "peak_tilt", "peak_tau", "last_out", "goal_distance")
_CODE_OF_WORD = {"completed": StopCode.OK, "fell": StopCode.FELL, "singular": StopCode.SINGULAR,
                 "unreachable": StopCode.UNREACHABLE, "non-finite": StopCode.NONFINITE, "stiff": StopCode.STIFF}


def chunk_runs(plan: Plan, chunk: Chunk) -> tuple[list[Setting], np.ndarray, np.ndarray]:
    """The settings, initial states and noise seeds of the chunk's runs.

    Parameters
    ----------
    plan : Plan
    chunk : Chunk

    Returns
    -------
    settings : list of Setting
    z0 : numpy.ndarray, shape (runs, 8)
        The paper's equilibrium (or a planned move's start) with phi, theta uniform in ``[-tilt, tilt]``
        added, rad.
    seeds : numpy.ndarray of int64, shape (runs, 2)
        Sensor-noise and torque-noise seeds.
    """
    crit = CRITERIA[plan.criteria[chunk.criterion]]
    start = S.PAPER_EQUILIBRIUM if plan.move is None else move_start(plan.move)
    settings, z0, seeds = [], np.tile(start, (chunk.hi - chunk.lo, 1)), []
    for i, j in enumerate(range(chunk.lo, chunk.hi)):
        s = crit.setting(crit.conditions[condition_of(j, plan.runs_per_criterion, len(crit.conditions))])
        up, ut, s1, s2 = run_draws(plan.seed, crit.name, j)
        z0[i, S.PHI] += up * s.tilt
        z0[i, S.THETA] += ut * s.tilt
        settings.append(s)
        seeds.append((s1, s2))
    return settings, z0, np.array(seeds, dtype=np.int64)


def sensors_of(setting: Setting, seed: int) -> Sensors:
    """The sensor model of a run (rates estimated at :data:`CUTOFF_HZ` where the setting says so).

    Parameters
    ----------
    setting : Setting
    seed : int
        Seed of the angle noise.

    Returns
    -------
    Sensors
    """
    counts = None if setting.counts_per_rev is None else (setting.counts_per_rev,) * 4
    return Sensors(counts_per_rev=counts, noise_std=(setting.noise_std,) * 4, velocity=setting.velocity,
                   cutoff_hz=CUTOFF_HZ, seed=int(seed))


def torque_noise_of(setting: Setting, seed: int, n: int) -> np.ndarray | None:
    """The torque noise of a run, shape (n, 2), N m (None without).

    Parameters
    ----------
    setting : Setting
    seed : int
    n : int
        Samples.
    """
    if not setting.torque_noise:
        return None
    return np.random.default_rng(int(seed)).standard_normal((n, 2)) * setting.torque_noise


def knocks_of(setting: Setting) -> list[Knock]:
    """The run's knocks: none, or one at the tip at :data:`KNOCK_T`.

    Parameters
    ----------
    setting : Setting
    """
    return [] if setting.knock is None else [Knock(KNOCK_T, KNOCK_DURATION, setting.knock_force())]


def run_chunk(plan_data: dict, chunk: tuple[int, int, int, int]) -> dict[str, np.ndarray]:
    """Run one chunk of a plan; its records (:data:`RECORDS`), arrays of the chunk's length.

    A pure function of its arguments (plain data, so that a Dask worker can run it): the same
    plan and chunk give the same numbers on any machine and in any order. With a planned move every
    controller runs on the Python path (the compiled ones record no end position). Where the Python
    path ran a controller with a ``summary()``, the chunk's records carry ``"summary"``: the summaries
    of its runs merged (:func:`merge_summaries`), as JSON text.

    Parameters
    ----------
    plan_data : dict
        :meth:`Plan.to_dict`.
    chunk : tuple of 4 ints
        ``(controller, criterion, lo, hi)`` of a :class:`Chunk`.

    Returns
    -------
    dict of numpy.ndarray
    """
    plan = Plan.from_dict(plan_data)
    chunk = Chunk(*chunk)
    settings, z0, seeds = chunk_runs(plan, chunk)
    nominal = plan.parameters()
    controller = controller_of(plan.controllers[chunk.controller], nominal, plan.dt, plan.move)
    rec = {name: np.zeros(len(settings), dtype=np.int64 if name in ("code", "done", "last_out") else float)
           for name in RECORDS}
    summaries = []
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(settings):
        groups.setdefault(s.plant_key, []).append(i)
    for idx in groups.values():
        plant = settings[idx[0]].plant(nominal)
        if is_linear(controller) and plan.move is None:
            out = _linear_group(plan, plant, controller, [settings[i] for i in idx], z0[idx], seeds[idx])
        else:
            out = _python_group(plan, plant, controller, [settings[i] for i in idx], z0[idx], seeds[idx])
            summaries.extend(out.pop("summaries"))
        for name in RECORDS:
            rec[name][idx] = out[name]
    if any(s is not None for s in summaries):
        from sipfbm.core.outputs import dumps

        rec["summary"] = np.array(dumps(merge_summaries([s for s in summaries if s is not None])))
    return rec


def merge_summaries(summaries: list[dict]) -> dict:
    """Controllers' summaries of several runs as one: counts summed, other numbers their largest (worst case).

    An integer (not bool) entry is summed over the runs; any other number (e.g. ``p99_ms``) is the largest
    over the runs; an entry that is not a number is kept where every run agrees on it, else dropped.
    ``runs`` counts the runs merged (summed again when merged summaries are merged).

    Parameters
    ----------
    summaries : list of dict
        JSON-ready dicts (:func:`sipfbm.scenario.controllers.summary_of`).

    Returns
    -------
    dict
    """
    out: dict = {"runs": sum(int(s.get("runs", 1)) for s in summaries)}
    keys = [k for s in summaries for k in s if k != "runs"]
    for k in dict.fromkeys(keys):
        vals = [s.get(k) for s in summaries]
        nums = [v for v in vals if _is_number(v)]
        if len(nums) == len(vals) and all(isinstance(v, int) for v in nums):
            out[k] = int(sum(nums))
        elif nums and all(v is None or _is_number(v) for v in vals):
            finite = [float(v) for v in nums if math.isfinite(float(v))]
            out[k] = max(finite) if finite else None
        elif all(v == vals[0] for v in vals):
            out[k] = vals[0]
    return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _linear_group(plan, plant, controller, settings, z0, seeds) -> dict[str, np.ndarray]:
    from sipfbm.engine import lockstep as _lockstep
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.benchmark._lanes import run_lanes

    model = SIPFBM(plant)
    n, N = plan.samples, len(settings)
    x = np.array(plant.extensions()) if plant.extended else None  # Table 1's plant: Table 1's kernels
    if all(s.ideal_loop for s in settings):
        rec = {"code": np.zeros(N, np.int64), "done": np.zeros(N, np.int64), "peak_tilt": np.zeros(N),
               "peak_tau": np.zeros(N), "last_out": np.zeros(N, np.int64), "goal_distance": np.full(N, np.nan)}
        z0 = np.ascontiguousarray(z0)
        if x is None:
            _lockstep.sweep_linear(z0, model.parameter_array, model.branch, plan.dt, n, controller.K, controller.z_eq,
                                   controller.tau_limit, plan.tilt_limit, SINGULARITY_LIMIT, plan.end_band,
                                   rec["code"], rec["done"], rec["peak_tilt"], rec["peak_tau"], rec["last_out"])
        else:
            _lockstep.sweep_linear_ext(z0, model.parameter_array, x, model.branch, plan.dt, n,
                                       (controller.K, controller.z_eq, controller.tau_limit),
                                       (float(plan.tilt_limit), SINGULARITY_LIMIT, float(plan.end_band)),
                                       tuple(rec[k] for k in ("code", "done", "peak_tilt", "peak_tau", "last_out")))
        return rec
    sensors = [sensors_of(s, seed) for s, seed in zip(settings, seeds[:, 0])]
    noisy = any(any(se.noise_std) for se in sensors)
    noise = np.stack([se.noise(n) for se in sensors], axis=1) if noisy else np.zeros((1, N, 4))
    tn = [torque_noise_of(s, seed, n) for s, seed in zip(settings, seeds[:, 1])]
    tnoise = (np.stack([np.zeros((n, 2)) if t is None else t for t in tn], axis=1) if any(t is not None for t in tn)
              else np.zeros((1, N, 2)))
    force, rows = _forces(settings, plan)
    rec = run_lanes(
        np.ascontiguousarray(z0), model.parameter_array, model.branch, plan.dt, n, controller.K, controller.z_eq,
        controller.tau_limit, steps=np.stack([se.steps for se in sensors]), noise=noise,
        filtered=np.array([se.velocity == "filtered" for se in sensors]),
        alpha=np.array([filter_gain(CUTOFF_HZ, plan.dt)] * N), delay=np.array([s.delay for s in settings], np.int64),
        torque_noise=tnoise, force=force, force_rows=rows, arm=2.0 * plant.lcp, fall_limit=plan.tilt_limit,
        singularity_limit=SINGULARITY_LIMIT, band=plan.end_band, x=x)
    rec["goal_distance"] = np.full(N, np.nan)
    return rec


def _forces(settings, plan) -> tuple[np.ndarray, np.ndarray]:
    """Knock forces of the pushed samples (F, N, 3) and the row of each sample (-1: none), as force_schedule."""
    n, N = plan.samples, len(settings)
    rows = np.full(n, -1, dtype=np.int64)
    if all(s.knock is None for s in settings):
        return np.zeros((0, N, 3)), rows
    t = np.arange(n) * plan.dt
    per_lane = [force_schedule(knocks_of(s), t, plan.dt) for s in settings]
    pushed = np.flatnonzero(np.any([np.any(f != 0.0, axis=1) for f in per_lane], axis=0))
    rows[pushed] = np.arange(pushed.size)
    return np.ascontiguousarray(np.stack([f[pushed] for f in per_lane], axis=1)), rows


def _python_group(plan, plant, controller, settings, z0, seeds) -> dict[str, np.ndarray]:
    from sipfbm.scenario.controllers import summary_of
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.sim.simulation import simulate
    from sipfbm.benchmark.actuator import Actuator

    model = SIPFBM(plant)
    rows, summaries = [], []
    for s, z, (s1, s2) in zip(settings, z0, seeds):
        act = Actuator(controller, plan.dt, delay=s.delay, torque_noise=torque_noise_of(s, s2, plan.samples))
        traj = simulate(model, act, z, plan.t_final, plan.dt, sensors=sensors_of(s, s1), knocks=knocks_of(s),
                        fall_limit=plan.tilt_limit)
        tilt = np.maximum(np.abs(traj.z[:, S.PHI]), np.abs(traj.z[:, S.THETA]))
        out = np.flatnonzero(tilt > plan.end_band)
        code = _stop_code(traj)
        peak = act.peak_before_last if code != StopCode.OK and not code.is_event else act.peak_command
        end = math.nan if plan.move is None else goal_distance(traj.z[-1], plan.move, plant)
        rows.append((int(code), len(traj.t) - 1, float(tilt.max()), peak, int(out[-1]) if out.size else -1, end))
        summaries.append(summary_of(controller))
    cols = list(zip(*rows))
    return {**{name: np.array(col) for name, col in zip(RECORDS, cols)}, "summaries": summaries}


def _stop_code(traj) -> StopCode:
    """The :class:`~sipfbm.core.stops.StopCode` of a sampled run from its status word and when it stopped.

    The word ``singular`` names both a step that failed on a singular five-bar (``SINGULAR``, the
    event one sample after the last state) and a state within the singularity limit
    (``NEAR_SINGULAR``, an event at the last state): the event's time tells them apart, as
    the compiled paths record them.

    Parameters
    ----------
    traj : Trajectory
        A run of :func:`sipfbm.simulate` with sampled control.

    Returns
    -------
    StopCode
    """
    code = _CODE_OF_WORD[traj.status]
    if code == StopCode.SINGULAR and traj.t_event is not None and traj.t_event == traj.t[-1]:
        return StopCode.NEAR_SINGULAR
    return code


def success(plan: Plan, rec: dict[str, np.ndarray]) -> np.ndarray:
    """Which runs succeeded: ran to the end (no fall past the tilt limit, no workspace or singularity stop),
    ended within the end band, and never commanded more than ``tau_max``; with a planned move, also
    ended with the base within :data:`~sipfbm.benchmark.move.GOAL_TOLERANCE` of the move's goal.

    Parameters
    ----------
    plan : Plan
    rec : dict of numpy.ndarray
        Records (:data:`RECORDS`).

    Returns
    -------
    numpy.ndarray of bool
    """
    ok = (rec["code"] == StopCode.OK) & (rec["last_out"] < rec["done"]) & (rec["peak_tau"] <= plan.tau_max)
    if plan.move is not None:
        ok &= np.nan_to_num(rec["goal_distance"], nan=np.inf) <= GOAL_TOLERANCE
    return ok


#: The integer records (int64); the others are float64.
_INTEGER_RECORDS = ("code", "done", "last_out")
_STOP_CODES = np.array(sorted(int(c) for c in StopCode))


def check_records(plan: Plan, chunk: Chunk, rec: dict[str, np.ndarray]) -> None:
    """Refuse records that no run of ``chunk`` can have (a chunk file read back must pass this).

    The rules of :data:`RECORDS`, for each run: ``code`` is a :class:`~sipfbm.core.stops.StopCode`;
    ``0 <= done <= plan.samples``; ``-1 <= last_out <= done``; ``peak_tilt`` (rad) and ``peak_tau``
    (N m) are finite and >= 0; ``goal_distance`` (m) is NaN without a move, else NaN or finite and
    >= 0. A run that completed (``code == OK``) ran every sample, never passed the tilt limit, and
    (with a move) ended at a finite distance. ``summary``, where present, is JSON text of one object.

    Parameters
    ----------
    plan : Plan
    chunk : Chunk
    rec : dict of numpy.ndarray
        :data:`RECORDS`, int64 or float64 arrays of the chunk's length, and optionally ``"summary"``.

    Raises
    ------
    StateError
        Naming the first record at fault (and its run).
    """
    from sipfbm.core.errors import StateError

    extra = sorted(set(rec) - set(RECORDS) - {"summary"})
    missing = [name for name in RECORDS if name not in rec]
    if extra or missing:
        raise StateError(f"records {', '.join(missing) or 'none'} missing, {', '.join(extra) or 'none'} unknown")
    runs = chunk.hi - chunk.lo
    for name in RECORDS:
        kind = np.int64 if name in _INTEGER_RECORDS else np.float64
        if rec[name].dtype != kind or rec[name].shape != (runs,):
            raise StateError(f"record {name!r} is {rec[name].dtype} of shape {rec[name].shape}, not "
                             f"{np.dtype(kind)} of shape ({runs},)")
    for name, ok in _allowed(plan, rec).items():
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise StateError(f"record {name!r} of run {chunk.lo + i} is impossible: {rec[name][i].item()!r} "
                             f"(code {int(rec['code'][i])}, {int(rec['done'][i])} of {plan.samples} samples done)")
    if "summary" in rec:
        _check_summary(rec["summary"])


def _allowed(plan: Plan, rec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """For each record, which runs hold a value the rules of :func:`check_records` allow."""
    code, done, last = rec["code"], rec["done"], rec["last_out"]
    completed = code == StopCode.OK
    tilt, tau, goal = rec["peak_tilt"], rec["peak_tau"], rec["goal_distance"]
    with np.errstate(invalid="ignore"):
        reached = (goal >= 0) & (goal < np.inf)
        goal_ok = np.isnan(goal) if plan.move is None else reached | (np.isnan(goal) & ~completed)
        return {"code": np.isin(code, _STOP_CODES),
                "done": (done >= 0) & (done <= plan.samples) & (~completed | (done == plan.samples)),
                "last_out": (last >= -1) & (last <= done),
                "peak_tilt": np.isfinite(tilt) & (tilt >= 0) & (~completed | (tilt <= plan.tilt_limit)),
                "peak_tau": np.isfinite(tau) & (tau >= 0),
                "goal_distance": goal_ok}


def _check_summary(summary: np.ndarray) -> None:
    import json

    from sipfbm.core.errors import StateError

    if summary.shape != () or summary.dtype.kind != "U":
        raise StateError(f"record 'summary' is {summary.dtype} of shape {summary.shape}, not one text")
    try:
        value = json.loads(str(summary))
    except ValueError as exc:
        raise StateError(f"record 'summary' is not JSON: {exc}") from None
    except RecursionError:
        raise StateError("record 'summary' is nested too deeply") from None
    if not isinstance(value, dict):
        raise StateError(f"record 'summary' is JSON of a {type(value).__name__}, not of an object")




def run_starts(spec: str, params_data: dict, z0: np.ndarray, dt: float, n: int, fall_limit: float,
               band: float) -> np.ndarray:
    """Which starts the controller balances: ideal sensors, ZOH at ``dt``, ``n`` samples (for the ROA).

    Success: ran to the end (no fall past ``fall_limit``, no workspace or singularity stop) and ended
    with its tilt within ``band``. Rows of NaN (starts that do not exist) fail without a run.

    Parameters
    ----------
    spec : str
        Controller (:func:`sipfbm.scenario.controllers.build`), designed on ``params_data``.
    params_data : dict
        :class:`sipfbm.Parameters` fields: the rig (plant and design).
    z0 : numpy.ndarray, shape (N, 8)
    dt : float
        Sample period, s.
    n : int
        Samples.
    fall_limit, band : float
        rad.

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    from sipfbm.core.params import Parameters

    params = Parameters.from_dict(params_data)
    controller = build(spec, params, dt)
    real = np.all(np.isfinite(z0), axis=1)
    ok = np.zeros(len(z0), dtype=bool)
    if not real.any():
        return ok
    plan = Plan(controllers=(spec,), t_final=n * dt, dt=dt, tilt_limit=fall_limit, end_band=band,
                tau_max=math.inf, params=params_data)
    settings = [Setting()] * int(real.sum())
    seeds = np.zeros((len(settings), 2), dtype=np.int64)
    group = _linear_group if is_linear(controller) else _python_group
    rec = group(plan, params, controller, settings, np.ascontiguousarray(z0[real]), seeds)
    ok[real] = success(plan, rec)
    return ok
