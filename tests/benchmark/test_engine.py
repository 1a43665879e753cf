"""The engine: local threads and a 2-process Dask cluster give the same numbers; a resumed benchmark equals
an uninterrupted one; bad controllers, schedulers and resume directories are one line, rc 2, nothing touched."""

import os
import socket
from pathlib import Path

import numpy as np
import pytest

from sipfbm.benchmark import Plan, run_benchmark
from sipfbm.benchmark.engine import DaskExecutor, LocalExecutor
from sipfbm.benchmark.store import ChunkStore, ResumeError
from sipfbm.cli.commands import main

ROOT = str(Path(__file__).resolve().parents[2])
#: Every path: lockstep sweep (mismatch, tilt), compiled lanes (lag, knock), the Python path (python_paper).
PLAN = Plan(controllers=("paper", "tests.benchmark.helpers:python_paper"), criteria=("mismatch", "lag", "knock", "tilt"),
            runs_per_criterion=12, t_final=1.0, seed=3)


def _same(a, b):
    assert a.records.keys() == b.records.keys()
    for key in a.records:
        for name in a.records[key]:
            np.testing.assert_array_equal(a.records[key][name], b.records[key][name], err_msg=str((key, name)))


@pytest.fixture(scope="module")
def local():
    return run_benchmark(PLAN, LocalExecutor(2))


def test_local_dask_results_are_bit_identical(local, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [ROOT, os.environ.get("PYTHONPATH")])))
    with DaskExecutor(local_workers=2, timeout=60) as ex:
        dask = run_benchmark(PLAN, ex)
    _same(local, dask)
    assert "local x2" in dask.executor


def test_one_thread_and_two_give_the_same_records(local):
    _same(local, run_benchmark(PLAN, LocalExecutor(1)))


class _Stop(Exception):
    pass


def test_a_resumed_benchmark_equals_an_uninterrupted_one(local, tmp_path):
    done = []

    def interrupt(n):
        done.append(n)
        if len(done) == 3:
            raise _Stop

    with pytest.raises(_Stop):
        run_benchmark(PLAN, LocalExecutor(1), ChunkStore(tmp_path, PLAN, resume=False), progress=interrupt)
    kept = sorted(p.name for p in (tmp_path / "chunks").iterdir())
    assert len(kept) == 3 and len(PLAN.chunks()) > 3
    seen = []
    resumed = run_benchmark(PLAN, LocalExecutor(2), ChunkStore(tmp_path, PLAN, resume=True), progress=seen.append)
    _same(local, resumed)
    assert sum(seen) == PLAN.total_runs


def test_a_directory_of_another_benchmark_is_refused_untouched(tmp_path):
    ChunkStore(tmp_path, PLAN, resume=False)
    before = (tmp_path / "plan.json").read_bytes()
    other = Plan(controllers=("dlqr",), runs_per_criterion=12)
    with pytest.raises(ResumeError, match="another benchmark"):
        ChunkStore(tmp_path, other, resume=True)
    with pytest.raises(ResumeError, match="already holds a benchmark"):
        ChunkStore(tmp_path, PLAN, resume=False)
    with pytest.raises(ResumeError, match="no benchmark to resume"):
        ChunkStore(tmp_path / "empty", PLAN, resume=True)
    assert (tmp_path / "plan.json").read_bytes() == before


def _cli(capsys, *args):
    rc = main(["benchmark", *args])
    err = capsys.readouterr().err.strip().splitlines()
    return rc, [line for line in err if not line.startswith("benchmark")]


@pytest.mark.parametrize("spec, words", [
    ("nope", "unknown controller 'nope'"),
    ("no_such_module_xyz:f", "cannot import 'no_such_module_xyz'"),
    ("tests.benchmark.helpers:missing", "no callable 'missing'"),
    ("tests.benchmark.helpers:not_a_controller", "not a controller"),
    ("tests.benchmark.helpers:failing", "the factory failed: RuntimeError: no gains"),
])
def test_bad_controllers_are_one_line_rc_2_and_write_nothing(capsys, tmp_path, spec, words):
    rc, err = _cli(capsys, spec, "-o", str(tmp_path / "out"))
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "out").exists()


def test_a_scheduler_that_does_not_answer_is_one_line_rc_2(capsys):
    pytest.importorskip("distributed")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc, err = _cli(capsys, "paper", "--scheduler", f"tcp://127.0.0.1:{port}", "--runs-per-criterion", "8")
    assert rc == 2 and len(err) == 1 and "did not answer within" in err[0], err


def test_the_cli_resume_of_another_benchmark_is_refused(capsys, tmp_path):
    out = tmp_path / "b"
    args = ["paper", "--criteria", "lag", "--runs-per-criterion", "8", "--t-final", "0.5", "--no-figure"]
    assert main(["benchmark", *args, "-o", str(out)]) == 0
    files = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    rc, err = _cli(capsys, "dlqr", *args[1:], "--resume", str(out))
    assert rc == 2 and len(err) == 1 and "another benchmark" in err[0], err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == files
    assert main(["benchmark", *args, "--resume", str(out)]) == 0  # the same benchmark resumes (all chunks read back)


def test_conflicting_engine_options_are_refused(capsys):
    rc, err = _cli(capsys, "paper", "--scheduler", "tcp://127.0.0.1:1", "--dask-local", "2")
    assert rc == 2 and "not both" in err[0]
    rc, err = _cli(capsys, "paper", "--runs-per-criterion", "0")
    assert rc == 2 and "runs_per_criterion" in err[0]
