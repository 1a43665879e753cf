"""``sipfbm animate``: a run (a trajectory CSV, a run log, or a scenario simulated first) to a file.

The output's extension chooses what is made:

=========  ==================================================  =============================
extension  what                                                needs
=========  ==================================================  =============================
``.mp4``   H.264 video of MuJoCo renders with the overlay      ``mujoco``, ``imageio-ffmpeg``, ``Pillow``
``.gif``   looping GIF of the same (smaller size, 25 fps)      ``mujoco``, ``Pillow``
``.html``  self-contained 3-D viewer with plots (offline)      nothing beyond sipfbm
=========  ==================================================  =============================
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.viz.frames import Animation, check_speed

#: Output kinds by extension.
FORMATS = (".mp4", ".gif", ".html")
#: Default frame size (width, height) and rate of each video kind.
DEFAULTS = {".mp4": ((640, 480), 30.0), ".gif": ((400, 300), 25.0), ".html": ((0, 0), 100.0)}


@dataclass
class AnimateResult:
    """What :func:`animate` wrote.

    Attributes
    ----------
    path : Path
        The file.
    frames : int
        Frames in it (for ``.html``: poses embedded).
    duration : float
        Playing time at the chosen speed, s.
    size : int
        File size, bytes.
    render_ms : float
        Mean wall time to render one frame with its overlay, ms (0 for ``.html``).
    encode_ms : float
        Mean wall time to encode and write one frame, ms.
    backend : str
        The OpenGL back end (``"egl"``, ``"osmesa"``), or ``""`` for ``.html``.
    """

    path: Path
    frames: int
    duration: float
    size: int
    render_ms: float
    encode_ms: float
    backend: str


def output_kind(path: str | Path) -> str:
    """The extension of ``path`` if :func:`animate` can write it.

    Parameters
    ----------
    path : str or Path
        The output file.

    Raises
    ------
    SettingsError
        An unknown extension (the message lists the known ones) or a NUL in the name.
    """
    if "\0" in str(path):
        raise SettingsError(f"the output's name {str(path)!r} has a NUL character", ("output",))
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise SettingsError(f"cannot tell what to write from {str(path)!r}: the file must end in "
                            f"{', '.join(FORMATS)}", ("output",))
    return ext


def load_source(source: str | Path, params: Parameters | None = None, *, allow_code: bool = False):
    """The run to show: a shipped scenario's name or a scenario ``.toml`` (simulated), else a run file.

    Parameters
    ----------
    source : str or Path
        A shipped scenario name (``sipfbm scenarios``), a scenario TOML file, a
        ``trajectory.csv`` of ``sipfbm simulate`` or a run log of ``sipfbm run``.
    params : Parameters, optional
        The rig, for a file (a scenario carries its own). Default: what a run log's
        description records, else Table 1.
    allow_code : bool
        Let a scenario file name a ``package.module:factory`` controller (:func:`sipfbm.scenario.spec.load`).

    Returns
    -------
    (Trajectory, Parameters)
        The run and the rig it ran on.

    Raises
    ------
    ScenarioError, StateError
        An unknown scenario, an unreadable, truncated or foreign file (one line, naming it).
    """
    from sipfbm.scenario import spec as sc
    from sipfbm.analysis.readers import read_run

    text = str(source)
    if text.endswith(".toml") or ("/" not in text and not Path(text).exists() and "." not in Path(text).name):
        scen = sc.load(source, allow_code=allow_code)
        return sc.run(scen), scen.params
    traj = read_run(Path(source), params=params)
    if params is not None:
        return traj, params
    run = traj.meta.get("run")
    recorded = run.get("params") if isinstance(run, dict) else None  # a run log's description (read_log checked it)
    return traj, Parameters.from_dict(recorded) if isinstance(recorded, dict) else Parameters()


def animate(traj, path: str | Path, *, params: Parameters | None = None, speed: float = 1.0,
            fps: float | None = None, size: tuple[int, int] | None = None, hold: float = 1.0,
            title: str = "") -> AnimateResult:
    """Write a run as an MP4, a GIF or an HTML viewer (chosen by the extension of ``path``).

    Parameters
    ----------
    traj : Trajectory
        The run.
    path : str or Path
        Output file ending in ``.mp4``, ``.gif`` or ``.html``; written all or nothing.
    params : Parameters, optional
        The rig (default Table 1).
    speed : float
        Run seconds per second of playing (1 = real time, 0.25 = four times slower).
    fps : float, optional
        Frames per second (default 30 for MP4, 25 for GIF; GIF allows 10, 20, 25, 50;
        for HTML: poses embedded per second of run time, default 100).
    size : (int, int), optional
        Width and height, pixels (default 640 x 480 for MP4, 400 x 300 for GIF; even
        numbers for MP4). Ignored for HTML (the page fills the window).
    hold : float
        Seconds the last frame is held at the end (video only).
    title : str
        Shown in the viewer's title (HTML).

    Returns
    -------
    AnimateResult

    Raises
    ------
    SettingsError
        An unknown extension, or ``speed``, ``fps``, ``size``, ``hold`` out of range.
    VizError
        A package or the OpenGL renderer that this format needs is missing.
    OutputError
        The file cannot be written (nothing is left half-written).
    """
    kind = output_kind(path)
    check_speed(speed)
    params = Parameters() if params is None else params
    (width, height), default_fps = DEFAULTS[kind]
    width, height = size or (width, height)
    fps = default_fps if fps is None else fps
    if kind == ".html":
        return _html(traj, path, params, speed, fps, title)
    _check_video(kind, fps, width, height)
    return _video(kind, traj, path, params, speed, fps, width, height, hold)


def _check_video(kind: str, fps: float, width: int, height: int) -> None:
    from sipfbm.viz.video import GIF_FPS

    if kind == ".gif" and fps not in GIF_FPS:
        raise SettingsError(f"a GIF plays at {', '.join(map(str, GIF_FPS))} frames/s (whole hundredths of a "
                            f"second per frame), got {fps!r}", ("fps",))
    if kind == ".mp4" and (width % 2 or height % 2):
        raise SettingsError(f"an MP4's width and height must be even, got {width} x {height}", ("size",))


def _video(kind, traj, path, params, speed, fps, width, height, hold) -> AnimateResult:
    from sipfbm.viz.deps import require
    from sipfbm.viz.overlay import SWATCH, Overlay
    from sipfbm.viz.render import RigRenderer
    from sipfbm.viz.video import write_gif, write_mp4

    require("PIL.Image", f"{kind[1:].upper()} output")
    if kind == ".mp4":
        require("imageio_ffmpeg", "MP4 output")
    anim = Animation.from_trajectory(traj, params, fps=fps, speed=speed, hold=hold)
    with RigRenderer(params, width=width, height=height) as renderer:
        overlay = Overlay(anim, width, height, project=renderer.project)
        frames = (overlay.draw(renderer.render(anim.rho[k]), k) for k in range(len(anim)))
        if kind == ".mp4":
            stats = write_mp4(frames, path, fps=fps, width=width, height=height)
        else:
            stats = write_gif(frames, path, fps=int(fps), swatch=SWATCH)
        backend = renderer.backend
    n = max(stats.frames, 1)
    return AnimateResult(stats.path, stats.frames, anim.duration, stats.size, 1e3 * stats.seconds / n,
                         1e3 * stats.encode_seconds / n, backend)


def _html(traj, path, params, speed, fps, title) -> AnimateResult:
    from sipfbm.core.outputs import write_text
    from sipfbm.viz.viewer import viewer_html

    t0 = time.perf_counter()
    anim = Animation.from_trajectory(traj, params, fps=fps, speed=1.0, hold=0.0)
    written = write_text(path, viewer_html(anim, title=title, speed=speed))  # with the usual mode: a page to share
    dt = time.perf_counter() - t0
    return AnimateResult(Path(written), len(anim), anim.duration / speed, written.stat().st_size, 0.0,
                         1e3 * dt / max(len(anim), 1), "")
