"""What the CLI writes on standard error: the one-line messages and the progress bar of long commands.

An error is one line, ``sipfbm: ...``, cut to about :data:`MESSAGE_MAX` characters. The progress bar
(``sweep``, ``benchmark``) is drawn on a terminal only: on a pipe or a file it would be a stray line
(click writes the label once), and the CLI's contract there is that a failure is one line on stderr.
"""

from __future__ import annotations

import sys

import click

#: Longest error line, about, in characters (a 5 MB value in a message is cut, saying how much).
MESSAGE_MAX = 500


def error_line(text: str) -> str:
    """``sipfbm: <text>`` on one line of at most about :data:`MESSAGE_MAX` characters.

    Parameters
    ----------
    text : str
        The message (its whitespace, newlines included, collapsed to single spaces).
    """
    text = " ".join(str(text).split())
    if len(text) > MESSAGE_MAX:
        text = text[: MESSAGE_MAX - 40] + f" ... [{len(text) - MESSAGE_MAX + 40} characters cut]"
    return f"sipfbm: {text}"


def progress(length: int, label: str):
    """A ``click.progressbar`` of ``length`` steps labelled ``label``, hidden unless stderr is a terminal.

    Parameters
    ----------
    length : int
        Steps in all.
    label : str
        Shown before the bar.
    """
    return click.progressbar(length=length, label=label, file=sys.stderr, hidden=not sys.stderr.isatty())
