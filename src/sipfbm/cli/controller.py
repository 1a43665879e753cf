"""The options that choose a controller in ``sipfbm simulate`` and ``sipfbm run``, and their summary lines.

``--controller SPEC`` (a built-in name of :mod:`sipfbm.scenario.controllers` or
``module:factory``) and ``--plan FILE`` (a plan of ``sipfbm plan``, run with
TVLQR) are declared once here; the library chooses
(:func:`sipfbm.scenario.spec.with_controller`,
:func:`sipfbm.realtime.controlled.run_config`). Nothing heavy is imported at
module level.
"""

from __future__ import annotations

import click

#: The library's names of the settings these options set, and the options.
OPTION_NAMES = {"gains": "--gains", "controller": "--controller", "plan": "--plan"}

controller_option = click.option(
    "--controller", "controller_spec", default=None, metavar="SPEC",
    help="The controller: paper, lqr, dlqr, zero, ppo (the shipped learned policy), nmpc (RTI NMPC, needs "
         "[optimal]) or package.module:factory (factory(params, dt) -> controller); overrides the scenario's "
         "choice (a continuous scenario runs it at 1 ms ZOH). --gains NAME is the same as --controller NAME; "
         "not both.")
allow_code_option = click.option(
    "--allow-scenario-code", "allow_code", is_flag=True,
    help="Let the scenario file name a controller as package.module:factory (importing runs that module's "
         "code); without it such a file is refused, since a data file must not run code.")
plan_option = click.option(
    "--plan", "plan_file", type=click.Path(dir_okay=False), default=None, metavar="PLAN.npz",
    help="Run a plan of `sipfbm plan` with TVLQR (needs [optimal]) from the plan's start state, holding its "
         "goal after it; the summary gives the end distance to the goal and the peak torque, tilt and "
         "singularity measures.")


def _f(value, spec: str = ".3g") -> str:
    return "-" if value is None else format(value, spec)


def echo_controller(summary: dict) -> None:
    """Print the summary's controller lines (its own summary, a plan's execution), if any.

    Parameters
    ----------
    summary : dict
        A summary with the keys of :meth:`sipfbm.scenario.spec.Controlled.extra`.
    """
    own = summary.get("controller_summary")
    if own is not None and "solves" in own:
        click.echo(f"solves            {own['solves']}: p50 {_f(own.get('p50_ms'))} ms, p99 {_f(own.get('p99_ms'))} "
                   f"ms, worst {_f(own.get('worst_ms'))} ms; late {own.get('late')}, failed {own.get('failed')}, "
                   f"LQR fallbacks {own.get('fallbacks')}")
    elif own is not None:
        click.echo("controller says   " + ", ".join(f"{k} {v}" for k, v in own.items()))
    est = summary.get("estimation_rms")
    if est:
        angles = ", ".join(f"{k} {1e3 * est[k]:.3g}" for k in ("q1", "phi", "theta", "q2"))
        rates = ", ".join(f"{k} {1e3 * est[k]:.3g}" for k in ("dq1", "dphi", "dtheta", "dq2"))
        click.echo(f"estimation RMS    {angles} mrad; {rates} mrad/s")
    plan = summary.get("plan")
    if plan is not None and "error" in plan:
        click.echo(f"plan              {plan['error']}")
    elif plan is not None:
        lim = plan["limits"]
        click.echo(f"plan              {plan['plan_duration_s']:.3g} s to ({plan['goal_mm'][0]:.1f}, "
                   f"{plan['goal_mm'][1]:.1f}) mm; at the end {plan['final_goal_distance_mm']:.3f} mm from the goal "
                   f"after {plan['ran_s']:.3g} s ({'reached' if plan['reached_goal'] else 'NOT reached'}, 1 mm)")
        click.echo(f"plan peaks        |tau| {plan['peak_torque_Nm']:.3f} N m (limit {lim['tau_limit_Nm']:g}), tilt "
                   f"{plan['peak_tilt_deg']:.2f} deg (limit {lim['tilt_limit_deg']:.3g}), smallest measures serial "
                   f"{plan['min_serial_measure']:.3f}, parallel {plan['min_parallel_measure']:.3f} (margin "
                   f"{lim['margin']:g}): {'within' if plan['within_limits'] else 'OUTSIDE'} the plan's limits")
    if summary.get("controller_note"):
        click.echo(f"note              {summary['controller_note']}")


def gains_of(chosen) -> str | None:
    """The summary's ``gains``: the LQR family's name that runs, or None when another controller runs.

    Parameters
    ----------
    chosen : sipfbm.scenario.spec.Controlled
    """
    from sipfbm.scenario.controllers import is_gains

    return chosen.name if chosen.plan is None and is_gains(chosen.name) else None
