"""Frames to files: MP4 through imageio-ffmpeg (its wheel carries ffmpeg) and GIF through Pillow.

Both write to a temporary file beside the target and rename it into place only when
the last frame is in (:func:`staged_path`), so a failure (a full disk, an exception
while rendering, Ctrl-C) leaves no half-written video and an older file intact.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from ..outputs import OutputError, prepare_directory
from .deps import require

#: GIF frame delays are whole hundredths of a second; these rates are exact.
GIF_FPS = (50, 25, 20, 10)


@dataclass
class EncodeStats:
    """What writing a video cost.

    Attributes
    ----------
    path : Path
        The file written.
    frames : int
        Frames written.
    seconds : float
        Wall time spent producing frames (rendering, overlay), s.
    encode_seconds : float
        Wall time spent encoding and writing, s.
    size : int
        File size, bytes.
    """

    path: Path
    frames: int
    seconds: float
    encode_seconds: float
    size: int


def _readable(path: Path) -> None:
    """Give ``path`` the permissions of a newly created file (mkstemp makes it private, 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def staged_path(target: str | Path, suffix: str) -> Iterator[Path]:
    """A temporary path beside ``target``, renamed to ``target`` if the ``with`` block succeeds.

    Parameters
    ----------
    target : str or Path
        The file to write.
    suffix : str
        Suffix of the temporary file (tools choose the format by it, e.g. ``".mp4"``).

    Yields
    ------
    Path
        Write the file here.

    Raises
    ------
    OutputError
        The directory cannot be written, or the rename fails (naming ``target``).
    """
    target = Path(target)
    directory = prepare_directory(target.parent if str(target.parent) else ".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=directory)
    os.close(fd)
    tmp = Path(tmp)
    _readable(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _timed(frames: Iterable[np.ndarray], clock: list[float]) -> Iterator[np.ndarray]:
    """``frames``, adding the time spent producing each to ``clock[0]``."""
    it = iter(frames)
    while True:
        t = time.perf_counter()
        try:
            frame = next(it)
        except StopIteration:
            return
        clock[0] += time.perf_counter() - t
        yield frame


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, *, fps: float, width: int, height: int,
              quality: float = 7.0) -> EncodeStats:
    """Encode RGB frames as an H.264 MP4 (yuv420p, plays in browsers and players).

    Parameters
    ----------
    frames : iterable of numpy.ndarray, shape (height, width, 3), uint8
        The frames, produced lazily (rendered while encoding).
    path : str or Path
        The ``.mp4`` to write.
    fps : float
        Frames per second.
    width, height : int
        Frame size, pixels (even numbers: yuv420p needs them).
    quality : float
        imageio-ffmpeg's quality, 0 (worst) to 10 (best).

    Returns
    -------
    EncodeStats
    """
    iio = require("imageio_ffmpeg", "MP4 output")
    produce, n, t_all = [0.0], 0, time.perf_counter()
    with staged_path(path, ".mp4") as tmp:
        writer = iio.write_frames(str(tmp), (width, height), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                  quality=quality, macro_block_size=2, ffmpeg_log_level="error",
                                  output_params=["-movflags", "+faststart", "-f", "mp4"])
        writer.send(None)
        try:
            for frame in _timed(frames, produce):
                writer.send(np.ascontiguousarray(frame))
                n += 1
        finally:
            writer.close()
    total = time.perf_counter() - t_all
    return EncodeStats(Path(path), n, produce[0], total - produce[0], Path(path).stat().st_size)


def _with_swatch(frame: np.ndarray, colours) -> np.ndarray:
    """``frame`` with rows of each colour below it, so that a palette made from it has them."""
    rows = max(4, frame.shape[0] // 20)
    bands = [np.broadcast_to(np.asarray(c, np.uint8), (rows, frame.shape[1], 3)) for c in colours]
    return np.concatenate([frame, *bands], axis=0)


def write_gif(frames: Iterable[np.ndarray], path: str | Path, *, fps: int,
              swatch: tuple[tuple[int, int, int], ...] = ()) -> EncodeStats:
    """Write RGB frames as a looping GIF (Pillow; an adaptive palette per frame).

    Parameters
    ----------
    frames : iterable of numpy.ndarray, shape (height, width, 3), uint8
        The frames.
    path : str or Path
        The ``.gif`` to write.
    fps : int
        Frames per second, one of :data:`GIF_FPS` (GIF delays are whole hundredths of a second).
    swatch : tuple of RGB triples
        Colours the palette (made from the first frame) must hold, e.g. those of marks that
        appear only later.

    Returns
    -------
    EncodeStats
    """
    image = require("PIL.Image", "GIF output")
    produce, t_all = [0.0], time.perf_counter()
    # One palette for all frames (that of the first): the background stays the same bytes, so Pillow
    # stores each later frame as the rectangle that changed.
    images, palette = [], None
    for f in _timed(frames, produce):
        rgb = image.fromarray(f)
        if palette is None:
            palette = image.fromarray(_with_swatch(f, swatch)).quantize(
                colors=255, method=image.Quantize.MEDIANCUT, dither=image.Dither.NONE)
        images.append(rgb.quantize(palette=palette, dither=image.Dither.NONE))
    if not images:
        raise OutputError(f"cannot write {str(path)!r}: no frames")
    with staged_path(path, ".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps),
                       loop=0, optimize=False, disposal=1)
    total = time.perf_counter() - t_all
    return EncodeStats(Path(path), len(images), produce[0], total - produce[0], Path(path).stat().st_size)
