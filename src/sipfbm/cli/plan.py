"""``sipfbm plan FROM TO -o plan.npz``: a planned base move (CasADi + IPOPT), optionally run with TVLQR.

FROM and TO are base positions ``X,Y`` in mm (as the ``track`` command's
``--from-mm``/``--to-mm``, written with a comma so that a negative coordinate
is not read as an option). CasADi is imported inside the command.
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from sipfbm.core.errors import SettingsError
from sipfbm.core.outputs import dumps, prepare_directory

_SENSORS = ("ideal", "paper-experiment")


def _point(text: str, name: str) -> tuple[float, float]:
    """``"X,Y"`` (mm) as a base position in m."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise SettingsError(f"{name} must be a base position X,Y in mm (e.g. 97,127), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise SettingsError(f"{name} must be finite, got {text!r}")
    return 1e-3 * x, 1e-3 * y


def _report(plan) -> dict:
    """JSON-ready figures of a plan."""
    from sipfbm.model import kinematics as kin
    from sipfbm.core import state as S
    from sipfbm.core.params import Parameters

    params = Parameters(**dict(zip(Parameters.__dataclass_fields__, map(float, plan.params))))
    m = kin.singularity_measure(plan.z[:, S.Q1], plan.z[:, S.Q2], params, plan.branch)
    return {"status": plan.status, "objective": plan.objective, "duration_s": plan.duration, "cost": plan.cost,
            "from_mm": [1e3 * v for v in plan.start], "to_mm": [1e3 * v for v in plan.goal],
            "intervals": int(len(plan.tau)), "iterations": plan.iterations, "wall_time_s": plan.wall_time_s,
            "peak_torque_Nm": float(abs(plan.tau).max()),
            "peak_tilt_deg": float(math.degrees(abs(plan.z[:, [S.PHI, S.THETA]]).max())),
            "min_serial_measure": float(m.serial.min()), "min_parallel_measure": float(m.parallel.min())}


def _simulate(plan, out_dir: str, sensors: str, hold: float) -> dict:
    """Run the plan with TVLQR at 1 kHz ZOH (sensor model ``sensors``) and save the run in ``out_dir``."""
    import numpy as np

    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.optimal.tvlqr import TVLQRController
    from sipfbm.core.params import Parameters
    from sipfbm.scenario.sensors import Sensors
    from sipfbm.sim.simulation import simulate

    params = Parameters(**dict(zip(Parameters.__dataclass_fields__, map(float, plan.params))))
    ctrl = TVLQRController(plan, dt=1e-3)
    model = SIPFBM(params, branch=plan.branch)
    kw = {}
    if sensors == "paper-experiment":
        kw = {"sensors": Sensors(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=20.0, seed=2015),
              "delay": 1}
    traj = simulate(model, ctrl, plan.z[0], plan.duration + hold, 1e-3, **kw)
    summary, files = traj.save(out_dir, figures=True, title="plan + TVLQR")
    err = float(1e3 * np.hypot(*(traj.base[-1] - np.asarray(plan.goal))))
    return {"status": traj.status, "final_base_error_mm": err, "peak_torque_Nm": float(abs(traj.tau).max()),
            "files": [str(f) for f in files]}


@click.command("plan", short_help="Plan a base move by trajectory optimization (IPOPT).")
@click.argument("start", metavar="FROM")
@click.argument("goal", metavar="TO")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), required=True, help="The plan, .npz.")
@click.option("--objective", type=click.Choice(["effort", "time"]), default="effort", show_default=True,
              help="effort: min integral of |tau|^2 in --duration; time: min duration.")
@click.option("--duration", type=float, default=2.0, show_default=True, help="s (time: the initial guess).")
@click.option("--intervals", type=int, default=40, show_default=True, help="Shooting intervals.")
@click.option("--substeps", type=int, default=4, show_default=True, help="RK4 steps per interval.")
@click.option("--tau-limit", type=float, default=1.0, show_default=True, help="N m.")
@click.option("--tilt-limit-deg", type=float, default=10.0, show_default=True, help="deg.")
@click.option("--margin", type=float, default=0.2, show_default=True, help="Smallest singularity measure.")
@click.option("--t-max", type=float, default=10.0, show_default=True, help="time: longest duration, s.")
@click.option("--simulate", "sim_dir", type=click.Path(file_okay=False), default=None,
              help="Also run the plan with TVLQR at 1 kHz and write the run here.")
@click.option("--sensors", type=click.Choice(_SENSORS), default="paper-experiment", show_default=True,
              help="--simulate: the sensor model.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None, help="A rig's TOML.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def plan(start, goal, output, objective, duration, intervals, substeps, tau_limit, tilt_limit_deg, margin, t_max,
         sim_dir, sensors, params_file, as_json) -> None:
    """Plan a rest-to-rest move of the balanced pendulum's base from FROM to TO (X,Y in mm, mode ++).

    Torque, tilt and singularity-margin constraints hold at every node. An
    unreachable or singular goal, infeasible limits or a bad option end with one
    line and status 2, and nothing is written.
    """
    from sipfbm.optimal.plan import PlanOptions, plan_move
    from sipfbm.core.params import Parameters

    a, b = _point(start, "FROM"), _point(goal, "TO")
    if not math.isfinite(tilt_limit_deg):
        raise SettingsError(f"--tilt-limit-deg must be finite, got {tilt_limit_deg!r}")
    options = PlanOptions(objective=objective, duration=duration, intervals=intervals, substeps=substeps,
                          tau_limit=tau_limit, tilt_limit=math.radians(tilt_limit_deg), margin=margin,
                          t_max=t_max)
    params = Parameters() if params_file is None else Parameters.from_toml(params_file)
    out = Path(output)
    prepare_directory(out.parent if str(out.parent) else ".")
    result = plan_move(a, b, params, options)
    result.save(out)
    report = {**_report(result), "file": str(out)}
    if sim_dir is not None:
        report["simulation"] = _simulate(result, sim_dir, sensors, 1.5)
    if as_json:
        click.echo(dumps(report, indent=2))
        return
    click.echo(f"plan              {report['objective']}: {report['duration_s']:.3f} s, IPOPT {report['status']} "
               f"in {report['iterations']} iterations, {report['wall_time_s']:.2f} s")
    click.echo(f"peaks             |tau| {report['peak_torque_Nm']:.3f} N m, tilt {report['peak_tilt_deg']:.2f} deg; "
               f"smallest measures serial {report['min_serial_measure']:.3f}, parallel "
               f"{report['min_parallel_measure']:.3f}")
    if sim_dir is not None:
        s = report["simulation"]
        click.echo(f"TVLQR run         {s['status']}, final base error {s['final_base_error_mm']:.3f} mm, "
                   f"peak |tau| {s['peak_torque_Nm']:.3f} N m ({sensors} sensors)")
    click.echo(f"wrote             {out}")
