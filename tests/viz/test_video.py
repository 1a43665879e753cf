"""sipfbm.viz.video and ``sipfbm animate``: files that read back right, and bad input that writes nothing."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from sipfbm.cli.commands import main
from sipfbm.core.outputs import OutputError

iio = pytest.importorskip("imageio_ffmpeg", reason="the [viz] extra (imageio-ffmpeg) is not installed")
pytest.importorskip("PIL", reason="the [viz] extra (Pillow) is not installed")

from PIL import Image  # noqa: E402

from sipfbm.viz.video import write_gif, write_mp4  # noqa: E402


def _frames(n, w=64, h=48):
    for k in range(n):
        img = np.zeros((h, w, 3), np.uint8)
        img[:, : (k * w) // n + 1] = (200, 40, 40)
        yield img


def test_mp4_reads_back_with_its_frame_count_and_duration(tmp_path):
    path = tmp_path / "out.mp4"
    stats = write_mp4(_frames(75), path, fps=30, width=64, height=48)
    assert stats.frames == 75 and stats.size == path.stat().st_size > 0
    assert iio.count_frames_and_secs(str(path)) == (75, 2.5)
    reader = iio.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (64, 48) and meta["fps"] == 30
    frames = [np.frombuffer(f, np.uint8).reshape(48, 64, 3) for f in reader]
    assert len(frames) == 75
    assert abs(int(frames[-1][24, 60, 0]) - 200) < 20 and frames[0][24, 60, 0] < 30  # the picture survives
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]


def test_gif_plays_for_frames_over_fps(tmp_path):
    path = tmp_path / "out.gif"
    stats = write_gif(_frames(20), path, fps=25)
    assert stats.frames == 20
    with Image.open(path) as im:
        total = 0
        for i in range(im.n_frames):
            im.seek(i)
            total += im.info["duration"]
    assert total == 20 * 40


@pytest.mark.parametrize("writer", ["mp4", "gif"])
def test_a_failure_while_rendering_leaves_the_old_file(tmp_path, writer):
    path = tmp_path / f"out.{writer}"
    path.write_bytes(b"previous")

    def broken():
        yield from _frames(5)
        raise RuntimeError("renderer died")

    with pytest.raises(RuntimeError):
        if writer == "mp4":
            write_mp4(broken(), path, fps=30, width=64, height=48)
        else:
            write_gif(broken(), path, fps=25)
    assert path.read_bytes() == b"previous" and [p.name for p in tmp_path.iterdir()] == [path.name]


def test_unwritable_directory_is_one_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        write_mp4(_frames(3), tmp_path / "file" / "out.mp4", fps=30, width=64, height=48)


@pytest.fixture
def csv_run(tmp_path):
    assert main(["simulate", "free-fall", "--out", str(tmp_path / "run"), "--no-figures"]) == 0
    return tmp_path / "run" / "trajectory.csv"


def _one_line_rc2(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sipfbm: ") and "\n" not in err
    return err


def test_cli_animate_writes_each_kind(tmp_path, csv_run, capsys):
    pytest.importorskip("mujoco", reason="the [viz] extra (mujoco) is not installed")
    for ext in ("mp4", "gif", "html"):
        out = tmp_path / f"ff.{ext}"
        assert main(["animate", str(csv_run), "-o", str(out), "--hold", "0.5"]) == 0, capsys.readouterr().err
        assert out.stat().st_size > 1000
    # free fall: 0.47 s at 30 frames/s is 15 frames, then 15 held
    assert iio.count_frames_and_secs(str(tmp_path / "ff.mp4")) == (30, 1.0)
    assert "wrote" in capsys.readouterr().out


def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path, csv_run, capsys):
    out = tmp_path / "x.mp4"
    cut = tmp_path / "cut.csv"
    cut.write_text(csv_run.read_text()[:1000].rsplit(",", 3)[0])  # the last row cut short, mid-row
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\xff\xfe\x00garbage")
    cases = [(["animate", str(tmp_path / "missing.csv"), "-o", str(out)], "missing.csv"),
             (["animate", str(bad), "-o", str(out)], "bad.csv"),
             (["animate", str(cut), "-o", str(out)], "cut.csv"),
             (["animate", str(csv_run), "-o", str(tmp_path / "x.avi")], "must end in"),
             (["animate", str(csv_run), "-o", str(tmp_path / "nodir" / "\0x.mp4")], "NUL"),
             (["animate", str(csv_run), "-o", str(csv_run / "x.mp4")], "cannot write"),
             (["animate", "no-such-scenario", "-o", str(out)], "unknown scenario"),
             (["animate", str(csv_run), "-o", str(out), "--speed", "0"], "--speed"),
             (["animate", str(csv_run), "-o", str(out), "--size", "big"], "--size")]
    for argv, word in cases:
        assert word in _one_line_rc2(capsys, argv), argv
    assert not out.exists() and not (tmp_path / "x.avi").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "cut.csv", "run"]


def test_cli_without_the_extra_says_what_to_install(csv_run, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails as if not installed
    err = _one_line_rc2(capsys, ["animate", str(csv_run), "-o", str(tmp_path / "x.mp4")])
    assert "pip install 'sipfbm[viz]'" in err and "imageio-ffmpeg" in err
    assert not (tmp_path / "x.mp4").exists()
