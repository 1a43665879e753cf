"""The lockstep loop (sipfbm.engine.lockstep): its sine, its step against dynamics_rows, its sweep against run_linear."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

import sipfbm
from sipfbm.model import numeric_generated as gen
from sipfbm.engine import kernels as _kernels, lockstep as _lockstep, simloop as _simloop
from sipfbm.sim import sweep as sw
from sipfbm.engine.sincos import RANGE
from sipfbm.control import design_controller
from sipfbm.core.stops import FALL_LIMIT, SINGULARITY_LIMIT, StopCode
from sipfbm.sim.trajectory import SETTLING_BAND, settling_index, tilt

MODEL = sipfbm.SIPFBM(sipfbm.Parameters())
P = MODEL.params.as_array()


@numba.njit(error_model="numpy")
def _sincos_all(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = _lockstep.sincos(x[i])


@pytest.mark.parametrize("lo, hi, n", [(-10.0, 10.0, 2_000_001), (-RANGE, RANGE, 2_000_000)])
def test_sincos_is_within_1e_15_of_libm(lo, hi, n):
    x = np.linspace(lo, hi, n)
    x = np.concatenate([x, np.arange(-64, 65) * (math.pi / 4), np.arange(-64, 65) * (math.pi / 2) + 1e-9])
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos_all(x, s, c)
    assert np.abs(s - np.sin(x)).max() <= 1e-15
    assert np.abs(c - np.cos(x)).max() <= 1e-15


def _trig_args(rho):
    out = []
    for v in rho:
        out += [math.sin(v), math.cos(v)]
    return out


def test_scalar_generated_kernels_agree_with_the_array_kernels():
    rng = np.random.default_rng(3)
    for _ in range(50):
        rho = rng.uniform(-3, 3, 6)
        rhod = rng.normal(0, 2, 6)
        M, c, g, a, R = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6), np.empty((6, 4))
        gen.forward_terms(rho, rhod, P, M, c, g, a)
        gen.projection(rho, P, R)
        sc = _trig_args(rho)
        ref = np.concatenate([M.ravel(), c, g, a])
        ft = np.array(gen.forward_terms_s(*sc, *rhod, P))
        np.testing.assert_allclose(ft, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())
        Rs = np.array(gen.projection_s(*sc[0:4], *sc[8:12], P)).reshape(6, 4)
        np.testing.assert_allclose(Rs, R, rtol=1e-11, atol=1e-11 * np.abs(R).max())


def _states(n, seed):
    rng = np.random.default_rng(seed)
    z = np.tile(sipfbm.PAPER_EQUILIBRIUM, (n, 1))
    z[:, [0, 3]] += rng.uniform(-0.3, 0.3, (n, 2))
    z[:, 1:3] += rng.uniform(-0.3, 0.3, (n, 2))
    z[:, 4:] += rng.normal(0, 1.0, (n, 4))
    return z, rng.normal(0, 2.0, (n, 2))


def test_step_lanes_matches_dynamics_rows_with_the_same_statuses():
    z, tau = _states(203, 5)  # not a multiple of LANES
    z[7, 2] = np.nan
    tau[11, 0] = np.inf
    z[13, 0], z[13, 3] = math.pi, 0.0  # the elbows 4 L apart: unreachable
    z[17, 4:] = 1e200  # a stage that overflows
    for nsub in (1, 3):
        out = np.full_like(z, -7.0)
        st = np.full(len(z), -1, dtype=np.int64)
        _lockstep.step_lanes(z, tau, P, 1, 1e-3, nsub, out, st)
        ref = np.full_like(z, -7.0)
        st_ref = np.full(len(z), -1, dtype=np.int64)
        _kernels.dynamics_rows(z, tau, np.zeros((len(z), 3)), 0.0, P, 1, 1e-3, nsub, ref, st_ref,
                               _kernels.new_work())
        np.testing.assert_array_equal(st, st_ref)
        assert {int(st[7]), int(st[11]), int(st[13]), int(st[17])} == {
            StopCode.NONFINITE, StopCode.UNREACHABLE}
        ok = st_ref == StopCode.OK
        assert ok.sum() >= 190
        np.testing.assert_allclose(out[ok], ref[ok], rtol=1e-12, atol=1e-12)


def _alone(z0, controller, n, dt):
    """One run through today's per-run loop, read as sweep read it; and the tilt change of its last step."""
    Z, TAU, Y = np.empty((n + 1, 8)), np.empty((n + 1, 2)), np.empty((n + 1, 8))
    done, code = _simloop.run_linear(z0, P, MODEL.branch, dt, 1, controller.K, controller.z_eq,
                                     controller.tau_limit, 0, np.zeros(4), np.zeros((n, 4)), False, 0.0,
                                     np.zeros((n, 3)), MODEL.params.lcp, FALL_LIMIT, SINGULARITY_LIMIT,
                                     Z, TAU, Y)
    tilts = tilt(Z[: done + 1])
    settled = settling_index(tilts, SETTLING_BAND)
    leap = abs(tilts[-1] - tilts[-2]) if done else 0.0
    return (int(code), int(done), tilts.max(), np.abs(TAU[:done]).max() if done else 0.0,
            np.nan if settled is None else settled * dt, leap)


