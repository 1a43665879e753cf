"""``sipfbm compile``: the command that compiles the numba kernels (the work is :mod:`sipfbm.cli.precompile`'s).

Registered in :mod:`sipfbm.cli.commands`.
"""

from __future__ import annotations

import click

from sipfbm.cli.common import json_option
from sipfbm.core.outputs import dumps


@click.command("compile", short_help="Compile the numba kernels now, into numba's disk cache.")
@click.option("--jobs", type=click.IntRange(1, 64), default=2, show_default=True, help="Processes to compile in.")
@click.option("--only", "only", multiple=True, type=click.Choice(["lockstep", "continuous", "envs", "sampled", "batch"]),
              help="Only these groups (repeatable); default all.")
@json_option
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
