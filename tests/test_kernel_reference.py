"""The kernels against the outputs stored at commit 11d1013 (tests/data/kernel_reference.npz).

That code was cross-checked against MuJoCo and a Kane derivation (tests/validation/); the stored
file was written by ``tests/data/make_kernel_reference.py`` before the leaner kernel replaced it
(issue 10, item 1). Results must agree within 1e-12 relative (to the row's largest entry) with
the same statuses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sipfbm
from sipfbm.engine import kernels as _kernels, simloop as _simloop
from sipfbm.control import LQRController

REF = np.load(Path(__file__).parent / "data" / "kernel_reference.npz")
MODEL = sipfbm.SIPFBM()
P = MODEL.parameter_array
Z, TAU, FORCE, ARM = REF["z"], REF["tau"], REF["force"], float(REF["arm"])
RTOL = 1e-12


def _close(got, want, ok):
    """Rows ``ok`` agree within RTOL of each row's largest magnitude; the others are untouched (NaN)."""
    scale = np.abs(want[ok]).max(axis=1, keepdims=True)
    err = np.abs(got[ok] - want[ok])
    assert (err <= RTOL * scale).all(), f"largest relative error {(err / scale).max():.3g}"


def test_the_reference_was_written_at_the_cross_checked_commit():
    assert str(REF["commit"]).startswith("11d10133a5f9")
    assert (REF["rows_b1_n0_free_status"] == 0).sum() > 350  # mostly real results


@pytest.mark.parametrize("branch", [1, -1])
@pytest.mark.parametrize("nsub, h", [(0, 0.0), (1, 1e-3), (3, 5e-4)])
@pytest.mark.parametrize("pushed", [False, True])
def test_dynamics_rows_match_the_reference(branch, nsub, h, pushed):
    key = f"rows_b{branch}_n{nsub}_{'push' if pushed else 'free'}"
    force = FORCE if pushed else np.zeros_like(FORCE)
    out = np.full((len(Z), 8), np.nan)
    st = np.full(len(Z), -1, dtype=np.int64)
    _kernels.dynamics_rows(Z, TAU, force, ARM, P, branch, h, nsub, out, st, _kernels.new_work())
    np.testing.assert_array_equal(st, REF[key + "_status"])
    ok = st == 0
    _close(out, REF[key], ok)
    assert np.isnan(out[~ok]).all()


@pytest.mark.parametrize("branch", [1, -1])
def test_forward_dynamics_single_and_batch_match_the_reference(branch):
    model = sipfbm.SIPFBM(branch=branch)
    want, st = REF[f"rows_b{branch}_n0_free"], REF[f"rows_b{branch}_n0_free_status"]
    ok = np.flatnonzero(st == 0)
    _close(model.forward_dynamics(Z[ok], TAU[ok]), want[ok], np.ones(len(ok), bool))
    single = np.array([model.forward_dynamics(Z[i], TAU[i]) for i in ok])
    _close(single, want[ok], np.ones(len(ok), bool))


@pytest.mark.parametrize("branch", [1, -1])
def test_observables_match_the_reference(branch):
    n = len(Z)
    rr, e, c, base = np.empty((n, 12)), np.empty(n), np.empty(n), np.empty((n, 2))
    st = np.empty(n, dtype=np.int64)
    _kernels.observables_batch(Z, P, branch, rr, e, c, base, st)
    pre = f"obs_b{branch}_"
    np.testing.assert_array_equal(st, REF[pre + "status"])
    ok = st == 0
    _close(rr, REF[pre + "rr"], ok)
    _close(base, REF[pre + "base"], ok)
    assert np.abs(e[ok] - REF[pre + "energy"][ok]).max() <= RTOL * np.abs(REF[pre + "energy"][ok]).max()
    assert np.abs(c[ok] - REF[pre + "closure"][ok]).max() <= 1e-15  # m: round-off of a zero
    assert np.isnan(rr[~ok]).all() and np.isnan(e[~ok]).all()


def test_the_sampled_loop_with_a_knock_matches_the_reference():
    ctrl = LQRController(sipfbm.PAPER_K)
    fk = REF["loop_force"]
    steps = len(fk)
    Zr, TAUr, Y = np.empty((steps + 1, 8)), np.empty((steps, 2)), np.empty((steps, 8))
    done, code = _simloop.run_linear(REF["loop_z0"], P, 1, 1e-3, 2, ctrl.K, ctrl.z_eq, ctrl.tau_limit, False,
                                     np.zeros(4), np.zeros((steps, 4)), False, 0.0, fk, ARM, 1.0, 0.05,
                                     Zr, TAUr, Y)
    assert (done, code) == (int(REF["loop_done"]), int(REF["loop_code"]))
    _close(Zr, REF["loop_Z"], np.ones(steps + 1, bool))
    _close(TAUr, REF["loop_TAU"], np.ones(steps, bool))
