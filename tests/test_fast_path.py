"""The single-state fast path of SIPFBM.forward_dynamics: the same numbers as a batch row, the same checks."""

from __future__ import annotations

import pickle
import threading

import numpy as np
import pytest

import sipfbm
from sipfbm import SettingsError, StateError
from sipfbm.core import state as S

MODEL = sipfbm.SIPFBM()
Z = S.PAPER_EQUILIBRIUM.copy()
Z[S.PHI], Z[S.THETA], Z[S.DQ1] = 0.05, -0.05, 0.3
TAU = np.array([0.01, -0.02])


def _row(z, tau):
    return MODEL.forward_dynamics(np.array(z, float)[None], np.array(tau, float)[None])[0]


@pytest.mark.parametrize("make", [
    lambda z: z,
    lambda z: z.tolist(),
    lambda z: np.repeat(z, 2)[::2],  # strided
    lambda z: z.astype(np.float32).astype(np.float64),
    lambda z: z.astype(">f8"),  # big-endian
    lambda z: np.frombuffer(np.r_[0.0, z].tobytes(), dtype=np.float64)[1:],  # read-only
])
def test_any_single_state_gives_the_batch_row_bit_for_bit(make):
    z = make(Z)
    np.testing.assert_array_equal(MODEL.forward_dynamics(z, TAU), _row(np.asarray(z, float), TAU))
    tau = make(np.r_[TAU, TAU, TAU, TAU])[:2]
    np.testing.assert_array_equal(MODEL.forward_dynamics(Z, tau), _row(Z, np.asarray(tau, float)))


def test_out_receives_the_result():
    out = np.full(8, np.nan)
    got = MODEL.forward_dynamics(Z, TAU, out)
    assert got is out
    np.testing.assert_array_equal(out, _row(Z, TAU))
    outs = np.empty((3, 8))
    assert MODEL.forward_dynamics(np.tile(Z, (3, 1)), TAU, out=outs) is outs
    np.testing.assert_array_equal(outs[2], out)


@pytest.mark.parametrize("out", [np.empty(7), np.empty(8, np.float32), np.empty(16)[::2], [0.0] * 8,
                                 np.frombuffer(bytes(64), dtype=np.float64), np.empty((1, 8))])
def test_a_bad_out_is_a_settings_error(out):
    with pytest.raises(SettingsError, match="out must be") as info:
        MODEL.forward_dynamics(Z, TAU, out)
    assert info.value.settings == ("out",)


def test_the_checks_stay_and_out_is_left_alone_on_an_error():
    out = np.full(8, 7.0)
    bad = Z.copy()
    bad[3] = np.nan
    with pytest.raises(StateError, match="non-finite state z"):
        MODEL.forward_dynamics(bad, TAU, out)
    with pytest.raises(StateError, match="non-finite input tau"):
        MODEL.forward_dynamics(Z, np.array([np.inf, 0.0]), out)
    fast = Z.copy()
    fast[4:] = 1e155
    with pytest.raises(StateError, match=r"non-finite result \(the accelerations overflow\)"):
        MODEL.forward_dynamics(fast, TAU, out)
    with pytest.raises(sipfbm.SingularityError):
        MODEL.forward_dynamics(np.r_[np.pi, 0, 0, np.pi, 0, 0, 0, 0], TAU, out)
    with pytest.raises(StateError, match="shape"):
        MODEL.forward_dynamics(Z[:7], TAU)
    with pytest.raises(StateError, match=r"tau must have shape \(2,\)"):
        MODEL.forward_dynamics(Z, np.tile(TAU, (2, 1)))
    np.testing.assert_array_equal(out, 7.0)


def test_a_model_pickles_after_its_fast_path_was_used_and_threads_share_it():
    MODEL.forward_dynamics(Z, TAU)
    back = pickle.loads(pickle.dumps(MODEL))
    np.testing.assert_array_equal(back.forward_dynamics(Z, TAU), _row(Z, TAU))
    rng = np.random.default_rng(0)
    zs = np.tile(Z, (200, 1)) + rng.uniform(-0.05, 0.05, (200, 8))
    want = MODEL.forward_dynamics(zs, TAU)
    bad = []

    def work():
        for z, w in zip(zs, want):
            if not np.array_equal(MODEL.forward_dynamics(z, TAU), w):
                bad.append(z)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not bad
