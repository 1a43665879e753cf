"""``sipfbm identify``: a rig's base parameters from its logged runs (``-o rig.toml`` writes them).

Heavy imports (SciPy, matplotlib) happen inside the command. Errors are SipfbmError
subclasses, which the CLI's ``main()`` prints on one line with exit status 2.
"""

from __future__ import annotations

from pathlib import Path

import click


def _lag_option(text: str | None):
    """``--lag``: None, "fit" or a time constant in s (checked by ``identify``)."""
    if text is None or text == "fit":
        return text
    from sipfbm.identification.errors import IdentificationError

    try:
        return float(text)
    except ValueError:
        raise IdentificationError(f"--lag must be 'fit' or a time constant in s, got {text!r}") from None


#: The formats of ``--figure``, by the file's extension.
FIGURE_FORMATS = ("png", "pdf", "svg")


def _figure_format(target: Path) -> str:
    """The figure's format from its extension; anything else is refused before the fit."""
    from sipfbm.identification.errors import IdentificationError

    kind = target.suffix.lower().lstrip(".")
    if kind not in FIGURE_FORMATS:
        raise IdentificationError(f"--figure {str(target)!r}: the file must end in "
                                  f"{', '.join('.' + k for k in FIGURE_FORMATS)} (its format)")
    return kind


def _figure(result, log, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sipfbm.core.outputs import Staged

    t, tau, hat = result.predict(log)
    r2 = result.r2(log)
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.5), sharex="col", gridspec_kw={"width_ratios": [2, 1]})
    # the right column: 3 s from the middle of the log, where the two curves can be told apart
    mid = t[0] + 0.5 * (t[-1] - t[0])
    zoom = (t >= mid) & (t <= mid + 3.0)
    for i in range(2):
        rms = float(np.sqrt(np.mean((tau[:, i] - hat[:, i]) ** 2)))
        for ax, sel in ((axes[i, 0], slice(None)), (axes[i, 1], zoom)):
            ax.plot(t[sel], tau[sel, i], lw=1.0, label="measured (filtered)")
            ax.plot(t[sel], hat[sel, i], lw=0.8, ls="--", label="predicted by the identified model")
        axes[i, 0].set_ylabel(f"tau{i + 1} [N m]")
        axes[i, 0].set_title(f"tau{i + 1}: R^2 = {r2[i]:.5f}, residual RMS {rms:.3g} N m", fontsize=9)
        axes[i, 1].set_title("3 s of it", fontsize=9)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"validation on {log.name}", fontsize=10)
    fig.tight_layout()
    target = Path(path)
    kind = _figure_format(target)
    with Staged(target.parent if str(target.parent) else ".") as staged:
        staged.write(target.name, lambda fh: fig.savefig(fh, format=kind, dpi=110), binary=True)
        staged.commit()
    plt.close(fig)


@click.command("identify", short_help="Identify the rig's parameters from logged runs.")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Write the identified rig as a parameter file (TOML).")
@click.option("--validate", "validate", type=click.Path(dir_okay=False), default=None,
              help="A log held out for validation (default: the last LOG; with one LOG, its last 25 %).")
@click.option("--figure", "figure", type=click.Path(dir_okay=False), default=None,
              help="PNG of measured vs predicted torques on the validation log.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="The rig's geometry and prior (TOML); default Table 1. Its v_s is the Coulomb terms' "
                   "smoothing rate in the fit.")
@click.option("--friction", type=click.Choice(["both", "viscous", "coulomb", "none"]), default="both",
              show_default=True, help="Friction terms to fit at the six joints.")
@click.option("--cutoff-hz", "cutoff_hz", type=float, default=None,
              help="Zero-phase low-pass on angles and torques, Hz (default: none, for clean logs).")
@click.option("--equation-cutoff-hz", "equation_cutoff_hz", type=float, default=None,
              help="Zero-phase low-pass on the equations (Y and torques) then decimation, Hz; with "
                   "--cutoff-hz 30, 3 did best on 4096-count encoders at 1 kHz (20 biases viscous friction; "
                   "docs/identification.md).")
@click.option("--lag", "lag", default=None, metavar="fit|SECONDS",
              help="Actuator lag between the logged commands and the applied torques: 'fit' estimates it, "
                   "a number gives it in s (default: T_act of --params, 0 in Table 1).")
@click.option("--fit-offsets", "fit_offsets", is_flag=True,
              help="Also fit the zeros of the pendulum's encoders (phi, theta): true angle = logged + offset.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def identify(logs, out, validate, figure, params_file, friction, cutoff_hz, equation_cutoff_hz,
             lag, fit_offsets, as_json) -> None:
    """Fit the base inertial and friction parameters to LOG ... (trajectory.csv or run logs).

    Prints each base parameter with its standard error, the condition number and
    the parameters identifiable alone; with -o writes a parameter file that
    reproduces the identified dynamics (what the data cannot split is kept from
    --params). Nothing is written when the logs cannot identify the rig.
    """
    from sipfbm import identification as idn
    from sipfbm.core.outputs import dumps
    from sipfbm.core.params import Parameters

    if figure:
        _figure_format(Path(figure))
    params = Parameters.from_toml(params_file) if params_file else Parameters()
    fit_logs = idn.read_logs(list(logs), params, equation_cutoff_hz=equation_cutoff_hz)
    if validate is not None:
        val = idn.read_logs([validate], params, equation_cutoff_hz=equation_cutoff_hz)[-1]
    elif len(fit_logs) > 1:
        val = fit_logs.pop()
    else:
        first, val = fit_logs[0].split(0.75)
        fit_logs = [first]
    result = idn.identify(fit_logs, params, friction=friction, cutoff_hz=cutoff_hz,
                          equation_cutoff_hz=equation_cutoff_hz, lag=_lag_option(lag), eps=params.v_s,
                          offsets=fit_offsets)
    if out:
        result.to_parameters()  # refused (IdentificationError) before anything is written
    validation = result.validate(val)
    if figure:
        _figure(result, val, figure)
    if out:
        result.save(out, sources=[lg.name for lg in fit_logs])
    if as_json:
        click.echo(dumps(result.to_dict(validation=validation, figure=figure or None, parameter_file=out or None),
                         indent=2))
        return
    for line in result.report(validation=validation, parameter_file=out or None):
        click.echo(line)
