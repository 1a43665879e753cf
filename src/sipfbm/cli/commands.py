"""The ``sipfbm`` command line: parse, call the library, print.

Every error the user can cause prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import dataclasses
import math

import os
import signal
import sys
import traceback
from pathlib import Path

import click
import numpy as np

from sipfbm.core import state as S
import sipfbm.cli.controller as _cli_controller
from sipfbm.cli.output import error_line, progress
from sipfbm.core.errors import SipfbmError
from sipfbm.core.outputs import dumps, prepare_directory
from sipfbm.core.params import Parameters


class CLIError(click.ClickException):
    """A user error: one line on stderr, exit status 2."""

    exit_code = 2


def _load_params(path: str | None) -> Parameters:
    return Parameters() if path is None else Parameters.from_toml(path)


def _fmt_matrix(M: np.ndarray, prec: int = 6) -> str:
    M = np.asarray(M, dtype=float)
    M = np.where(np.abs(M) < 0.5 * 10.0 ** -prec, 0.0, M)  # what would print as 0 prints as 0, never -0.
    return np.array2string(M, precision=prec, suppress_small=True, max_line_width=160)


_params_option = click.option(
    "--params", "params_file", type=click.Path(dir_okay=False), default=None,
    help="TOML file of parameters (fields it omits keep Table 1's values).",
)
_json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
# Negative numbers as positional arguments (e.g. `kinematics direct -0.1 1.6`).
_numeric_args = {"ignore_unknown_options": True}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="sipfbm")
def cli() -> None:
    """Spherical inverted pendulum on a five-bar mechanism (Soto & Campa 2015)."""


@cli.command(short_help="The paper's linearization and LQR gains, computed vs printed.")
@_params_option
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Sampling period of the discrete design, s.")
@click.option("--schedule", "schedule", is_flag=True,
              help="Design a gain schedule over the workspace instead, and save it (-o FILE.npz).")
@click.option("--grid", type=int, default=17, show_default=True, help="--schedule: grid nodes per axis.")
@click.option("--discrete", is_flag=True, help="--schedule: discrete LQR on the ZOH model at --dt (else continuous).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="--schedule: the .npz file to write.")
@click.option("--margins", "margins", is_flag=True,
              help="Gain, phase, stability and disk margins at the plant input of the paper's K and the LQR "
                   "design, each loop broken at one actuator (the other closed).")
@click.option("--margins-figure", "margins_figure", type=click.Path(dir_okay=False), default=None,
              help="--margins: also write their Bode and Nyquist plots to this PNG file.")
@_json_option
def gains(params_file: str | None, dt: float, as_json: bool, schedule: bool = False, grid: int = 17,
          discrete: bool = False, output: str | None = None, margins: bool = False,
          margins_figure: str | None = None) -> None:
    """Linearize at the paper's equilibrium and design the LQR gains (Sec. 4.2).

    With --schedule: LQR designs at a grid of upright equilibria over the workspace, saved to -o FILE.npz
    with the rig's parameters (a scenario's [reference] schedule_file, or `track --schedule-file`, uses it).
    """
    from sipfbm.control import PAPER_K, dlqr, gain_comparison, lqr
    from sipfbm.model.dynamics import SIPFBM

    if schedule or output is not None:
        _gains_schedule(params_file, dt, grid, discrete, output, as_json)
        return

    from sipfbm.model.linearization import design_notes

    model = SIPFBM(_load_params(params_file))
    A, B = model.linearize()
    cont = lqr(A, B)
    if margins or margins_figure is not None:
        _gains_margins(A, B, {"paper": PAPER_K, "lqr": cont.K}, margins_figure, as_json)
        return
    with _options_named({"dt": "--dt"}):
        disc = dlqr(A, B, dt)
    comparison = gain_comparison(cont.K)
    if as_json:
        out = {
            "state": list(S.STATE_NAMES),
            "input": list(S.INPUT_NAMES),
            "z_eq": S.PAPER_EQUILIBRIUM.tolist(),
            "A": A.tolist(),
            "B": B.tolist(),
            "Q": cont.Q.tolist(),
            "G": cont.G.tolist(),
            "K": cont.K.tolist(),
            "K_discrete": disc.K.tolist(),
            "dt": dt,
            "eigenvalues": [[float(e.real), float(e.imag)] for e in cont.poles],
            "eigenvalues_discrete": [[float(e.real), float(e.imag)] for e in disc.poles],
            "paper_K": PAPER_K.tolist(),
            "comparison": comparison,
            "design_notes": list(design_notes(model.params)),
        }
        click.echo(dumps(out, indent=2))
        return
    for note in design_notes(model.params):
        click.echo(f"note: {note}")
    click.echo("Linearization at z_e = [0, 0, 0, pi/2, 0, 0, 0, 0]  (state: " + ", ".join(S.STATE_NAMES) + ")")
    click.echo("A =\n" + _fmt_matrix(A))
    click.echo("B =\n" + _fmt_matrix(B))
    click.echo("\nContinuous LQR, Q = diag(7, 6, 6, 7, 1e-4 x4), G = diag(18, 18); tau = -K (z - z_e)")
    click.echo("K =\n" + _fmt_matrix(cont.K, 4))
    click.echo(f"\nDiscrete LQR on the ZOH model, dt = {dt:g} s")
    click.echo("K_d =\n" + _fmt_matrix(disc.K, 4))
    click.echo("\nClosed-loop eigenvalues (continuous):")
    for e in cont.poles:
        click.echo(f"  {e.real:+.4f} {e.imag:+.4f}j")
    click.echo("\nGains vs the paper's printed K:")
    click.echo(f"  {'gain':5s} {'paper':>9s} {'computed':>10s} {'rel. diff':>10s}")
    for row in comparison:
        click.echo(f"  {row['gain']:5s} {row['paper']:9.4f} {row['computed']:10.4f} {100 * row['rel_diff']:+9.2f}%")


@cli.group(short_help="Five-bar direct and inverse kinematics (Sec. 3.1).")
def kinematics() -> None:
    """Five-bar kinematics (Sec. 3.1)."""


@kinematics.command(context_settings=_numeric_args)
@click.argument("q1", type=float)
@click.argument("q2", type=float)
@click.option("--branch", type=click.Choice(["+1", "-1"]), default="+1", show_default=True,
              help="Assembly branch: sign of sin(psi2 - psi1); the paper's is +1.")
@_params_option
@_json_option
def direct(q1: float, q2: float, branch: str, params_file: str | None, as_json: bool) -> None:
    """Base position (xb, yb) in m from the joint angles Q1, Q2 in rad."""
    from sipfbm.model import kinematics as kin

    for name, value in (("Q1", q1), ("Q2", q2)):  # a value in degrees read as radians, refused with the hint
        if math.isfinite(value) and abs(value) > 2 * math.pi:
            raise CLIError(f"{name} = {value:g} rad is more than a turn: the angles are in radians "
                           f"({value:g} deg = {math.radians(value):.6g} rad)")
    p = _load_params(params_file)
    b = int(branch)
    xb, yb = kin.direct(q1, q2, p, branch=b)
    beta1, beta2 = kin.passive_angles(q1, q2, p, branch=b)
    result = {"xb": float(xb), "yb": float(yb), "beta1": float(beta1), "beta2": float(beta2)}
    _print_result(result, as_json, units={"xb": "m", "yb": "m", "beta1": "rad", "beta2": "rad"})


@kinematics.command(context_settings=_numeric_args)
@click.argument("xb", type=float)
@click.argument("yb", type=float)
@click.option("--mode", type=click.Choice(["++", "+-", "-+", "--"]), default="++", show_default=True,
              help="Working mode: signs of beta1, beta2; the paper's is ++.")
@_params_option
@_json_option
def inverse(xb: float, yb: float, mode: str, params_file: str | None, as_json: bool) -> None:
    """Joint angles (q1, q2) in rad that put the base at XB, YB in m."""
    from sipfbm.model import kinematics as kin

    for name, value in (("XB", xb), ("YB", yb)):  # a position in mm read as metres, refused with the hint
        if math.isfinite(value) and abs(value) > 10.0:
            raise CLIError(f"{name} = {value:g} m is far beyond any five-bar: the positions are in metres "
                           f"({value:g} mm = {value / 1000:.6g} m)")
    p = _load_params(params_file)
    q1, q2 = kin.inverse(xb, yb, p, mode=mode)
    branch = kin.branch_of(q1, q2, xb, yb, p)
    beta1, beta2 = kin.passive_angles(q1, q2, p, branch=branch)
    result = {"q1": float(q1), "q2": float(q2), "beta1": float(beta1), "beta2": float(beta2)}
    _print_result(result, as_json, units={"q1": "rad", "q2": "rad", "beta1": "rad", "beta2": "rad"})


def _print_result(result: dict, as_json: bool, units: dict) -> None:
    if as_json:
        click.echo(dumps(result))
        return
    for key, value in result.items():
        click.echo(f"{key:6s} = {value:+.9f} {units[key]}")


def _fmt(value, unit="", prec=4) -> str:
    if value is None:
        return "-"
    return f"{value:.{prec}g}{(' ' + unit) if unit else ''}"


def _print_summary(summary: dict, files: list[str]) -> None:
    detail = "" if summary["status"] == "completed" else f": {summary['message']}"
    click.echo(f"status            {summary['status']}{detail}")
    click.echo(f"settling time     {_fmt(summary['settling_time_s'], 's')} (tilt within 0.5 deg to the end)")
    click.echo(f"peak tilt         {_fmt(summary['peak_tilt_deg'], 'deg')}")
    click.echo(f"peak torque       {_fmt(summary['peak_torque_Nm'], 'N m')}")
    errs = ", ".join(f"{k} {v:+.3g}" for k, v in summary["final_error_deg"].items())
    click.echo(f"final errors      {errs} deg (desired - actual)")
    click.echo(f"energy            {summary['energy_initial_J']:.6g} J -> {summary['energy_final_J']:.6g} J")
    click.echo(f"loop closure      max residual {summary['max_closure_residual_m']:.3g} m")
    click.echo(f"wall time         {summary['wall_time_s']:.3f} s, real-time factor "
               f"{_fmt(summary['real_time_factor'], 'x')}")
    for f in files:
        click.echo(f"wrote             {f}")


@cli.command(short_help="Simulate a scenario; write CSV, summary and figures.")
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
@_json_option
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

    with _options_named({**_cli_controller.OPTION_NAMES, "params": "--params", "estimator": "--estimator"}):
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
    click.echo(f"tracking error    RMS {_fmt(tr['rms_error_mm'], 'mm')}, peak {_fmt(tr['peak_error_mm'], 'mm')}; "
               f"after {tr['after_s']:.3g} s: RMS {_fmt(tr['rms_error_after_mm'], 'mm')}, "
               f"peak {_fmt(tr['peak_error_after_mm'], 'mm')}")


@cli.command(short_help="List the shipped scenarios, or print one's TOML (--show NAME).")
@click.option("--show", "show", metavar="NAME", default=None,
              help="Print the TOML of the shipped scenario NAME, to start a file of your own from "
                   "(`sipfbm scenarios --show paper-simulation > mine.toml`).")
@_json_option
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

    def seconds(v):
        return "-" if v is None else f"{v:.3f} s"

    rows = [("runs", f"{s['runs']} of {s['t_final_s']:g} s at {1 / s['dt_s']:g} Hz from tilts up to "
                     f"{s['max_tilt_deg']:g} deg (seed {s['seed']})"),
            ("controller", f"{s['gains']} gains, torque limit {limit}"),
            ("balanced", f"{s['balanced']} of {s['runs']} (completed, the tilt within "
                         f"{math.degrees(SETTLING_BAND):g} deg at the end)"),
            ("stopped early", stops),
            ("settling time", f"median {seconds(s['settling_time_median_s'])}, "
                              f"p95 {seconds(s['settling_time_p95_s'])} (balanced runs)"),
            ("peak tilt", f"{s['peak_tilt_max_deg']:.2f} deg"),
            ("peak torque", f"{s['peak_torque_max_Nm']:.3f} N m"),
            ("wall time", f"{s['wall_time_s']:.2f} s ({s['runs_per_s']:.0f} runs/s, {s['workers']} workers)")]
    lines = [f"{name:14s} {value}" for name, value in rows]
    lines += [f"  {name}: {StopCode[name].meaning}" for name in s["stops"]]
    return "\n".join(lines)


@cli.command(short_help="Monte Carlo of closed-loop runs from random tilts.")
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
@_params_option
@_json_option
def sweep(runs: int, t_final: float, dt: float, max_tilt_deg: float, gains: str, seed: int, tau_limit: float,
          workers: int | None, params_file: str | None, as_json: bool) -> None:
    """Monte Carlo: RUNS closed-loop runs at 1 kHz ZOH from random initial tilts, on all cores."""
    import math

    from sipfbm.sim import sweep as sw
    from sipfbm.control import design_controller
    from sipfbm.model.dynamics import SIPFBM

    with _options_named({"t_final": "--t-final", "dt": "--dt", "max_tilt": "--max-tilt-deg", "seed": "--seed",
                         "runs": "--runs", "workers": "--workers", "fall_limit": "--t-final",
                         "tau_limit": "--tau-limit"}):
        params = _load_params(params_file)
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


@cli.command("run", short_help="Balance the rig in real time at 1 kHz (sim or comedi).")
@click.option("--plant", "plant_kind", type=click.Choice(["sim", "comedi"]), default="sim", show_default=True,
              help="sim: a simulated rig in its own process, on a socket pair it inherits (no port); "
                   "comedi: a Sensoray 626 board.")
@click.option("--duration", type=float, default=10.0, show_default=True, help="Length of the run, s.")
@click.option("--gains", type=click.Choice(["paper", "lqr", "dlqr"]), default=None,
              help="The LQR gains (default paper, unless the scenario's file names a controller).")
@_cli_controller.controller_option
@_cli_controller.plan_option
@_cli_controller.allow_code_option
@click.option("--scenario", "scenario_name", default="paper-experiment", show_default=True,
              help="Start, encoders and knocks of the simulated rig (a shipped name or a TOML file).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="CSV log of every cycle (default: sipfbm-run-YYYYmmdd-HHMMSS.csv); an existing file is "
                   "never overwritten unless --overwrite.")
@click.option("--overwrite", is_flag=True, help="Allow --log to replace an existing file.")
@click.option("--period", type=float, default=1e-3, show_default=True, help="Sampling period, s.")
@click.option("--cutoff-hz", type=float, default=20.0, show_default=True, help="Velocity-estimate filter, Hz.")
@click.option("--tau-limit", type=float, default=1.0, show_default=True, help="Supervisor torque limit, N m.")
@click.option("--tilt-limit-deg", type=float, default=20.0, show_default=True, help="Supervisor tilt limit, deg.")
@click.option("--tracking-limit-mm", type=float, default=10.0, show_default=True,
              help="A tracking scenario's supervisor: stop when the base is this far from the reference, mm.")
@click.option("--watchdog-ms", type=float, default=20.0, show_default=True,
              help="Watchdog: stop when no reading arrives, or a cycle runs late, for this long, ms.")
@click.option("--latency-us", type=click.FloatRange(min=0.0), default=0.0, show_default=True, help="sim: answer latency, us.")
@click.option("--loss", type=float, default=0.0, show_default=True, help="sim: packet-loss probability.")
@click.option("--seed", type=int, default=0, show_default=True, help="sim: seed of the packet loss.")
@click.option("--calibration", type=click.Path(dir_okay=False), default=None, help="comedi: calibration TOML.")
@click.option("--rt-priority", type=click.IntRange(0, 99), default=50, show_default=True,
              help="SCHED_FIFO priority of the loop when permitted (0: ordinary scheduling).")
@click.option("--spin-us", type=click.FloatRange(min=0.0), default=300.0, show_default=True,
              help="The loop sleeps until this long before each deadline, then spins, us; at least the period: "
                   "never sleeps (best on a VM; needs --rt-priority 0).")
@click.option("--lock-memory", is_flag=True, help="Lock the process's memory (mlockall) for the run when permitted.")
@click.option("--live", "live_port", type=click.IntRange(0, 65535), is_flag=False, flag_value=0, default=None,
              metavar="[PORT]", help="Serve a live 3-D view of the run (the URL, with a per-run token, is printed "
                                     "on stderr); PORT 0 or none: a free port.")
@click.option("--live-host", default="127.0.0.1", show_default=True,
              help="--live: the address to listen on; any but loopback lets anyone on the network who has the "
                   "URL watch (no TLS, no authentication beyond the URL's token).")
@click.option("--estimator", "estimator", type=click.Choice(["filter", "kalman", "ekf"]), default=None,
              help="Feed the controller a state estimate from the measured angles, as simulate --estimator "
                   "(its encoder model: the scenario's sensors).")
@click.option("--excite", default=None, help="Add an excitation torque for identification, as simulate --excite "
              "(sipfbm.scenario.excitation); its spec goes into the log's summary (LOG.json).")
@_params_option
@_json_option
def run_cmd(plant_kind, duration, gains, scenario_name, log_path, period, cutoff_hz, tau_limit, tilt_limit_deg,
            watchdog_ms, latency_us, loss, seed, calibration, rt_priority, as_json, overwrite=False,
            spin_us=300.0, lock_memory=False, params_file=None, tracking_limit_mm=10.0, live_port=None,
            live_host="127.0.0.1", controller_spec=None, plan_file=None, excite=None, allow_code=False,
            estimator=None) -> None:
    """Balance the pendulum in real time at 1 kHz (the paper's experiment, Sec. 4.3.2).

    Exit status: 0 when the run completed, 1 when the supervisor, the watchdog,
    the plant, the log (a full disk) or a signal stopped it (outputs zeroed,
    drives disabled, the summary printed), or when the log's last rows or
    summary could not be written; 2 on bad input.
    """
    import contextlib
    import math

    from sipfbm.scenario import spec as sc
    from sipfbm.realtime.controlled import SummaryLog, run_config
    from sipfbm.realtime.runner import run_loop
    from sipfbm.realtime.scheduling import stop_on_signals
    from sipfbm.viz.live import live_view, run_end

    # From here a Ctrl-C or SIGTERM stops the run (one during the start opens nothing) and never interrupts the
    # command: the report is printed whatever follows, and after a signal the command exits ignoring the next ones.
    with stop_on_signals(ignore_after_a_signal=True) as stop, contextlib.ExitStack() as live_stack:
        with _options_named(_RUN_OPTIONS):
            config = run_config(
                controller=controller_spec, plan=plan_file,
                scenario=sc.load(scenario_name, allow_code=allow_code), plant=plant_kind, duration_s=duration, period_s=period, gains=gains,
                params=None if params_file is None else Parameters.from_toml(params_file), cutoff_hz=cutoff_hz,
                tau_limit=tau_limit, tilt_limit=math.radians(tilt_limit_deg), watchdog_s=watchdog_ms * 1e-3,
                latency_s=latency_us * 1e-6, loss=loss, seed=seed, calibration=calibration, rt_priority=rt_priority,
                spin_s=spin_us * 1e-6, lock_memory=lock_memory, log_path=log_path, overwrite=overwrite,
                tracking_limit=tracking_limit_mm * 1e-3)
            plant, controller, supervisor = config.make_plant(), config.controller(), config.supervisor()
            view = live_stack.enter_context(live_view(live_port, config.rig_params, period_s=config.period_s,
                                                      host=live_host, branch=supervisor.branch,
                                                      knocks=config.description()["knocks"],
                                                      title=f"sipfbm run {scenario_name}"))
            if excite is not None:
                from sipfbm.scenario.excitation import Excited, parse_spec

                controller = excited = Excited(controller, parse_spec(excite))
            if estimator is not None:  # around the excitation: the estimator knows the whole applied torque
                from sipfbm.estimation import with_estimator

                controller = with_estimator(controller, estimator, config.rig_params, config.period_s,
                                            config.scenario.sensors)
            log = SummaryLog(_open_log(config), config)
            if excite is not None:
                from sipfbm.scenario.excitation import ExcitedLog

                log = ExcitedLog(log, excited.spec)
        name = config.name + ("" if estimator is None else f" + {estimator}")
        click.echo(f"running {duration:g} s at {1 / period:g} Hz on the {plant_kind} plant "
                   f"(controller: {name}, log: {log.path}); Ctrl-C stops cleanly", err=True)
        if view is not None:
            click.echo(f"live view: {view.url}", err=True)
        result = run_loop(plant, controller, supervisor, duration_s=config.duration_s, period_s=config.period_s,
                          cutoff_hz=config.cutoff_hz, log=log, rt_priority=config.rt_priority or None,
                          spin_s=config.spin_s, lock_memory=config.lock_memory, stop=stop,
                          tap=None if view is None else view.ring)
        if view is not None:
            view.finish(*run_end(result))
        summary = result.summary()
        if plant_kind == "sim":
            summary["plant"] = "sim"
        summary.update(log.extra)
        if estimator is not None:
            summary["estimator"] = estimator
        if as_json:
            click.echo(dumps(summary, indent=2))
        else:
            _print_run(summary, result.timing_warning())
            _cli_controller.echo_controller(summary)
    if result.stop_reason != "completed" or result.log_error:
        sys.exit(1)


#: The library's names of the run's settings, and the options of `sipfbm run` that set them.
_RUN_OPTIONS = {"duration_s": "--duration", "period_s": "--period", "gains": "--gains", "plant": "--plant",
                "controller": "--controller", "plan": "--plan", "estimator": "--estimator",
                "cutoff_hz": "--cutoff-hz", "tau_limit": "--tau-limit", "tilt_limit": "--tilt-limit-deg",
                "tracking_limit": "--tracking-limit-mm",
                "watchdog_s": "--watchdog-ms", "read_timeout": "--watchdog-ms", "max_late_periods": "--watchdog-ms",
                "latency_s": "--latency-us", "loss": "--loss", "seed": "--seed", "calibration": "--calibration",
                "rt_priority": "--rt-priority", "spin_s": "--spin-us", "log_path": "--log", "scenario": "--scenario",
                "knocks": "--scenario", "params": "--params", "live": "--live"}


class _options_named:
    """Within it, a SettingsError becomes a CLIError that starts with the options it names (via ``exc.settings``)."""

    def __init__(self, options: dict[str, str]) -> None:
        self.options = options

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:
        from sipfbm.core.errors import SettingsError

        if isinstance(exc, SettingsError):
            named = list(dict.fromkeys(self.options.get(name, name) for name in exc.settings))
            raise CLIError(f"{', '.join(named)}: {exc}" if named else str(exc)) from None
        return False


def _open_log(config):
    try:
        return config.open_log()
    except OSError as exc:
        raise CLIError(f"cannot write the log {str(config.resolved_log_path())!r}: {exc.strerror or exc}") from None


def _print_run(summary: dict, warning: str | None) -> None:
    click.echo(f"stop reason       {summary['stop_reason']}")
    click.echo(f"balanced          {summary['balanced']} (max tilt {summary['max_tilt_deg']:.2f} deg, "
               f"final {summary['final_tilt_deg']:.2f} deg)")
    elapsed = summary.get("elapsed_s")
    timing = "" if elapsed is None else (f" in {elapsed:.3f} s elapsed ({_fmt(summary.get('effective_rate_hz'), 'Hz')}"
                                         f", deadlines missed {summary.get('deadlines_missed')})")
    click.echo(f"cycles            {summary['cycles']}{timing}, packets lost {summary['packets_lost']}, "
               f"torque clipped in {summary['torque_clipped_cycles']}")
    click.echo(f"period            p50 {_fmt(summary['period_p50_us'], 'us')}, p99 "
               f"{_fmt(summary['period_p99_us'], 'us')} (p99 error {_fmt(summary['period_error_p99_us'], 'us')})")
    click.echo(f"lateness          worst {_fmt(summary['worst_late_us'], 'us')}, overruns {summary['overruns']}")
    click.echo(f"controller        p50 {_fmt(summary['compute_p50_us'], 'us')}, "
               f"p99 {_fmt(summary['compute_p99_us'], 'us')}")
    click.echo(f"scheduler         {summary['scheduler']}")
    if summary.get("slow_controller"):
        sc = summary["slow_controller"]
        click.echo(f"slow controller   {sc['worker']} every {sc['period_s'] * 1e3:g} ms: updates {sc['updates']} of "
                   f"{sc['requests']}, failures {sc['failures']}, stale cycles {sc['stale_cycles']}, on LQR "
                   f"{sc['fallback_cycles']}, solve p50 {_fmt(sc['solve_p50_ms'], 'ms')}, "
                   f"worst {_fmt(sc['solve_worst_ms'], 'ms')}")
    if summary.get("tracking"):
        tr = summary["tracking"]
        click.echo(f"tracking error    RMS {_fmt(tr['rms_error_mm'], 'mm')}, peak {_fmt(tr['peak_error_mm'], 'mm')} "
                   f"(measured base against the reference; the supervisor's limit {tr['limit_mm']:g} mm)")
    click.echo(f"log               {summary['log']} (the run's description: {summary['log']}.json)")
    if summary.get("log_error"):
        click.echo(f"log error         {summary['log_error']}")
    if warning:
        click.echo(f"warning           {warning}")
    if summary.get("hint"):
        click.echo(f"hint              {summary['hint']}")


@cli.command(short_help="Figures of a run log or a trajectory.csv.")
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for the figures (default: beside the log, in LOG-figures/).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="The rig's parameters (TOML), for a run log whose description records none.")
def plot(log: str, out_dir: str | None, params_file: str | None) -> None:
    """Draw the figures of `sipfbm simulate` from a run log (or a trajectory.csv)."""
    from sipfbm.analysis.readers import read_run

    path = Path(log)
    with _options_named({"params": "--params"}):
        traj = read_run(path, params=None if params_file is None else Parameters.from_toml(params_file))
    out = Path(out_dir) if out_dir else path.with_name(path.stem + "-figures")
    files = traj.plot(out, title=path.stem)
    if traj.meta.get("rows_dropped"):
        click.echo(f"note: {traj.message}", err=True)
    for f in files:
        click.echo(f"wrote {f}")


def _size(text: str | None) -> tuple[int, int] | None:
    """``"WxH"`` as (width, height), for ``animate --size``."""
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit()):
        raise CLIError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}")
    return int(w), int(h)


@cli.command(short_help="A run as an MP4, a GIF or an HTML 3-D viewer.")
@click.argument("run")
@click.option("-o", "--output", "output", metavar="FILE", required=True,
              help="FILE.mp4, FILE.gif or FILE.html (written all or nothing).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Run seconds per second of video (0.25: four times slower).")
@click.option("--fps", type=float, default=None, help="Frames per second (default 30 for MP4, 25 for GIF).")
@click.option("--size", "size", default=None, help="WIDTHxHEIGHT, pixels (default 640x480; GIF 400x300).")
@click.option("--hold", type=float, default=1.0, show_default=True, help="Seconds the last frame is held.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="The rig's parameters (TOML) for a run file (default: a run log's own, else Table 1).")
@_cli_controller.allow_code_option
def animate(run: str, output: str, speed: float, fps: float | None, size: str | None, hold: float,
            params_file: str | None, allow_code: bool = False) -> None:
    """Show RUN (a trajectory.csv, a run log, or a scenario, simulated first) moving in 3-D.

    MP4 and GIF need the [viz] extra (MuJoCo, imageio-ffmpeg, Pillow); HTML needs nothing more.
    """
    from sipfbm.viz.animate import animate as write_animation, load_source, output_kind

    names = {"params": "--params", "output": "--output", "speed": "--speed", "fps": "--fps", "size": "--size",
             "hold": "--hold"}
    with _options_named(names):
        output_kind(output)  # a bad extension is found before a run is simulated
        traj, params = load_source(run, None if params_file is None else Parameters.from_toml(params_file),
                                   allow_code=allow_code)
        result = write_animation(traj, output, params=params, speed=speed, fps=fps, size=_size(size), hold=hold,
                                 title=Path(run).stem)
    click.echo(f"wrote {result.path} ({result.frames} frames, {result.duration:.2f} s, "
               f"{result.size / 1e6:.2f} MB" + (f", {result.render_ms:.0f} ms/frame render with "
                                                 f"{result.backend}" if result.backend else "") + ")")


@cli.group()
def export() -> None:
    """Export the rig to other tools."""


@export.command("mjcf")
@_params_option
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="Write the MJCF here (default: standard output).")
@click.option("--timestep", type=float, default=1e-3, show_default=True, help="MuJoCo timestep, s.")
def export_mjcf(params_file: str | None, output: str | None, timestep: float) -> None:
    """A MuJoCo model (MJCF) of the same rig: joints q1, beta1, phi, theta, q2, beta2; motors tau1, tau2."""
    from sipfbm.export.mjcf import mjcf

    try:
        text = mjcf(_load_params(params_file), timestep=timestep)
    except (ValueError, TypeError) as exc:
        raise CLIError(str(exc)) from None
    if output is None:
        click.echo(text, nl=not text.endswith("\n"))
        return
    from sipfbm.core.outputs import write_text

    write_text(output, text)
    click.echo(f"wrote {output}")


@cli.command(short_help="Regenerate (or --check) the generated model code.")
@click.option("--check", is_flag=True, help="Exit 1 if the committed generated code is stale.")
def codegen(check: bool) -> None:
    """Regenerate the generated modules from the SymPy derivation (needs sympy).

    src/sipfbm/model/numeric_generated.py (the numeric model), model/casadi_generated.py (the CasADi model) and
    model/regressor_generated.py (the identification regressor).
    """
    from sipfbm.core.extras import require

    require("sympy", extra="symbolic", purpose="sipfbm codegen", dist="SymPy")  # else one line, exit status 2
    from sipfbm.symbolic import codegen as cg, codegen_casadi as cgc, regressor as cgr

    if check:
        results = [cg.check(), cgc.check(), cgr.check()]
        for ok, message in results:
            click.echo(message, err=not ok)
        if not all(ok for ok, _ in results):
            sys.exit(1)
        return
    for module in (cg, cgc, cgr):
        click.echo(f"wrote {module.write()}")


@cli.command("compile", short_help="Compile the numba kernels now, into numba's disk cache.")
@click.option("--jobs", type=click.IntRange(1, 64), default=2, show_default=True, help="Processes to compile in.")
@click.option("--only", "only", multiple=True, type=click.Choice(["lockstep", "continuous", "envs", "sampled", "batch"]),
              help="Only these groups (repeatable); default all.")
@_json_option
def compile_cmd(jobs: int, only: tuple[str, ...], as_json: bool) -> None:
    """Compile every kernel a command uses before its first use (a second call only loads the cache).

    Worth running once after installing, and before the first `sipfbm run` on a rig.
    """
    from sipfbm.cli.precompile import precompile

    seconds = precompile(jobs=jobs, tasks=only or None)
    if as_json:
        click.echo(dumps({"seconds": seconds}, indent=2))
        return
    for name, s in seconds.items():
        click.echo(f"{name:<12s} {s:7.2f} s")


def _gains_margins(A, B, designs: dict, figure: str | None, as_json: bool) -> None:
    """``gains --margins``: the loop margins of each design, a table or JSON, and optionally the figure."""
    from sipfbm.control.margins import input_margins

    out = {name: [m.to_dict() for m in input_margins(A, B, K)] for name, K in designs.items()}
    if figure is not None:
        from sipfbm.analysis import plots
        from sipfbm.core.outputs import staged_path

        fig = plots.plot_margins(A, B, designs)
        with staged_path(figure, ".png") as tmp:  # a temporary file renamed into place
            fig.savefig(tmp, format="png", dpi=plots.DPI)
    if as_json:
        click.echo(dumps({"loops": out, "figure": figure}, indent=2))
        return
    click.echo("Margins at the plant input, the loop broken at one actuator (the other closed); "
               "tau = -K (z - z_e) on the linearization")
    click.echo(f"  {'design':7s} {'loop':5s} {'gain margins':>22s} {'phase margin':>13s} {'at':>10s} "
               f"{'|1+L| min':>10s} {'disk alpha':>11s} {'disk gains':>15s} {'disk phase':>11s}")
    for name, loops in out.items():
        for m in loops:
            gms = ", ".join(f"{g:.3g}" for g in m["gain_margins"]) or "none"
            lo, hi = m["disk_gain_range"]
            click.echo(f"  {name:7s} {m['actuator']:5s} {gms:>22s} {m['phase_margin_deg']:12.2f}° "
                       f"{m['gain_crossover']:7.2f} r/s {m['stability_margin']:10.3f} {m['disk_margin']:11.3f} "
                       f"{lo:7.3f}-{hi:<7.3f} {m['disk_phase_margin_deg']:10.2f}°")
    click.echo("  (gain margins below 1 are reductions that destabilize: the plant is open-loop unstable)")
    if figure is not None:
        click.echo(f"wrote             {figure}")


def _gains_schedule(params_file, dt, grid, discrete, output, as_json) -> None:
    """`gains --schedule`: design, save, print."""
    from sipfbm.control.schedule import design_schedule

    if output is None:
        raise CLIError("--schedule needs -o FILE.npz (where to save the schedule)")
    with _options_named({"grid": "--grid", "dt": "--dt", "bounds": "--grid", "schedule": "-o"}):
        params = _load_params(params_file)
        prepare_directory(Path(output).parent if str(Path(output).parent) else ".")
        sched = design_schedule(params, grid=grid, dt=dt if discrete else None)
        path = sched.save(output)
    out = {"file": str(path), "nodes": int(len(sched.nodes)), "grid": grid,
           "spacing_mm": [1e3 * v for v in sched.spacing], "dt": sched.dt, "margin": sched.margin,
           "design": "discrete LQR (ZOH)" if discrete else "continuous LQR"}
    if as_json:
        click.echo(dumps(out, indent=2))
        return
    click.echo(f"gain schedule     {out['nodes']} designs ({out['design']}) on a {grid} x {grid} grid, spacing "
               f"{out['spacing_mm'][0]:.1f} x {out['spacing_mm'][1]:.1f} mm, singularity margin {sched.margin:g}")
    click.echo(f"wrote             {path}")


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
        rig = _load_params(params_file)
        data["parameters"] = {k: getattr(rig, k) for k in Parameters.__dataclass_fields__}
    return sc.from_dict(data, f"track {kind}", base_dir=Path.cwd())


@cli.command(short_help="Carry the balanced pendulum along a reference (a tracking run).")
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
@_params_option
@_json_option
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


@cli.command(short_help="Map reach, singularities and where gains stabilize.")
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default="sipfbm-workspace",
              show_default=True, help="Directory for workspace.png and workspace.json.")
@click.option("--resolution", type=int, default=41, show_default=True, help="Points per axis.")
@click.option("--schedule-file", type=click.Path(dir_okay=False), default=None,
              help="Map a saved schedule (default: design one for the rig).")
@_params_option
@_json_option
def workspace(out_dir: str, resolution: int, schedule_file: str | None, params_file: str | None,
              as_json: bool) -> None:
    """The reachable base workspace (mode ++), both singularity curves, the references' margin, and the
    stability margin of the paper's fixed K and of the gain schedule at every upright equilibrium."""
    from sipfbm.analysis import plots
    from sipfbm.control.schedule import GainSchedule
    from sipfbm.core.outputs import Staged
    from sipfbm.sim.workspace import workspace_map

    with _options_named({"resolution": "--resolution", "schedule": "--schedule-file"}):
        params = _load_params(params_file)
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
               f"{_fmt(summary['schedule_worst_real_part'], '1/s')})")
    for f in files:
        click.echo(f"wrote             {f}")


