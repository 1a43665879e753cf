"""Finite inputs whose results overflow are a named StateError, never NaN or inf (issue 9, finding 10).

Rates of 1e155 rad/s square to 1e310 in the Coriolis terms; torques of 1e308 N m divided by a
small reduced inertia overflow. Whatever the magnitude of a finite state and torque, the model
answers with finite numbers or a StateError ("non-finite result ... at z = ..."), and no
RuntimeWarning (the suite turns those into errors anyway; here they are errors explicitly).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sipfbm import PAPER_EQUILIBRIUM, SIPFBM, KinematicsError, StateError

pytest.importorskip("numba")
from sipfbm.engine import kernels as K  # noqa: E402

MODEL = SIPFBM()


def huge(max_exp: float = 308.0):
    """Finite floats of any magnitude up to 1e308, both signs, log-uniform (and exact zeros)."""
    mag = st.floats(-3.0, max_exp).map(lambda e: 10.0**e)
    return st.one_of(st.just(0.0), st.tuples(mag, st.sampled_from((1.0, -1.0))).map(lambda t: t[0] * t[1]))


def _state(angles, rates):
    z = PAPER_EQUILIBRIUM.copy()
    z[:4] += np.asarray(angles)
    z[4:] = rates
    return z


angles = st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4)
rates = st.lists(huge(), min_size=4, max_size=4)
torques = st.lists(huge(), min_size=2, max_size=2)


@settings(max_examples=400, deadline=None)
@given(angles=angles, rates=rates, tau=torques)
def test_forward_dynamics_is_finite_or_a_state_error(angles, rates, tau):
    z = _state(angles, rates)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            zdot = MODEL.forward_dynamics(z, np.array(tau))
        except StateError as exc:
            assert "non-finite result" in str(exc) and "at z = " in str(exc)
            return
        except KinematicsError:
            return  # not the subject here
    assert np.all(np.isfinite(zdot))


@settings(max_examples=300, deadline=None)
@given(angles=angles, rates=rates)
def test_energy_and_full_coordinates_are_finite_or_a_state_error(angles, rates):
    z = _state(angles, rates)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for f in (MODEL.energy, MODEL.full_coordinates):
            try:
                out = f(z)
            except StateError as exc:
                assert "non-finite result" in str(exc)
                continue
            assert np.all(np.isfinite(out))


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(st.tuples(angles, rates, torques), min_size=1, max_size=6), h=st.sampled_from((1e-3, 0.1)))
def test_the_kernel_marks_each_row_and_never_returns_a_non_finite_ok_row(rows, h):
    z = np.array([_state(a, r) for a, r, _ in rows])
    tau = np.array([t for _, _, t in rows], dtype=float)
    force = np.zeros((len(rows), 3))
    for nsub in (0, 1, 3):
        out = np.full_like(z, 7.0)
        status = np.full(len(rows), -1, dtype=np.int64)
        K.dynamics_rows(z, tau, force, 0.3, MODEL.parameter_array, 1, h, nsub, out, status, K.new_work())
        assert set(status) <= {K.STATUS_OK, K.STATUS_NONFINITE, K.STATUS_SINGULAR, K.STATUS_NOT_PD,
                               K.STATUS_UNREACHABLE}
        assert np.all(np.isfinite(out[status == K.STATUS_OK]))


def test_the_findings_of_the_hostile_run():
    z = PAPER_EQUILIBRIUM.copy()
    fast = z.copy()
    fast[4:] = 1e155
    with pytest.raises(StateError, match=r"non-finite result \(the accelerations overflow\) at z = .*1\.0+e\+155"):
        MODEL.forward_dynamics(fast, np.zeros(2))
    with pytest.raises(StateError, match=r"non-finite result .* tau = \[1\.e\+308, 1\.e\+308\]"):
        MODEL.forward_dynamics(z, np.array([1e308, 1e308]))
    with pytest.raises(StateError, match=r"non-finite result \(the rates or the energy overflow\)"):
        MODEL.energy(fast)
    with pytest.raises(StateError, match="non-finite result"):
        MODEL.full_matrices(fast)


def test_a_batch_names_the_row_and_the_lenient_observables_give_nan_rows():
    zs = np.tile(PAPER_EQUILIBRIUM, (4, 1))
    zs[2, 4:] = 1e155
    with pytest.raises(StateError, match=r"non-finite result .*\(row 2\)$"):
        MODEL.forward_dynamics(zs, np.zeros(2))
    with pytest.raises(StateError, match=r"\(row 2\)$"):
        MODEL.energy(zs)
    obs = MODEL.observables(zs, strict=False)
    assert np.isnan(obs.energy[2]) and np.all(np.isnan(obs.rho_rhod[2]))
    assert np.all(np.isfinite(np.delete(obs.energy, 2)))


def test_a_state_whose_energy_is_finite_still_evaluates():
    z = PAPER_EQUILIBRIUM.copy()
    z[4:] = 1e100  # squares to 1e200: large, finite
    assert math.isfinite(MODEL.energy(z))
    assert np.all(np.isfinite(MODEL.forward_dynamics(z, np.zeros(2))))
