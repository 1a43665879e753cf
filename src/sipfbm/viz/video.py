"""Frames to files: MP4 through the ffmpeg of imageio-ffmpeg (its wheel carries it) and GIF through Pillow.

Both write to a temporary file beside the target and rename it into place only when
the last frame is in (:func:`sipfbm.core.outputs.staged_path`), so a failure (a full disk, an exception
while rendering, Ctrl-C) leaves no half-written video and an older file intact.

The MP4 encoder is an ffmpeg process that this one starts and owns (:func:`_start_ffmpeg`): in
its own process group (the terminal's Ctrl-C is this process's to handle), killed by the
kernel if this process dies (:mod:`sipfbm.core.children`), killed and reaped if the frames fail,
and its exit status checked: a failure (a full disk) is one :class:`~sipfbm.core.outputs.OutputError`
naming the file and ffmpeg's reason, its messages kept out of the terminal.
"""

from __future__ import annotations

import errno
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import IO, Iterable, Iterator

import numpy as np

from sipfbm.core.children import preexec
from sipfbm.core.outputs import OutputError, staged_path
from sipfbm.viz.deps import require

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
    exe = require("imageio_ffmpeg", "MP4 output").get_ffmpeg_exe()
    produce, n, t_all = [0.0], 0, time.perf_counter()
    with staged_path(path, ".mp4") as tmp, tempfile.TemporaryFile() as said:
        proc = _start_ffmpeg(_ffmpeg_command(exe, tmp, fps=fps, width=width, height=height, quality=quality), said)
        try:
            for frame in _timed(frames, produce):
                proc.stdin.write(memoryview(np.ascontiguousarray(frame)).cast("B"))
                n += 1
            proc.stdin.close()
        except BrokenPipeError:  # ffmpeg ended early (a full disk): its status and message say why
            pass
        except BaseException:  # a failed frame, Ctrl-C: the video is abandoned
            proc.kill()
            raise
        finally:
            status = _reap(proc)
        if status != 0:
            raise OutputError(f"cannot write {str(path)!r}: {_ffmpeg_reason(said, status)}")
    total = time.perf_counter() - t_all
    return EncodeStats(Path(path), n, produce[0], total - produce[0], Path(path).stat().st_size)


def _ffmpeg_command(exe: str, tmp: Path, *, fps: float, width: int, height: int, quality: float) -> list[str]:
    """ffmpeg's arguments: raw RGB frames on stdin to H.264 (yuv420p, CRF from ``quality``) in ``tmp``."""
    crf = int((1 - quality / 10.0) * 51)  # imageio-ffmpeg's scale: quality 10 is CRF 0, quality 0 is CRF 51
    return [exe, "-y", "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{width}x{height}", "-pix_fmt", "rgb24",
            "-r", str(Fraction(fps).limit_denominator()), "-i", "-", "-an", "-vcodec", "libx264",
            "-pix_fmt", "yuv420p", "-crf", str(crf), "-v", "error", "-movflags", "+faststart", "-f", "mp4",
            str(tmp)]


def _start_ffmpeg(command: list[str], said: IO[bytes]) -> subprocess.Popen:
    """ffmpeg reading frames on its stdin, its messages into ``said``, dying with this process."""
    try:
        return subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=said,
                                process_group=0, preexec_fn=preexec())
    except OSError as exc:
        raise OutputError(f"cannot start ffmpeg ({command[0]!r}): {exc.strerror or exc}") from None


def _reap(proc: subprocess.Popen) -> int:
    """Wait for ffmpeg to end (killed if this wait is interrupted) and return its exit status."""
    try:
        if proc.stdin is not None and not proc.stdin.closed:
            try:
                proc.stdin.close()
            except BrokenPipeError:
                pass
        return proc.wait()
    finally:
        if proc.poll() is None:  # the wait was interrupted (the only Ctrl-C is the first: the later are ignored)
            proc.kill()
            proc.wait()


#: The operating system's error messages (ffmpeg ends its own with one, e.g. "...: No space left on device").
_OS_REASONS = frozenset(os.strerror(code) for code in errno.errorcode)


def _ffmpeg_reason(said: IO[bytes], status: int) -> str:
    """Why ffmpeg failed, in a few words: the OS's reason it gave (its last), else its status and last line."""
    said.seek(max(0, said.seek(0, os.SEEK_END) - (1 << 16)))  # its last messages
    lines = [line.strip() for line in said.read().decode(errors="replace").splitlines() if line.strip()]
    for line in reversed(lines):
        reason = line.rsplit(": ", 1)[-1]
        if reason in _OS_REASONS:
            return reason
    what = f"killed by signal {-status}" if status < 0 else f"exit status {status}"
    return f"ffmpeg failed ({what})" + (f": {lines[-1]}" if lines else "")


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