from sipfbm.cli.benchmark import benchmark as _benchmark_cmd, roa as _roa_cmd; cli.add_command(_benchmark_cmd); cli.add_command(_roa_cmd)  # noqa: E402,E702
from sipfbm.cli.plan import plan as _plan_cmd; cli.add_command(_plan_cmd)  # noqa: E402,E702
from sipfbm.cli.identify import identify as _identify_cmd; cli.add_command(_identify_cmd)  # noqa: E402,E702

def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``sipfbm`` console script; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).
    """
    from sipfbm.realtime.scheduling import abort_on_signals

    # The first Ctrl-C or SIGTERM ends the command through every `finally` (outputs discarded, children reaped);
    # the later ones are ignored, so that they cannot interrupt that clean-up or the exit.
    with abort_on_signals() as signals:
        return _run_cli(argv, signals)


def _run_cli(argv: list[str] | None, signals) -> int:
    """:func:`main`'s body: the command's exit status, an error as one line (``signals``: :func:`abort_on_signals`'s)."""
    try:
        cli.main(args=argv, prog_name="sipfbm", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except SystemExit as exc:  # a command that ends with sys.exit(status), e.g. a run the supervisor stopped
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except (click.exceptions.Abort, KeyboardInterrupt):
        # The command is over: the interrupt, freed once handled here, is not one that C code swallowed
        # (else the abort would send the signal again, into the exit).
        signals.active = False
        by = "" if signals.first in (None, signal.SIGINT) else f" by {signal.Signals(signals.first).name}"
        click.echo(f"sipfbm: aborted{by}", err=True)
        return 2
    except click.ClickException as exc:  # usage errors included
        click.echo(error_line(exc.format_message()), err=True)
        return 2
    except (SipfbmError, OSError) as exc:
        if os.environ.get("SIPFBM_DEBUG"):  # the whole story (a plug-in's own traceback is the cause)
            traceback.print_exception(exc, file=sys.stderr)
        click.echo(error_line(str(exc)), err=True)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
