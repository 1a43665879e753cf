"""The ``sipfbm`` command line: the group, ``main()``, and the registration of every command module.

Every error the user can cause prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import os
import signal
import sys
import traceback

import click

from sipfbm.cli.output import error_line
from sipfbm.core.errors import SipfbmError


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="sipfbm")
def cli() -> None:
    """Spherical inverted pendulum on a five-bar mechanism (Soto & Campa 2015)."""


from sipfbm.cli.model import gains as _gains_cmd, kinematics as _kinematics_cmd; cli.add_command(_gains_cmd); cli.add_command(_kinematics_cmd)  # noqa: E402,E702
from sipfbm.cli.model import export as _export_cmd, codegen as _codegen_cmd; cli.add_command(_export_cmd); cli.add_command(_codegen_cmd)  # noqa: E402,E702
from sipfbm.cli.simulate import simulate as _simulate_cmd, scenarios as _scenarios_cmd; cli.add_command(_simulate_cmd); cli.add_command(_scenarios_cmd)  # noqa: E402,E702
from sipfbm.cli.simulate import sweep as _sweep_cmd; cli.add_command(_sweep_cmd)  # noqa: E402,E702
from sipfbm.cli.simulate import track as _track_cmd, workspace as _workspace_cmd; cli.add_command(_track_cmd); cli.add_command(_workspace_cmd)  # noqa: E402,E702
from sipfbm.cli.realtime import run_cmd as _run_cmd; cli.add_command(_run_cmd)  # noqa: E402,E702
from sipfbm.cli.figures import plot as _plot_cmd, animate as _animate_cmd; cli.add_command(_plot_cmd); cli.add_command(_animate_cmd)  # noqa: E402,E702
from sipfbm.cli.build import compile_cmd as _compile_cmd; cli.add_command(_compile_cmd)  # noqa: E402,E702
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
