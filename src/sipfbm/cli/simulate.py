"""``sipfbm simulate``, ``scenarios``, ``sweep``, ``track`` and ``workspace``: simulated runs and maps.

Registered in :mod:`sipfbm.cli.commands`; heavy imports happen inside the commands.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import click

import sipfbm.cli.controller as _cli_controller
from sipfbm.cli.common import fmt, json_option, load_params, options_named, params_option
from sipfbm.cli.output import progress
from sipfbm.core.outputs import dumps, prepare_directory
from sipfbm.core.params import Parameters


def _print_summary(summary: dict, files: list[str]) -> None:
    detail = "" if summary["status"] == "completed" else f": {summary['message']}"
    click.echo(f"status            {summary['status']}{detail}")
    click.echo(f"settling time     {fmt(summary['settling_time_s'], 's')} (tilt within 0.5 deg to the end)")
    click.echo(f"peak tilt         {fmt(summary['peak_tilt_deg'], 'deg')}")
    click.echo(f"peak torque       {fmt(summary['peak_torque_Nm'], 'N m')}")
    errs = ", ".join(f"{k} {v:+.3g}" for k, v in summary["final_error_deg"].items())
    click.echo(f"final errors      {errs} deg (desired - actual)")
    click.echo(f"energy            {summary['energy_initial_J']:.6g} J -> {summary['energy_final_J']:.6g} J")
    click.echo(f"loop closure      max residual {summary['max_closure_residual_m']:.3g} m")
    click.echo(f"wall time         {summary['wall_time_s']:.3f} s, real-time factor "
               f"{fmt(summary['real_time_factor'], 'x')}")
    for f in files:
        click.echo(f"wrote             {f}")


@click.command(short_help="Simulate a scenario; write CSV, summary and figures.")
@click.argument("scenario", required=False, default="paper-simulation")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="sipfbm-out", show_default=True,
              help="Directory for trajectory.csv, summary.json and the figures.")
@click.option("--gains", type=click.Choice(["paper", "lqr", "dlqr"]), default=None,
              help="Override the scenario's gains: the paper's printed K, or designed by sipfbm.")
@_cli_controller.controller_option
@_cli_controller.plan_option
@_cli_controller.allow_code_option
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of the rig's parameters (what `sipfbm identify -o` writes; fields it omits keep "
                   "Table 1's values); replaces the scenario's rig.")
@click.option("--estimator", "estimator", type=click.Choice(["filter", "kalman", "ekf"]), default=None,
              help="Feed the controller a state estimate from the measured angles: the velocity filter, a "
                   "steady-state Kalman filter on the linearized rig, or an extended Kalman filter (docs/estimation.md).")
@click.option("--t-final", "t_final", type=float, default=None, help="Override the duration, s.")
@click.option("--no-figures", is_flag=True, help="Write only the CSV and the summary.")
@click.option("--excite", default=None, help="Add an excitation torque for identification, e.g. "
              "'multisine,amplitude=0.25,band=0.5-4,phases=random,seed=1' (the recipe of docs/identification.md) "
              "or 'prbs,amplitude=0.01,band=0.1-20' (sipfbm.scenario.excitation).")
@json_option
def simulate(scenario: str, out_dir: str, gains: str | None, t_final: float | None, no_figures: bool,
             excite: str | None, as_json: bool, controller_spec: str | None = None,
             plan_file: str | None = None, allow_code: bool = False, params_file: str | None = None,
             estimator: str | None = None) -> None:
    """Run a SCENARIO (a shipped name, see `sipfbm scenarios`, or a TOML file).

    Writes DIR/trajectory.csv, DIR/summary.json and PNG figures in the style of
    the paper, and prints a summary. A run that stops on an event (a fall, a
    singularity) still writes everything it computed up to the event.
    """
    from sipfbm.scenario import spec as sc
    from sipfbm.analysis.painter import Painter

    with options_named({**_cli_controller.OPTION_NAMES, "params": "--params", "estimator": "--estimator"}):
        loaded = sc.load(scenario, allow_code=allow_code)
        if params_file is not None:
            loaded = dataclasses.replace(loaded, params=Parameters.from_toml(params_file))
        # an infeasible reference is refused before anything is written
        chosen = sc.with_controller(loaded, gains=gains, controller=controller_spec, plan=plan_file)
        chosen = sc.estimated(chosen, estimator)
    sc_obj, controller = chosen.scenario, chosen.controller
    if excite is not None:
        from sipfbm.scenario.excitation import Excited, parse_spec

        controller = Excited(controller, parse_spec(excite))
    prepare_directory(out_dir)  # before the run: a bad --out is found at once
    with Painter(enabled=not no_figures) as painter:  # imports matplotlib in a child while the run computes
        traj = sc.run(sc_obj, gains=gains, t_final=t_final, controller=controller, z_eq=chosen.z_eq)
        summary, files = traj.save(out_dir, figures=not no_figures, title=Path(sc_obj.name).stem, painter=painter,
                                   extra={"scenario": sc_obj.name, "gains": _cli_controller.gains_of(chosen),
                                          "dt": sc_obj.dt, **chosen.extra(traj.t, traj.z, traj.tau),
                                          **({"excitation": controller.spec.to_dict()} if excite else {}),
                                          **({"params_file": str(Path(params_file).resolve())} if params_file else {})})
    if as_json:
        click.echo(dumps(summary, indent=2))
    else:
        click.echo(f"scenario          {sc_obj.name} (controller: {chosen.name}, "
                   f"{'continuous' if sc_obj.dt is None else f'dt = {sc_obj.dt:g} s'})")
        _print_summary(summary, files)
        _print_tracking(summary)
        _cli_controller.echo_controller(summary)


def _print_tracking(summary: dict) -> None:
    """The tracking lines of a run with a reference (nothing for another run)."""
    tr = summary.get("tracking")
    if tr is None:
        return
    click.echo(f"tracking error    RMS {fmt(tr['rms_error_mm'], 'mm')}, peak {fmt(tr['peak_error_mm'], 'mm')}; "
               f"after {tr['after_s']:.3g} s: RMS {fmt(tr['rms_error_after_mm'], 'mm')}, "
               f"peak {fmt(tr['peak_error_after_mm'], 'mm')}")


@click.command(short_help="List the shipped scenarios, or print one's TOML (--show NAME).")
@click.option("--show", "show", metavar="NAME", default=None,
              help="Print the TOML of the shipped scenario NAME, to start a file of your own from "
                   "(`sipfbm scenarios --show paper-simulation > mine.toml`).")
@json_option
def scenarios(as_json: bool, show: str | None = None) -> None:
    """List the scenarios shipped with sipfbm (or print one's TOML with --show)."""
    from sipfbm.scenario import spec as sc

    if show is not None:
        click.echo(sc.shipped_text(show), nl=False)
        return
    shipped = sc.shipped()
    if as_json:
        click.echo(dumps(shipped, indent=2))
        return
    width = max(len(n) for n in shipped)
    for name, description in shipped.items():
        click.echo(f"{name:{width}s}  {description}")


#: The sweep's default torque limit, N m: the real-time supervisor's (what a run on the rig would allow).
SWEEP_TAU_LIMIT = 1.0


def sweep_table(summary: dict) -> str:
    """The sweep's summary as a table for a terminal: units, rounded figures, and what each stop means.

    Parameters
    ----------
    summary : dict
        :meth:`sipfbm.sim.sweep.SweepResult.summary` with the command's settings added (``t_final_s``,
        ``dt_s``, ``max_tilt_deg``, ``gains``, ``seed``, ``tau_limit_Nm``).

    Returns
    -------
    str
        The lines, joined.
    """
    from sipfbm.core.stops import StopCode
    from sipfbm.sim.sweep import SETTLING_BAND

    s = summary
    limit = "none" if math.isinf(s["tau_limit_Nm"]) else f"{s['tau_limit_Nm']:g} N m"
    stops = ", ".join(f"{StopCode[name].word} ({name}) {n}" for name, n in s["stops"].items()) or "none"

    rows = [("runs", f"{s['runs']} of {s['t_final_s']:g} s at {1 / s['dt_s']:g} Hz from tilts up to "
                     f"{s['max_tilt_deg']:g} deg (seed {s['seed']})"),
            ("controller", f"{s['gains']} gains, torque limit {limit}"),
            ("balanced", f"{s['balanced']} of {s['runs']} (completed, the tilt within "
                         f"{math.degrees(SETTLING_BAND):g} deg at the end)"),
            ("stopped early", stops),
            ("settling time", f"median {fmt(s['settling_time_median_s'], 's')}, "
                              f"p95 {fmt(s['settling_time_p95_s'], 's')} (balanced runs)"),
            ("peak tilt", f"{s['peak_tilt_max_deg']:.2f} deg"),
            ("peak torque", f"{s['peak_torque_max_Nm']:.3f} N m"),
            ("wall time", f"{s['wall_time_s']:.2f} s ({s['runs_per_s']:.0f} runs/s, {s['workers']} workers)")]
    lines = [f"{name:14s} {value}" for name, value in rows]
    lines += [f"  {name}: {StopCode[name].meaning}" for name in s["stops"]]
    return "\n".join(lines)


@click.command(short_help="Monte Carlo of closed-loop runs from random tilts.")
@click.option("--runs", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--t-final", "t_final", type=float, default=10.0, show_default=True, help="Duration of each run, s.")
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Sampling period, s.")
@click.option("--max-tilt-deg", type=float, default=5.0, show_default=True,
              help="Initial phi, theta uniform in +-this, deg.")
@click.option("--gains", type=click.Choice(["paper", "lqr", "dlqr"]), default="paper", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--tau-limit", "tau_limit", type=float, default=SWEEP_TAU_LIMIT, show_default=True,
              help="Torque limit of each motor, N m (the rig supervisor's default; inf for none).")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Threads (default: all CPUs).")
@params_option
@json_option
def sweep(runs: int, t_final: float, dt: float, max_tilt_deg: float, gains: str, seed: int, tau_limit: float,
          workers: int | None, params_file: str | None, as_json: bool) -> None:
    """Monte Carlo: RUNS closed-loop runs at 1 kHz ZOH from random initial tilts, on all cores."""
    import math

    from sipfbm.sim import sweep as sw
    from sipfbm.control import design_controller
    from sipfbm.model.dynamics import SIPFBM

    with options_named({"t_final": "--t-final", "dt": "--dt", "max_tilt": "--max-tilt-deg", "seed": "--seed",
                         "runs": "--runs", "workers": "--workers", "fall_limit": "--t-final",
                         "tau_limit": "--tau-limit"}):
        params = load_params(params_file)
        controller = design_controller(gains, params, dt, tau_limit=tau_limit)
        model = SIPFBM(params)
        z0s = sw.random_tilts(runs, math.radians(max_tilt_deg), seed)
        sw.sweep(model, controller, z0s[:1], t_final, dt, dry_run=True)
    with progress(runs, "sweep") as bar:
        result = sw.sweep(model, controller, z0s, t_final, dt, workers=workers, progress=bar.update)
    summary = result.summary()
    summary.update({"t_final_s": t_final, "dt_s": dt, "max_tilt_deg": max_tilt_deg, "gains": gains, "seed": seed,
                    "tau_limit_Nm": tau_limit})
    if as_json:
        click.echo(dumps(summary, indent=2))
        return
    click.echo(sweep_table(summary))


_KIND_DEFAULTS = {"circle": {"center_mm": [127.0, 127.0], "radius_mm": 30.0, "period": 4.0},
                  "figure-eight": {"center_mm": [127.0, 100.0], "amplitude_mm": [90.0, 50.0], "period": 6.0}}
_SENSOR_MODELS = {"ideal": None, "paper-experiment": {"counts_per_rev": [4096] * 4, "velocity": "filtered",
                                                      "cutoff_hz": 20.0, "seed": 2015}}


def _track_scenario(kind: str, given: dict, start: float, dt: float, sensors: str, gains: str, feedforward: bool,
                    schedule: bool, t_final, params_file):
    """The scenario `sipfbm track` runs, built from its options as a scenario file's tables would be."""
    from sipfbm.scenario import spec as sc

    table = {"kind": kind, **_KIND_DEFAULTS.get(kind, {}),
             **{k: (list(v) if isinstance(v, tuple) else v) for k, v in given.items() if v is not None}}
    if kind not in ("hold", "file"):
        table["start"] = start
    table.update({"feedforward": feedforward, "schedule": schedule})
    data = {"dt": dt, "gains": gains, "reference": table, "description": f"sipfbm track {kind}",
            **({"t_final": t_final} if t_final is not None else {})}
    if _SENSOR_MODELS[sensors] is not None:
        data.update({"sensors": dict(_SENSOR_MODELS[sensors]), "delay": 1})
    if params_file is not None:
        rig = load_params(params_file)
        data["parameters"] = {k: getattr(rig, k) for k in Parameters.__dataclass_fields__}
    return sc.from_dict(data, f"track {kind}", base_dir=Path.cwd())


@click.command(short_help="Carry the balanced pendulum along a reference (a tracking run).")
@click.argument("kind", type=click.Choice(["hold", "step", "line", "circle", "figure-eight", "file"]))
@click.option("--center-mm", nargs=2, type=float, default=None, help="circle, figure-eight: centre, mm.")
@click.option("--radius-mm", type=float, default=None, help="circle: radius, mm (default 30).")
@click.option("--amplitude-mm", nargs=2, type=float, default=None, help="figure-eight: half-widths, mm.")
@click.option("--period", type=float, default=None, help="circle, figure-eight: s per turn.")
@click.option("--cycles", type=float, default=None, help="circle, figure-eight: turns (default 1).")
@click.option("--ramp", type=float, default=None, help="Spin-up and slow-down time, s.")
@click.option("--from-mm", "from_mm", nargs=2, type=float, default=None, help="step, line: start, mm.")
@click.option("--to-mm", "to_mm", nargs=2, type=float, default=None, help="step, line: end, mm; hold: the point.")
@click.option("--duration", type=float, default=None, help="step, line: length of the move, s.")
@click.option("--start", type=float, default=0.5, show_default=True, help="When the reference starts moving, s.")
@click.option("--path", "path", type=click.Path(dir_okay=False), default=None, help="file: CSV t,xb,yb (s, m, m).")
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Sampling period of the controller, s.")
@click.option("--sensors", type=click.Choice(sorted(_SENSOR_MODELS)), default="ideal", show_default=True,
              help="paper-experiment: 4096-count encoders, 20 Hz filtered velocities, one-sample delay.")
@click.option("--gains", type=click.Choice(["paper", "lqr", "dlqr"]), default="lqr", show_default=True,
              help="The fixed gains with --no-schedule; dlqr: a discrete schedule.")
@click.option("--no-feedforward", is_flag=True, help="Regulate to the moving set point instead (the baseline).")
@click.option("--no-schedule", is_flag=True, help="Fixed gains (--gains) instead of the schedule.")
@click.option("--schedule-file", type=click.Path(dir_okay=False), default=None, help="A saved schedule (.npz).")
@click.option("--t-final", "t_final", type=float, default=None, help="Duration, s (default: the reference's + 1 s).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="sipfbm-track", show_default=True)
@click.option("--no-figures", is_flag=True, help="Write only the CSV and the summary.")
@params_option
@json_option
def track(kind, center_mm, radius_mm, amplitude_mm, period, cycles, ramp, from_mm, to_mm, duration, start, path,
          dt, sensors, gains, no_feedforward, no_schedule, schedule_file, t_final, out_dir, no_figures, params_file,
          as_json) -> None:
    """A tracking run: the base follows a reference of KIND (as a scenario's [reference] table would say).

    Writes DIR/trajectory.csv (with xb_ref, yb_ref), DIR/summary.json (with the tracking error) and the
    figures; an infeasible reference (out of reach, near a singularity, too much lean) is refused before
    the run, and nothing is written.
    """
    from sipfbm.scenario import spec as sc
    from sipfbm.analysis.painter import Painter

    given = {"center_mm": center_mm, "radius_mm": radius_mm, "amplitude_mm": amplitude_mm, "period": period,
             "cycles": cycles, "ramp": ramp, "from_mm": from_mm, "duration": duration, "path": path,
             "schedule_file": schedule_file, ("at_mm" if kind == "hold" else "to_mm"): to_mm}
    sc_obj = _track_scenario(kind, given, start, dt, sensors, gains, not no_feedforward, not no_schedule, t_final,
                             params_file)
    controller = sc.controller_for(sc_obj)  # refuses an infeasible reference before anything is written
    prepare_directory(out_dir)
    with Painter(enabled=not no_figures) as painter:
        traj = sc.run(sc_obj, controller=controller)
        summary, files = traj.save(out_dir, figures=not no_figures, title=f"track {kind}", painter=painter,
                                   extra={"scenario": sc_obj.name, "reference": traj.meta.get("reference")})
    if as_json:
        click.echo(dumps(summary, indent=2))
        return
    ref, how = traj.meta["reference"], traj.meta["tracking"]
    click.echo(f"reference         {ref['kind']}, moving from {ref['start_s']:.3g} s to {ref['end_s']:.3g} s; "
               f"{how['controller']} ({'feedforward' if how['feedforward'] else 'no feedforward'}, "
               f"{how['gains']} gains)")
    _print_summary(summary, files)
    _print_tracking(summary)


@click.command(short_help="Map reach, singularities and where gains stabilize.")
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default="sipfbm-workspace",
              show_default=True, help="Directory for workspace.png and workspace.json.")
@click.option("--resolution", type=int, default=41, show_default=True, help="Points per axis.")
@click.option("--schedule-file", type=click.Path(dir_okay=False), default=None,
              help="Map a saved schedule (default: design one for the rig).")
@params_option
@json_option
def workspace(out_dir: str, resolution: int, schedule_file: str | None, params_file: str | None,
              as_json: bool) -> None:
    """The reachable base workspace (mode ++), both singularity curves, the references' margin, and the
    stability margin of the paper's fixed K and of the gain schedule at every upright equilibrium."""
    from sipfbm.analysis import plots
    from sipfbm.control.schedule import GainSchedule
    from sipfbm.core.outputs import Staged
    from sipfbm.sim.workspace import workspace_map

    with options_named({"resolution": "--resolution", "schedule": "--schedule-file"}):
        params = load_params(params_file)
        sched = None if schedule_file is None else GainSchedule.load(schedule_file, params)
        prepare_directory(out_dir)
        wmap = workspace_map(params, resolution=resolution, schedule=sched)
    summary = wmap.summary()
    fig = plots.plot_workspace(wmap)
    fig.suptitle("workspace of the five-bar (mode ++): where LQR gains stabilize the upright pendulum",
                 fontsize="medium")
    with Staged(out_dir) as staged:
        staged.write("workspace.png", lambda fh: fig.savefig(fh, format="png", dpi=plots.DPI), binary=True)
        staged.write_text("workspace.json", dumps(summary, indent=2) + "\n")
        files = staged.commit()
    summary["files"] = [str(f) for f in files]
    if as_json:
        click.echo(dumps(summary, indent=2))
        return
    _print_workspace(summary, resolution, files)


def _print_workspace(summary: dict, resolution: int, files) -> None:
    near = summary["paper_K_nearest_unstable_point"]
    click.echo(f"admissible points {summary['admissible_points']} of {resolution}^2 (singularity measures >= "
               f"{summary['margin']:g})")
    click.echo(f"paper's K         stable at {100 * summary['paper_K_stable_fraction']:.0f} % of them"
               + ("" if near is None else f"; unstable from {near['distance_mm']:.0f} mm of the square, first at "
                  f"({near['xb_mm']:.0f}, {near['yb_mm']:.0f}) mm"))
    click.echo(f"schedule          covers {100 * summary['schedule_covered_fraction']:.0f} %, stable at "
               f"{100 * summary['schedule_stable_fraction_of_covered']:.0f} % of those (worst real part "
               f"{fmt(summary['schedule_worst_real_part'], '1/s')})")
    for f in files:
        click.echo(f"wrote             {f}")
