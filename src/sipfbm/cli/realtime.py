"""``sipfbm run``: balance the rig (simulated or on a Sensoray 626 board) in real time, and its report.

Registered in :mod:`sipfbm.cli.commands`; heavy imports happen inside the command.
"""

from __future__ import annotations

import sys

import click

import sipfbm.cli.controller as _cli_controller
from sipfbm.cli.common import CLIError, fmt, json_option, options_named, params_option
from sipfbm.core.outputs import dumps
from sipfbm.core.params import Parameters


@click.command("run", short_help="Balance the rig in real time at 1 kHz (sim or comedi).")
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
@params_option
@json_option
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
        with options_named(_RUN_OPTIONS):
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
    timing = "" if elapsed is None else (f" in {elapsed:.3f} s elapsed ({fmt(summary.get('effective_rate_hz'), 'Hz')}"
                                         f", deadlines missed {summary.get('deadlines_missed')})")
    click.echo(f"cycles            {summary['cycles']}{timing}, packets lost {summary['packets_lost']}, "
               f"torque clipped in {summary['torque_clipped_cycles']}")
    click.echo(f"period            p50 {fmt(summary['period_p50_us'], 'us')}, p99 "
               f"{fmt(summary['period_p99_us'], 'us')} (p99 error {fmt(summary['period_error_p99_us'], 'us')})")
    click.echo(f"lateness          worst {fmt(summary['worst_late_us'], 'us')}, overruns {summary['overruns']}")
    click.echo(f"controller        p50 {fmt(summary['compute_p50_us'], 'us')}, "
               f"p99 {fmt(summary['compute_p99_us'], 'us')}")
    click.echo(f"scheduler         {summary['scheduler']}")
    if summary.get("slow_controller"):
        sc = summary["slow_controller"]
        click.echo(f"slow controller   {sc['worker']} every {sc['period_s'] * 1e3:g} ms: updates {sc['updates']} of "
                   f"{sc['requests']}, failures {sc['failures']}, stale cycles {sc['stale_cycles']}, on LQR "
                   f"{sc['fallback_cycles']}, solve p50 {fmt(sc['solve_p50_ms'], 'ms')}, "
                   f"worst {fmt(sc['solve_worst_ms'], 'ms')}")
    if summary.get("tracking"):
        tr = summary["tracking"]
        click.echo(f"tracking error    RMS {fmt(tr['rms_error_mm'], 'mm')}, peak {fmt(tr['peak_error_mm'], 'mm')} "
                   f"(measured base against the reference; the supervisor's limit {tr['limit_mm']:g} mm)")
    click.echo(f"log               {summary['log']} (the run's description: {summary['log']}.json)")
    if summary.get("log_error"):
        click.echo(f"log error         {summary['log_error']}")
    if warning:
        click.echo(f"warning           {warning}")
    if summary.get("hint"):
        click.echo(f"hint              {summary['hint']}")
