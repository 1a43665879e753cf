"""``sipfbm plot`` and ``sipfbm animate``: the figures of a run, and a run as a video or a 3-D viewer.

Registered in :mod:`sipfbm.cli.commands`; heavy imports happen inside the commands.
"""

from __future__ import annotations

from pathlib import Path

import click

import sipfbm.cli.controller as _cli_controller
from sipfbm.cli.common import CLIError, options_named
from sipfbm.core.params import Parameters


@click.command(short_help="Figures of a run log or a trajectory.csv.")
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for the figures (default: beside the log, in LOG-figures/).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="The rig's parameters (TOML), for a run log whose description records none.")
def plot(log: str, out_dir: str | None, params_file: str | None) -> None:
    """Draw the figures of `sipfbm simulate` from a run log (or a trajectory.csv)."""
    from sipfbm.analysis.readers import read_run

    path = Path(log)
    with options_named({"params": "--params"}):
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


@click.command(short_help="A run as an MP4, a GIF or an HTML 3-D viewer.")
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
    with options_named(names):
        output_kind(output)  # a bad extension is found before a run is simulated
        traj, params = load_source(run, None if params_file is None else Parameters.from_toml(params_file),
                                   allow_code=allow_code)
        result = write_animation(traj, output, params=params, speed=speed, fps=fps, size=_size(size), hold=hold,
                                 title=Path(run).stem)
    click.echo(f"wrote {result.path} ({result.frames} frames, {result.duration:.2f} s, "
               f"{result.size / 1e6:.2f} MB" + (f", {result.render_ms:.0f} ms/frame render with "
                                                 f"{result.backend}" if result.backend else "") + ")")
