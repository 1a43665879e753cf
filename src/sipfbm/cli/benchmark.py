"""``sipfbm benchmark`` and ``sipfbm roa``: the robustness benchmark and region-of-attraction estimates.

Registered in :mod:`sipfbm.cli.commands`; heavy imports happen inside the commands. Errors are
:class:`sipfbm.core.errors.SipfbmError` subclasses, which ``sipfbm``'s ``main()`` prints as
one line with exit status 2.
"""

from __future__ import annotations

import sys

import click

from sipfbm.cli.output import error_line, progress
from sipfbm.core.errors import SettingsError

_SCHEDULER_HELP = ("Run on the Dask scheduler at this address: tcp://HOST:PORT, or tls://HOST:PORT with the "
                   "client's TLS credentials in the Dask configuration.")


def _executor_options(command):
    """``--workers``, ``--scheduler`` and ``--dask-local``: where the runs of ``benchmark`` and ``roa`` go."""
    from sipfbm.benchmark.engine import MAX_LOCAL_WORKERS

    for option in reversed([
        click.option("--workers", type=click.IntRange(1, 1024), default=None,
                     help="Local threads (default: all CPUs)."),
        click.option("--scheduler", default=None, help=_SCHEDULER_HELP),
        click.option("--dask-local", "dask_local", type=click.IntRange(1, MAX_LOCAL_WORKERS), default=None,
                     help="Start a local Dask cluster of N worker processes (on 127.0.0.1, TLS with credentials "
                          "made for this run, no dashboard)."),
    ]):
        command = option(command)
    return command


@click.command(short_help="Score controllers on the robustness criteria.")
@click.argument("controllers", nargs=-1)
@click.option("--runs-per-criterion", type=int, default=640, show_default=True,
              help="Runs of each criterion for each controller.")
@click.option("--criteria", default=None, help="Comma-separated criteria (default: the eight of the board; 'friction' and 'rotor', "
                   "a mismatch of the motors' viscous friction or rotor inertia, on request).")
@click.option("--t-final", "t_final", type=float, default=None,
              help="Duration of a run, s (default 5; with --plan, the plan's duration + 3).")
@click.option("--plan", "plan_file", type=click.Path(dir_okay=False), default=None,
              help="A plan.npz of 'sipfbm plan': runs start at its start and must end within 1 mm of its goal; "
                   "controller 'tvlqr' (the default) follows it.")
@click.option("--seed", type=int, default=0, show_default=True)
@_executor_options
@click.option("--resume", "resume", type=click.Path(file_okay=False), default=None,
              help="Finish the benchmark in DIR (same options as when it started).")
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Write chunk files, benchmark.json, scores.csv and comparison.png here.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of the nominal rig (controllers are designed on it).")
@click.option("--no-figure", is_flag=True, help="Do not draw comparison.png.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def benchmark(controllers, runs_per_criterion, criteria, t_final, plan_file, seed, workers, scheduler, dask_local,
              resume, out_dir, params_file, no_figure, as_json) -> None:
    """Score CONTROLLER ... (built-in names, or module:factory; default: lqr dlqr; with --plan: tvlqr) on
    the robustness criteria: model mismatch, encoder resolution, measurement noise, torque noise, actuator
    lag, delay, knocks, initial tilt (and, with --criteria, friction and rotor inertia mismatch)."""
    from dataclasses import asdict

    from sipfbm.benchmark import Plan, run_benchmark
    from sipfbm.benchmark.report import check_report_targets, write_report
    from sipfbm.core.params import Parameters

    directory = _directory(out_dir, resume)
    params = Parameters() if params_file is None else Parameters.from_toml(params_file)
    names = tuple(criteria.split(",")) if criteria else None
    move, t_final = _move(plan_file, params, t_final)
    default = ("lqr", "dlqr") if move is None else ("tvlqr",)
    plan = Plan(controllers=tuple(controllers) or default,
                **({"criteria": names} if names else {}), runs_per_criterion=runs_per_criterion, seed=seed,
                t_final=t_final, params=asdict(params), move=move)
    executor = _executor(workers, scheduler, dask_local)
    from sipfbm.benchmark.move import controller_of

    for spec in plan.controllers:  # before any directory is touched
        controller_of(spec, plan.parameters(), plan.dt, plan.move)
    store = None
    if directory is not None:
        from sipfbm.benchmark.store import ChunkStore

        check_report_targets(directory)
        store = ChunkStore(directory, plan, resume=resume is not None)

        for line in store.damaged:  # before the bar: each chunk named, then run again
            click.echo(error_line(line), err=True)
    with executor, progress(plan.total_runs, "benchmark") as bar:  # connected before the bar is drawn
        result = run_benchmark(plan, executor, store, progress=bar.update)
    files = write_report(result, directory, figure=not no_figure) if directory is not None else []
    if as_json:
        from sipfbm.core.outputs import dumps

        out = result.to_dict()
        out["files"] = [str(f) for f in files]
        click.echo(dumps(out, indent=2))
        return
    click.echo(result.table())
    click.echo(f"{plan.total_runs} runs in {result.wall_time_s:.1f} s ({result.executor})")
    for f in files:
        click.echo(f"wrote {f}")


