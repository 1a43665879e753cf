"""``sipfbm animate -o x.mp4`` and its ffmpeg under signals, a killed parent and a full disk.

Each stopped or failed command ends with at most one line on stderr, the previous video byte for byte as it
was, no temporary file beside it and no ffmpeg left running (found by a marker in its environment,
:mod:`process_watch`). The signals are sent once ffmpeg runs, so that they land while frames are encoded.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

from process_watch import Command

from sipfbm.cli.commands import main
from sipfbm.core.outputs import OutputError

pytest.importorskip("imageio_ffmpeg", reason="the [viz] extra (imageio-ffmpeg) is not installed")
pytest.importorskip("PIL", reason="the [viz] extra (Pillow) is not installed")
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="drives processes through /proc")

from sipfbm.viz import video  # noqa: E402

PREVIOUS = b"the previous video"


@pytest.fixture(scope="module")
def csv_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main(["simulate", "free-fall", "--out", str(out), "--no-figures"]) == 0
    return out / "trajectory.csv"


@pytest.fixture
def target(tmp_path):
    """A directory holding an older ``x.mp4``; the test's own files go beside it, in ``tmp_path``."""
    where = tmp_path / "videos"
    where.mkdir()
    (where / "x.mp4").write_bytes(PREVIOUS)
    return where


def _animate(csv_run, target) -> Command:
    pytest.importorskip("mujoco", reason="the [viz] extra (mujoco) is not installed")
    return Command(["animate", str(csv_run), "-o", str(target / "x.mp4"), "--fps", "10"], target.parent)


def _ffmpeg(cmd: Command) -> int:
    """The pid of the command's ffmpeg, once it runs."""
    found = cmd.wait_for(lambda: [pid for pid, line in cmd.children().items() if "ffmpeg" in line], "ffmpeg")
    return found[0]


def _untouched(target: Path) -> None:
    assert [p.name for p in target.iterdir()] == ["x.mp4"] and (target / "x.mp4").read_bytes() == PREVIOUS


# ------------------------------------------------------------ a burst of Ctrl-C to the whole process group
def test_a_burst_of_ctrl_c_stops_animate_once_with_one_line(csv_run, target):
    """Was: tracebacks ("Exception ignored in ... threading"), imageio's "No frames have been written",
    exit by SIGINT."""
    cmd = _animate(csv_run, target)
    _ffmpeg(cmd)
    assert cmd.signal(signal.SIGINT, count=20, every_s=0.005, group=True) >= 1
    status = cmd.finish()
    assert (status, cmd.stderr_lines()) == (2, ["sipfbm: aborted"]), cmd.stderr()
    assert cmd.survivors() == {}
    _untouched(target)


# ------------------------------------------------------------ ffmpeg dies with its parent
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "sigkill"])
def test_ffmpeg_dies_with_animate_even_if_its_input_stays_open(csv_run, target, sig):
    """The test holds a copy of ffmpeg's standard input, as any process that inherited the pipe would: ffmpeg
    then never sees the end of its frames, and only its parent (SIGTERM: it kills and reaps ffmpeg) or the
    kernel (SIGKILL: the parent-death signal) can end it (was: ffmpeg waited for frames forever)."""
    cmd = _animate(csv_run, target)
    pid = _ffmpeg(cmd)
    held = os.open(f"/proc/{pid}/fd/0", os.O_WRONLY)
    try:
        assert cmd.signal(sig) == 1
        status = cmd.finish()
        assert cmd.survivors() == {}
    finally:
        os.close(held)
    if sig == signal.SIGTERM:
        assert (status, cmd.stderr_lines()) == (2, ["sipfbm: aborted by SIGTERM"]), cmd.stderr()
        _untouched(target)
    else:  # nothing runs in a killed process: its temporary file stays (hidden, beside the target)
        assert status == -signal.SIGKILL and (target / "x.mp4").read_bytes() == PREVIOUS


# ------------------------------------------------------------ a full disk
def test_mp4_onto_a_full_disk_is_one_line_naming_the_file(csv_run, small_tmpfs, capfd):
    """Was: ffmpeg's own lines on the terminal, exit status 0, and the older video replaced by a truncated one."""
    pytest.importorskip("mujoco", reason="the [viz] extra (mujoco) is not installed")
    tiny = small_tmpfs("24k")  # room for the older file and the first kilobytes of the new one
    (tiny / "x.mp4").write_bytes(PREVIOUS)
    assert main(["animate", str(csv_run), "-o", str(tiny / "x.mp4"), "--fps", "10"]) == 2
    err = capfd.readouterr().err
    assert err.splitlines() == [f"sipfbm: cannot write '{tiny / 'x.mp4'}': No space left on device"], err
    _untouched(tiny)


def test_an_injected_write_failure_is_one_error_and_ffmpeg_says_nothing(tmp_path, monkeypatch, capfd):
    """The same without mounting anything: ffmpeg writes to /dev/full (every write fails with ENOSPC)."""
    command = video._ffmpeg_command
    monkeypatch.setattr(video, "_ffmpeg_command", lambda exe, tmp, **kw: command(exe, Path("/dev/full"), **kw))
    path = tmp_path / "x.mp4"
    path.write_bytes(PREVIOUS)
    frames = (np.zeros((48, 64, 3), np.uint8) for _ in range(30))
    with pytest.raises(OutputError) as failed:
        video.write_mp4(frames, path, fps=30, width=64, height=48)
    assert str(failed.value) == f"cannot write {str(path)!r}: No space left on device"
    assert capfd.readouterr().err == ""
    assert [p.name for p in tmp_path.iterdir()] == ["x.mp4"] and path.read_bytes() == PREVIOUS
