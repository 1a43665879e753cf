import os
import subprocess
import uuid

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Property-based tests draw fresh examples on every developer run (that is how they find
# bugs). In CI (`CI` set, as .ci/run does) they draw the same examples every time, so that
# a landing is not decided by the luck of one draw; the examples themselves are unchanged.
settings.register_profile("sipfbm-ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("sipfbm-ci")


@pytest.fixture
def rng():
    """A seeded generator: every random configuration in the tests is reproducible."""
    return np.random.default_rng(20150601)


@pytest.fixture
def small_tmpfs(tmp_path):
    """``mount(size)``: a real file system of ``size`` (e.g. ``"100k"``) that fills up mid-write.

    Needs root, as CI and these machines have; skipped, saying why, where mounting is refused
    (the injected-ENOSPC tests cover the same paths). Unmounted afterwards.
    """
    mounted = []

    def mount(size: str):
        where = tmp_path / f"tiny-{uuid.uuid4().hex[:8]}"
        where.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                              capture_output=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here ({done.stderr.decode().strip()}); "
                        "the injected-ENOSPC tests cover the same path")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", str(where)], capture_output=True)
