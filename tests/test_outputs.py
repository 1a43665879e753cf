"""No output is lost or left half-written: staged writes, renamed into place all together."""

import errno
import json
import os

import numpy as np
import pytest

from sipfbm.cli.commands import main
from sipfbm.core.outputs import OutputError, Staged, dumps, write_text
from sipfbm.sim.trajectory import Trajectory


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def test_a_failed_write_leaves_the_previous_run_intact_and_names_the_file(capsys, tmp_path, monkeypatch):
    out = tmp_path / "out"
    code, _, err = cli(capsys, "simulate", "--out", out, "--t-final", "0.5")
    assert code == 0, err
    before = snapshot(out)

    def full_disk(self, fh):  # half a file, then the disk is full
        fh.write("t,q1\n0.0,")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Trajectory, "_write_csv", full_disk)
    code, _, err = cli(capsys, "simulate", "--out", out, "--t-final", "1.0")
    assert code == 2 and err.count("\n") == 1
    assert "trajectory.csv" in err and "No space left on device" in err
    assert snapshot(out) == before  # same files, same bytes, no temporary left behind


def test_without_figures_the_old_figures_do_not_stay_beside_the_new_run(capsys, tmp_path):
    out = tmp_path / "out"
    assert cli(capsys, "simulate", "--out", out, "--t-final", "0.3")[0] == 0
    assert len(list(out.glob("*.png"))) == 4
    assert cli(capsys, "simulate", "--out", out, "--t-final", "0.2", "--no-figures")[0] == 0
    assert sorted(p.name for p in out.iterdir()) == [".sipfbm-run.json", "summary.json", "trajectory.csv"]
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(0.2)


def test_staged_files_appear_only_on_commit(tmp_path):
    (tmp_path / "a.txt").write_text("old")
    with Staged(tmp_path) as staged:
        staged.write_text("a.txt", "new")
        staged.write_text("b.txt", "new")
        assert (tmp_path / "a.txt").read_text() == "old" and not (tmp_path / "b.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]  # left without commit: discarded
    write_text(tmp_path / "a.txt", "new")
    assert (tmp_path / "a.txt").read_text() == "new"


def test_json_never_holds_nan_or_infinity():
    text = dumps({"a": float("inf"), "b": [float("nan"), 1.0], "c": np.float64(2.5).item()})
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": 2.5}


@pytest.fixture
def tiny_filesystem(small_tmpfs):
    """A 200 kB tmpfs that fills up mid-write (conftest.small_tmpfs)."""
    return small_tmpfs("200k")


def test_a_disk_that_fills_up_keeps_the_previous_run(capsys, tiny_filesystem):
    out = tiny_filesystem / "out"
    code, _, err = cli(capsys, "simulate", "--out", out, "--t-final", "0.2", "--no-figures")
    assert code == 0, err
    before = snapshot(out)
    code, _, err = cli(capsys, "simulate", "--out", out, "--t-final", "5.0", "--no-figures")
    assert code == 2 and err.count("\n") == 1 and "No space left on device" in err
    assert "trajectory.csv" in err or "summary.json" in err
    assert snapshot(out) == before


def test_output_error_is_a_sipfbm_error():
    from sipfbm import SipfbmError

    with pytest.raises(SipfbmError):
        raise OutputError("x")


def test_outputs_get_the_usual_mode_not_mkstemps_private_one(tmp_path):
    mask = os.umask(0o022)
    try:
        path = write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o644


# ------------------------------------------------ a run's files replaced together (the manifest)
def _simulate(out, *extra):
    return main(["simulate", "--t-final", "0.05", "--no-figures", "--out", str(out), *extra])


def test_a_run_directory_lists_its_files_with_their_hashes(tmp_path):
    import hashlib

    from sipfbm.core.outputs import MANIFEST

    assert _simulate(tmp_path) == 0
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert manifest["state"] == "complete" and set(manifest["files"]) == {"trajectory.csv", "summary.json"}
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((tmp_path / name).read_bytes()).hexdigest() == digest


def test_a_run_killed_between_its_renames_is_refused_by_the_readers(capsys, tmp_path, monkeypatch):
    assert _simulate(tmp_path) == 0
    real_replace = os.replace
    renamed = []

    def killed_after_the_first(src, dst):  # the process dies after one file of the new run is in place
        if renamed and str(dst).endswith("summary.json"):
            raise KeyboardInterrupt
        real_replace(src, dst)
        if str(dst).endswith("trajectory.csv"):
            renamed.append(dst)

    import sipfbm

    run = sipfbm.simulate(sipfbm.SIPFBM(), sipfbm.LQRController(sipfbm.PAPER_K),
                          sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), 0.08, 1e-3)
    monkeypatch.setattr(os, "replace", killed_after_the_first)
    with pytest.raises(KeyboardInterrupt):
        run.save(tmp_path, figures=False)
    monkeypatch.setattr(os, "replace", real_replace)
    capsys.readouterr()
    assert renamed  # a new trajectory.csv now lies beside the old summary.json
    code = main(["identify", str(tmp_path / "trajectory.csv")])  # takes the summary's dt for the CSV
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "stopped while replacing its files" in err, err
    assert len(Trajectory.from_csv(tmp_path / "trajectory.csv").t) == 81  # the CSV alone is whole: read


def test_a_file_of_another_run_beside_the_manifest_is_refused_where_both_are_used(capsys, tmp_path):
    assert _simulate(tmp_path / "a") == 0
    assert _simulate(tmp_path / "b", "--t-final", "0.08") == 0
    os.replace(tmp_path / "b" / "trajectory.csv", tmp_path / "a" / "trajectory.csv")
    code = main(["identify", str(tmp_path / "a" / "trajectory.csv")])
    err = capsys.readouterr().err
    assert code == 2 and "is not the file of the run that wrote" in err, err


def test_a_directory_without_a_manifest_is_read_as_before(tmp_path):
    from sipfbm.core.outputs import MANIFEST

    assert _simulate(tmp_path) == 0
    (tmp_path / MANIFEST).unlink()
    assert len(Trajectory.from_csv(tmp_path / "trajectory.csv").t) == 51
