"""Region of attraction: the Lyapunov level set lies inside the sampled success region on every slice."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.benchmark import roa
from sipfbm.benchmark.engine import LocalExecutor
from sipfbm.benchmark.runs import run_starts
from sipfbm.core.stops import FALL_LIMIT

T_FINAL = 3.0


@pytest.fixture(scope="module")
def estimate():
    return roa.estimate("lqr", grid=15, samples=400, t_final=T_FINAL, seed=1, executor=LocalExecutor(2))


def test_P_is_the_riccati_solution_for_the_continuous_lqr():
    A, B = sipfbm.SIPFBM().linearize()
    design = sipfbm.lqr(A, B)
    np.testing.assert_allclose(roa.lyapunov_P(A, B, design.K), design.P, rtol=1e-8, atol=1e-10)


def test_the_ellipsoid_volume_formula_against_monte_carlo():
    P = np.diag(np.arange(1.0, 9.0))
    rho = 0.5
    half = np.sqrt(rho / np.diag(P))  # the ellipsoid's semi-axes; the box just holds it
    z = np.random.default_rng(0).uniform(-1, 1, (400_000, 8)) * half
    frac = np.mean(np.einsum("ni,ij,nj->n", z, P, z) < rho)
    assert roa.ellipsoid_volume(P, rho) / np.prod(2 * half) == pytest.approx(frac, rel=0.05)


def test_the_level_set_is_inside_the_success_region_on_every_slice(estimate):
    """Fresh random points of each slice inside V < rho (not the points rho was found from) all balance."""
    assert 0 < estimate.level < math.inf
    rng = np.random.default_rng(99)
    checked = 0
    for name, s in estimate.slices.items():
        half = roa.SLICES[name][3]
        a = rng.uniform(-half[0], half[0], 4000)
        b = rng.uniform(-half[1], half[1], 4000)
        z0 = roa.slice_states(name, a, b, sipfbm.Parameters())
        inside = roa.quadratic(estimate.P, z0) < estimate.level
        assert inside.sum() >= 5, name
        z_in = z0[inside][:60]
        ok = run_starts("lqr", sipfbm.Parameters().__dict__, z_in, 1e-3, int(T_FINAL / 1e-3), FALL_LIMIT,
                        math.radians(2.0))
        assert ok.all(), (name, z_in[~ok][:3])
        assert s.areas()["inside_failed"] == 0
        assert s.success.sum() >= (s.V < s.level).sum()  # the estimate is the smaller region
        checked += len(z_in)
    assert checked >= 40


def test_the_level_set_is_smaller_than_the_sampled_region_in_the_box(estimate):
    assert estimate.box_inside_failed == 0
    assert estimate.box_level_set <= estimate.box_success


def test_each_slice_has_successes_and_failures(estimate):
    for name, s in estimate.slices.items():
        assert 0 < s.success.mean() < 1, name
        i, j = np.unravel_index(np.argmin(s.V), s.V.shape)
        assert s.success[i, j], name  # the equilibrium's neighbourhood balances