def _check_sweep(z0s, t_final, dt=1e-3):
    n = int(round(t_final / dt))
    controller = design_controller("paper", MODEL.params, dt)
    result = sw.sweep(MODEL, controller, z0s, t_final, dt)
    codes = []
    for i, z0 in enumerate(z0s):
        code, done, peak, peak_tau, settle, leap = _alone(z0, controller, n, dt)
        codes.append(code)
        assert result.code[i] == code, i
        assert result.t_end[i] == done * dt, i
        # A last step that leaps by more than 0.1 rad crossed a near-singular pose, where the
        # round-off of the two evaluations (1e-16) is amplified: there, 1e-8 relative.
        tol = 1e-12 if leap < 0.1 else 1e-8 * peak
        assert abs(result.peak_tilt[i] - peak) <= tol, i
        assert abs(result.peak_torque[i] - peak_tau) <= 1e-9 * max(1.0, peak_tau), i
        assert (np.isnan(settle) and np.isnan(result.settling_time[i])) or result.settling_time[i] == settle, i
    return codes


def test_the_sweep_has_the_outcomes_of_each_run_alone():
    """The CLI's sweep (5 deg, 10 s): every run balances, with the outcomes of the run alone."""
    codes = _check_sweep(sw.random_tilts(40, math.radians(5.0), seed=0), 10.0)
    assert set(codes) == {StopCode.OK}


def test_the_sweep_has_the_stop_codes_of_each_run_alone():
    """Large tilts: runs fall, meet the singularity limit or leave the workspace, as each alone."""
    codes = _check_sweep(sw.random_tilts(70, math.radians(22.0), seed=4), 3.0)
    assert {StopCode.FELL, StopCode.NEAR_SINGULAR, StopCode.UNREACHABLE} <= set(codes), set(codes)


def test_the_sweep_reports_progress_for_every_run():
    controller = design_controller("paper", MODEL.params, 1e-3)
    seen = []
    z0s = sw.random_tilts(300, math.radians(3.0), seed=1)
    result = sw.sweep(MODEL, controller, z0s, 0.05, 1e-3, workers=1, progress=seen.append)
    assert sum(seen) == 300 and len(seen) >= 2
    assert result.workers == 1


def test_the_scalar_push_jacobians_agree_with_the_array_kernel():
    """pendulum_axis_jacobians_s (the push of every compiled path) against pendulum_axis_jacobians."""
    rng = np.random.default_rng(4)
    for _ in range(50):
        rho = rng.uniform(-3, 3, 6)
        Jb, Jz = np.empty((3, 6)), np.empty((3, 6))
        gen.pendulum_axis_jacobians(rho, P, Jb, Jz)
        ref = np.concatenate([Jb.ravel(), Jz.ravel()])
        got = np.array(gen.pendulum_axis_jacobians_s(*_trig_args(rho)[0:8], P))
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


@pytest.mark.parametrize("n", [1, _lockstep.LANES - 1, _lockstep.LANES + 1, 1000])
def test_derivative_lanes_are_the_row_by_row_forward_dynamics_bit_for_bit(n):
    # The batch of forward_dynamics runs in SIMD lanes: the same numbers, rows and statuses as the row-by-row
    # kernel, also for rows that fail (a NaN state, an infinite torque, a base beyond reach or at a singularity).
    rng = np.random.default_rng(n)
    z = np.tile(sipfbm.PAPER_EQUILIBRIUM, (n, 1))
    z[:, :4] += rng.uniform(-1.5, 1.5, (n, 4))
    z[:, 4:] = rng.uniform(-5.0, 5.0, (n, 4))
    tau = rng.uniform(-1.0, 1.0, (n, 2))
    z[n // 2, 3] = np.nan
    tau[n // 3, 1] = np.inf
    z[0, 0] = 3.0  # with q2 = pi/2 + ...: a base out of reach
    rows, lanes = np.full_like(z, 7.0), np.full_like(z, 7.0)
    s_rows, s_lanes = np.zeros(n, np.int64), np.zeros(n, np.int64)
    _kernels.forward_dynamics_batch(z, tau, P, 1, rows, s_rows)
    _lockstep.derivative_lanes(z, tau, P, 1, lanes, s_lanes)
    np.testing.assert_array_equal(s_lanes, s_rows)
    assert np.array_equal(lanes, rows, equal_nan=True)
    if n == 1000:
        assert {int(StopCode.OK), int(StopCode.NONFINITE)} <= set(s_rows.tolist()) and len(set(s_rows.tolist())) >= 3
    np.testing.assert_array_equal(MODEL.forward_dynamics(z[s_rows == 0], tau[s_rows == 0]), rows[s_rows == 0])
