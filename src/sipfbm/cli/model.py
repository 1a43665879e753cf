"""``sipfbm gains``, ``kinematics``, ``export`` and ``codegen``: the model, its gains and its generated code.

Registered in :mod:`sipfbm.cli.commands`; heavy imports happen inside the commands.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click
import numpy as np

from sipfbm.core import state as S
from sipfbm.cli.common import CLIError, json_option, load_params, options_named, params_option
from sipfbm.core.outputs import dumps, prepare_directory


def _fmt_matrix(M: np.ndarray, prec: int = 6) -> str:
    M = np.asarray(M, dtype=float)
    M = np.where(np.abs(M) < 0.5 * 10.0 ** -prec, 0.0, M)  # what would print as 0 prints as 0, never -0.
    return np.array2string(M, precision=prec, suppress_small=True, max_line_width=160)


# Negative numbers as positional arguments (e.g. `kinematics direct -0.1 1.6`).
_numeric_args = {"ignore_unknown_options": True}


@click.command(short_help="The paper's linearization and LQR gains, computed vs printed.")
@params_option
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
@json_option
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

    model = SIPFBM(load_params(params_file))
    A, B = model.linearize()
    cont = lqr(A, B)
    if margins or margins_figure is not None:
        _gains_margins(A, B, {"paper": PAPER_K, "lqr": cont.K}, margins_figure, as_json)
        return
    with options_named({"dt": "--dt"}):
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
    with options_named({"grid": "--grid", "dt": "--dt", "bounds": "--grid", "schedule": "-o"}):
        params = load_params(params_file)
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


@click.group(short_help="Five-bar direct and inverse kinematics (Sec. 3.1).")
def kinematics() -> None:
    """Five-bar kinematics (Sec. 3.1)."""


@kinematics.command(context_settings=_numeric_args)
@click.argument("q1", type=float)
@click.argument("q2", type=float)
@click.option("--branch", type=click.Choice(["+1", "-1"]), default="+1", show_default=True,
              help="Assembly branch: sign of sin(psi2 - psi1); the paper's is +1.")
@params_option
@json_option
def direct(q1: float, q2: float, branch: str, params_file: str | None, as_json: bool) -> None:
    """Base position (xb, yb) in m from the joint angles Q1, Q2 in rad."""
    from sipfbm.model import kinematics as kin

    for name, value in (("Q1", q1), ("Q2", q2)):  # a value in degrees read as radians, refused with the hint
        if math.isfinite(value) and abs(value) > 2 * math.pi:
            raise CLIError(f"{name} = {value:g} rad is more than a turn: the angles are in radians "
                           f"({value:g} deg = {math.radians(value):.6g} rad)")
    p = load_params(params_file)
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
@params_option
@json_option
def inverse(xb: float, yb: float, mode: str, params_file: str | None, as_json: bool) -> None:
    """Joint angles (q1, q2) in rad that put the base at XB, YB in m."""
    from sipfbm.model import kinematics as kin

    for name, value in (("XB", xb), ("YB", yb)):  # a position in mm read as metres, refused with the hint
        if math.isfinite(value) and abs(value) > 10.0:
            raise CLIError(f"{name} = {value:g} m is far beyond any five-bar: the positions are in metres "
                           f"({value:g} mm = {value / 1000:.6g} m)")
    p = load_params(params_file)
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


@click.group()
def export() -> None:
    """Export the rig to other tools."""


@export.command("mjcf")
@params_option
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="Write the MJCF here (default: standard output).")
@click.option("--timestep", type=float, default=1e-3, show_default=True, help="MuJoCo timestep, s.")
def export_mjcf(params_file: str | None, output: str | None, timestep: float) -> None:
    """A MuJoCo model (MJCF) of the same rig: joints q1, beta1, phi, theta, q2, beta2; motors tau1, tau2."""
    from sipfbm.export.mjcf import mjcf

    try:
        text = mjcf(load_params(params_file), timestep=timestep)
    except (ValueError, TypeError) as exc:
        raise CLIError(str(exc)) from None
    if output is None:
        click.echo(text, nl=not text.endswith("\n"))
        return
    from sipfbm.core.outputs import write_text

    write_text(output, text)
    click.echo(f"wrote {output}")


@click.command(short_help="Regenerate (or --check) the generated model code.")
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