def _move(plan_file, params, t_final):
    """The benchmark's move (None without --plan) and the duration of a run, s."""
    if plan_file is None:
        return None, 5.0 if t_final is None else t_final
    from sipfbm.benchmark.move import SETTLE_S, decode, move_data

    move = move_data(plan_file, params)
    return move, decode(move).duration + SETTLE_S if t_final is None else t_final


def _directory(out_dir, resume):
    if resume is not None and out_dir is not None and out_dir != resume:
        raise SettingsError("--resume DIR writes into DIR; give -o only without --resume (or the same DIR)",
                            ("resume", "output"))
    return resume if resume is not None else out_dir


def _executor(workers, scheduler, dask_local):
    from sipfbm.benchmark.engine import DaskExecutor, LocalExecutor

    if scheduler is not None and dask_local is not None:
        raise SettingsError("give --scheduler or --dask-local, not both", ("scheduler",))
    if (scheduler is not None or dask_local is not None) and workers is not None:
        raise SettingsError("--workers is for local threads; a Dask cluster has its own workers", ("workers",))
    if scheduler is not None or dask_local is not None:
        return DaskExecutor(scheduler, dask_local)
    return LocalExecutor(workers)




@click.command(short_help="Region of attraction: success maps and a Lyapunov estimate.")
@click.argument("controller", default="lqr")
@click.option("--grid", type=int, default=41, show_default=True, help="Points per axis of each slice.")
@click.option("--samples", type=int, default=4000, show_default=True, help="Random full-state starts.")
@click.option("--t-final", "t_final", type=float, default=5.0, show_default=True, help="Duration of a run, s.")
@click.option("--seed", type=int, default=0, show_default=True)
@_executor_options
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Write roa.json and roa.png here.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="TOML file of the rig.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def roa(controller, grid, samples, t_final, seed, workers, scheduler, dask_local, out_dir, params_file,
        as_json) -> None:
    """Success maps of CONTROLLER (default lqr) on the (phi, theta), (phi, dphi), (theta, dtheta) and base
    (xb, yb) slices, and the largest level set of z^T P z found by sampling to balance everywhere."""
    from sipfbm.benchmark import roa as R
    from sipfbm.core.outputs import Staged, dumps
    from sipfbm.core.params import Parameters

    params = Parameters() if params_file is None else Parameters.from_toml(params_file)
    executor = _executor(workers, scheduler, dask_local)
    if out_dir is not None:
        from sipfbm.core.outputs import prepare_directory

        prepare_directory(out_dir)
    result = R.estimate(controller, params, grid=grid, samples=samples, t_final=t_final, seed=seed,
                        executor=executor)
    summary = result.to_dict()
    files = []
    if out_dir is not None:
        from sipfbm.benchmark.plots import plot_roa

        fig = plot_roa(result)
        with Staged(out_dir) as staged:
            staged.write_text("roa.json", dumps(summary, indent=2) + "\n")
            staged.write("roa.png", lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
            files = staged.commit()
    summary["files"] = [str(f) for f in files]
    if as_json:
        click.echo(dumps(summary, indent=2))
        return
    click.echo(f"controller {controller}: level set V < {result.level:.4g}; random starts in the box: "
               f"{100 * result.box_success:.1f} % balanced, {100 * result.box_level_set:.1f} % inside the level set "
               f"(exact ellipsoid/box {100 * result.ellipsoid_box_fraction:.1f} %)")
    for name, a in summary["slices"].items():
        click.echo(f"  {name:13s} balanced {100 * a['balanced']:5.1f} %   level set {100 * a['level_set']:5.1f} %")
    for f in files:
        click.echo(f"wrote {f}")
