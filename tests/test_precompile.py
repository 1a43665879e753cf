"""`sipfbm compile`: the kernels a command uses land in numba's disk cache, in fresh processes."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sipfbm.cli.commands import main
from sipfbm.core.errors import SettingsError
from sipfbm.cli.precompile import TASKS, precompile


def test_unknown_tasks_and_bad_job_counts_are_refused_by_name():
    with pytest.raises(SettingsError, match="unknown compile task"):
        precompile(tasks=("warp-drive",))
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(SettingsError, match="jobs"):
            precompile(jobs=jobs, tasks=("batch",))


def test_a_compile_in_a_fresh_cache_directory_fills_it_with_the_kernels_of_its_task(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = "from sipfbm.cli.precompile import precompile; print(precompile(jobs=2, tasks=('batch',)))"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    cached = {p.name.split("-")[0] for p in Path(tmp_path).rglob("*.nbi")}
    assert "kernels.forward_one" in cached  # the single-state fast path
    assert any(name.startswith("kernels.") and "batch" in name for name in cached)


def test_every_task_is_documented():
    assert all(f.__doc__ for f in TASKS.values())


def test_the_command_refuses_a_bad_job_count_in_one_line(capsys):
    assert main(["compile", "--jobs", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs" in err[0]


def test_the_command_offers_every_task():
    from sipfbm.cli.commands import cli

    only = next(p for p in cli.commands["compile"].params if p.name == "only")
    assert tuple(only.type.choices) == tuple(TASKS)
