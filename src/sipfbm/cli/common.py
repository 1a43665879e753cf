"""What the commands of ``sipfbm`` share: the user error, the parameters file, the common options, formatting.

A :class:`CLIError` prints one line on stderr and exits with status 2 (through ``main()`` of
:mod:`sipfbm.cli.commands`); :class:`options_named` turns the library's settings errors into one.
"""

from __future__ import annotations

import click

from sipfbm.core.params import Parameters


class CLIError(click.ClickException):
    """A user error: one line on stderr, exit status 2."""

    exit_code = 2


def load_params(path: str | None) -> Parameters:
    """The parameters of a ``--params`` file, or Table 1's.

    Parameters
    ----------
    path : str or None
        The TOML file (fields it omits keep Table 1's values); None: Table 1's parameters.

    Returns
    -------
    Parameters
    """
    return Parameters() if path is None else Parameters.from_toml(path)


params_option = click.option(
    "--params", "params_file", type=click.Path(dir_okay=False), default=None,
    help="TOML file of parameters (fields it omits keep Table 1's values).",
)
json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")


def fmt(value, unit="", prec=4) -> str:
    """A figure of a summary for the terminal: ``prec`` significant digits and its unit, ``-`` for None.

    Parameters
    ----------
    value : float or None
        The figure.
    unit : str, optional
        Its unit, printed after a space (none by default).
    prec : int, optional
        Significant digits (default 4).

    Returns
    -------
    str
    """
    if value is None:
        return "-"
    return f"{value:.{prec}g}{(' ' + unit) if unit else ''}"


class options_named:
    """Within it, a SettingsError becomes a CLIError that starts with the options it names (via ``exc.settings``).

    Parameters
    ----------
    options : dict of str to str
        The library's name of each setting, and the command's option that sets it.
    """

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
