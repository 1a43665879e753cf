"""A real loop's log on a uniform grid: jitter interpolated away, gaps cut, uniform logs untouched.

``sipfbm run`` samples each cycle a little early or late (8-25 % of its steps more than 1 % off
the period) and skips deadlines after an overrun; identification needs uniform samples.
"""

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.core.errors import StateError
from sipfbm.identification.filters import _equation_filter


def _motion(t):
    """A smooth excited motion (rad) and a held torque (N m)."""
    q = np.column_stack([0.05 * np.sin(2 * np.pi * 1.3 * t), 0.02 * np.sin(2 * np.pi * 3.1 * t + 0.4),
                         0.03 * np.cos(2 * np.pi * 0.7 * t), np.pi / 2 + 0.04 * np.sin(2 * np.pi * 2.2 * t)])
    tau = np.column_stack([0.1 * np.sign(np.sin(2 * np.pi * 0.9 * t)), 0.05 * np.cos(2 * np.pi * 1.7 * t)])
    return q, tau


def test_a_uniform_log_is_returned_bit_for_bit():
    t = np.arange(3000) * 1e-3
    q, tau = _motion(t)
    t2, q2, tau2 = idn.on_uniform_grid(t, q, tau)
    assert t2 is t and q2 is q and tau2 is tau


def test_a_jittered_log_is_interpolated_onto_the_grid_of_its_period():
    rng = np.random.default_rng(3)
    step = 1e-3
    t = np.arange(4000) * step + rng.uniform(-0.25, 0.25, 4000) * step  # each sample up to 25 % early or late
    t.sort()
    q, tau = _motion(t)
    grid, q_grid, tau_grid = idn.on_uniform_grid(t, q, tau, step=step)
    assert np.allclose(np.diff(grid), step, rtol=1e-9, atol=0)
    truth, _ = _motion(grid)
    # linear interpolation: error at most h^2/8 max|q''| for the largest step h (1.5 periods here)
    h = np.diff(t).max()
    bound = h**2 / 8 * (0.05 * (2 * np.pi * 1.3) ** 2 + 0.04 * (2 * np.pi * 2.2) ** 2 + 0.03 * (2 * np.pi * 3.1) ** 2)
    assert np.abs(q_grid - truth).max() <= bound
    held = np.searchsorted(t, grid, side="right") - 1  # the command sent last at or before each grid time
    assert np.array_equal(tau_grid, tau[held])


def test_a_gap_of_skipped_deadlines_cuts_the_log_and_short_pieces_are_left_out():
    step = 1e-3
    t = np.concatenate([np.arange(2000) * step, 2.1 + np.arange(300) * step, 2.5 + np.arange(1500) * step])
    q, tau = _motion(t)
    pieces = idn.uniform_pieces(t, q, tau, step, min_samples=500)
    assert [len(p[0]) for p in pieces] == [2000, 1500]  # the 300-sample piece between two gaps is too short
    assert pieces[1][0][0] == pytest.approx(2.5)


def test_pieces_are_long_enough_for_the_equation_filter():
    assert idn.samples_needed(None, 1e-3) == idn.MIN_SAMPLES
    n = idn.samples_needed(3.0, 1e-3)
    t = np.arange(n) * 1e-3
    q, tau = _motion(t)
    x = np.column_stack([q, tau])
    _equation_filter(x, 3.0, 1e-3)  # no "too short"
    with pytest.raises(StateError, match="too short"):
        _equation_filter(x[:-1], 3.0, 1e-3)


def test_a_reading_logged_twice_is_one_sample_and_the_log_goes_on_the_grid():
    # a loop that got no new reading in time logs the last one again, with its time: one sample, the
    # later command held from it; with the rig's 0.25 ms ticks the first step is off the period too
    t = np.concatenate([[0.0], 0.00075 + np.arange(2999) * 1e-3])
    t = np.insert(t, 500, t[500])  # row 500 repeated
    q, tau = _motion(t)
    tau[501] += 0.01  # the command the loop sent in the repeated cycle
    t2, q2, tau2 = idn.on_uniform_grid(t, q, tau)
    assert np.all(np.abs(np.diff(t2) - 1e-3) < 1e-12)
    k = int(np.searchsorted(t2, t[501] - 1e-12))  # the grid point at or after the repeated time
    np.testing.assert_array_equal(tau2[k], tau[501])
    idn.check_log(idn.Log("twice", t2, q2, tau2))


def test_a_late_reading_older_than_the_last_is_left_out():
    t = np.arange(3000) * 1e-3 + 0.0002 * (np.arange(3000) % 3 == 0)  # jittered: resampled
    t = np.insert(t, 1000, t[998])  # a reading from two samples ago, logged late
    q, tau = _motion(t)
    t2, q2, tau2 = idn.on_uniform_grid(t, q, tau)
    assert np.all(np.diff(t2) > 0) and len(t2) >= 2999
    idn.check_log(idn.Log("late", t2, q2, tau2))


def test_deadlines_skipped_after_overruns_are_bridged_with_the_held_command():
    # a loaded machine's 12 s run: 20 overruns each skipping 4 deadlines (5 ms steps); the command was
    # held across each, so the log stays one piece on the grid, the torque exact at every grid time
    step = 1e-3
    t = np.arange(12000) * step
    skipped = np.concatenate([np.arange(k, k + 4) for k in range(500, 12000, 575)[:20]])
    t = np.delete(t, skipped)
    q, tau = _motion(t)
    (t2, q2, tau2), = idn.uniform_pieces(t, q, tau, step, min_samples=idn.samples_needed(3.0, step))
    assert len(t2) == 12000 and np.all(np.abs(np.diff(t2) - step) < 1e-12)
    held = np.clip(np.searchsorted(t, t2, side="right") - 1, 0, len(t) - 1)
    np.testing.assert_array_equal(tau2, tau[held])


def test_a_log_whose_pieces_are_all_too_short_is_refused_saying_so():
    step = 1e-3
    t = np.concatenate([k * 0.6 + np.arange(500) * step for k in range(6)])  # 100 ms gaps every 0.5 s
    q, tau = _motion(t)
    with pytest.raises(sipfbm.StateError, match=r"cut at 5 gaps .* longest piece has 500 samples, fewer than the 2411"):
        idn.uniform_pieces(t, q, tau, step, min_samples=2411)
