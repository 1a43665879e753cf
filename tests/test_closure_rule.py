"""The five-bar closure in NumPy (sipfbm.model.kinematics) and in numba (sipfbm.engine.kernels) is one rule.

Both decide "do the elbows assemble, and if so is it singular?" on the same number
w = |C2 - C1|^2 / L^2 (kinematics.elbow_distance_sq) with the same bounds, and compute
the passive angles by two different formulas (absolute link angles then wrapped, vs the
atan2 of cross and dot products). Over both branches and the edge bands (|C2 - C1| near
2L from both sides and within round-off of it, near 0, the parallel-singularity band),
they must give the same status and the same angles within round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from sipfbm import Parameters, SingularityError, UnreachableError
from sipfbm.model import kinematics as kin

K = pytest.importorskip("sipfbm.engine.kernels", reason="the compiled kernels need numba")

P = Parameters()
L = P.L
EPS = np.finfo(float).eps
OK, UNREACHABLE, SINGULAR = K.STATUS_OK, K.STATUS_UNREACHABLE, K.STATUS_SINGULAR


def numpy_closure(q1: float, q2: float, branch: int):
    try:
        return OK, np.array(kin.passive_angles(q1, q2, P, branch=branch))
    except UnreachableError:
        return UNREACHABLE, None
    except SingularityError:
        return SINGULAR, None


def numba_closure(q1: float, q2: float, branch: int):
    out = np.full(2, np.nan)
    status = K.passive_angles(q1, q2, L, branch, out)
    return status, (out if status == OK else None)


def q2_at_distance(q1: float, D: float, side: int) -> float | None:
    """q2 that puts the elbows D * L apart given q1 (one of two solutions), or None."""
    ux, uy = 2.0 - math.cos(q1), -math.sin(q1)  # (B - C1) / L, B = (2L, 0) the right base joint
    r = math.hypot(ux, uy)
    c = (D * D - r * r - 1.0) / (2.0 * r)  # |u + v|^2 = D^2 with v = (cos q2, sin q2)
    if abs(c) > 1.0:
        return None
    return math.atan2(uy, ux) + side * math.acos(c)


# |C2 - C1| / L in the bands where the two implementations used to disagree, and elsewhere.
REACH = kin.REACH_TOL
distances = st.one_of(
    st.floats(-4 * REACH, 4 * REACH).map(lambda d: 2.0 * (1.0 + d)),  # around both edges of the merged band
    st.floats(-1e-15, 1e-15).map(lambda d: 2.0 * (1.0 + d)),  # within round-off of 2L: parallel band
    st.floats(-12.0, -7.0).map(lambda e: 10.0**e),  # elbows (nearly) coinciding, around SINGULARITY_TOL
    st.floats(0.0, 4.0),  # anywhere, 4 L being the largest elbow distance
)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    q1=st.floats(-4 * math.pi, 4 * math.pi),
    D=distances,
    side=st.sampled_from((1, -1)),
    branch=st.sampled_from(kin.BRANCHES),
)
# The old kernel called the first unreachable (the sign of a round-off) where NumPy says singular.
@example(q1=0.4038476024863584, D=2.0, side=1, branch=1)
@example(q1=0.0, D=2.0, side=1, branch=-1)
def test_numpy_and_numba_closures_agree_on_status_and_angles(q1, D, side, branch):
    q2 = q2_at_distance(q1, D, side)
    assume(q2 is not None)
    s_np, b_np = numpy_closure(q1, q2, branch)
    s_nb, b_nb = numba_closure(q1, q2, branch)
    assert s_np == s_nb, f"q1 = {q1!r}, q2 = {q2!r}, branch {branch}: NumPy status {s_np}, numba {s_nb}"
    if s_np == OK:
        diff = np.abs((b_np - b_nb + np.pi) % (2 * np.pi) - np.pi)  # angles mod 2 pi
        assert diff.max() <= 16 * EPS * (1 + abs(q1) + abs(q2)), (q1, q2, branch, b_np, b_nb)


@pytest.mark.parametrize("q", [0.0, 0.4038476024863584, math.pi / 2, -2.0, math.pi])
@pytest.mark.parametrize("branch", kin.BRANCHES)
def test_links_1_and_4_parallel_put_the_elbows_exactly_2L_apart_which_is_singular(q, branch):
    # q1 = q2: C2 - C1 = (2L, 0). The loop closes with links 2, 3 stretched along C1 C2: the
    # parallel singularity, not an unreachable pose.
    assert kin.elbow_distance_sq(math.cos(q), math.sin(q), math.cos(q), math.sin(q)) == 4.0
    assert numpy_closure(q, q, branch)[0] == SINGULAR
    assert numba_closure(q, q, branch)[0] == SINGULAR
    m = kin.singularity_measure(q, q, P, branch=branch)
    assert m.parallel == 0.0


@pytest.mark.parametrize("delta, status", [
    (+2 * kin.REACH_TOL, UNREACHABLE),
    (+0.5 * kin.REACH_TOL, SINGULAR),
    (-0.5 * kin.REACH_TOL, SINGULAR),
    (-2 * kin.REACH_TOL, OK),
])
def test_the_edge_band_is_singular_on_both_sides_of_2L(delta, status):
    q1 = 0.3
    q2 = q2_at_distance(q1, 2.0 * (1.0 + delta), 1)
    for branch in kin.BRANCHES:
        assert numpy_closure(q1, q2, branch)[0] == status
        assert numba_closure(q1, q2, branch)[0] == status
    if status == OK:  # just inside: assembles, with a parallel measure of about 2 sqrt(2 REACH_TOL)
        m = kin.singularity_measure(q1, q2, P)
        assert m.parallel == pytest.approx(2 * math.sqrt(-2 * delta), rel=1e-3)


def test_nan_is_unreachable_for_the_kernel():
    assert numba_closure(math.nan, 0.0, 1)[0] == UNREACHABLE
