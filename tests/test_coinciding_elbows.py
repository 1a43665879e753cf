"""Direct kinematics refuses the whole neighbourhood of coinciding elbows (issue 9, last paragraph).

`sipfbm kinematics direct 0 3.14159265` put the elbows 3.6e-9 L apart, where the tip may be
anywhere on a circle of radius L, and answered (0, 0). The rule is now: elbows closer than
COINCIDE_TOL * L are a SingularityError, in NumPy and in the compiled kernel alike (the shared
W_COINCIDE), because there the tip's condition with respect to the elbows, L / |C2 - C1|,
exceeds 1 / COINCIDE_TOL.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sipfbm import PAPER_EQUILIBRIUM, SIPFBM, Parameters, SingularityError
from sipfbm.model import kinematics as kin

K = pytest.importorskip("sipfbm.engine.kernels", reason="the compiled kernels need numba")

P = Parameters()
L = P.L
TOL = kin.COINCIDE_TOL


def q2_at_distance(q1: float, D: float, side: int) -> float:
    """q2 that puts the elbows D * L apart given q1 (one of two solutions)."""
    ux, uy = 2.0 - math.cos(q1), -math.sin(q1)
    r = math.hypot(ux, uy)
    c = (D * D - r * r - 1.0) / (2.0 * r)
    return math.atan2(uy, ux) + side * math.acos(max(-1.0, min(1.0, c)))


def distance(q1: float, q2: float) -> float:
    return math.sqrt(kin.elbow_distance_sq(math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)))


def test_the_issue_s_command_is_refused_in_one_line_with_rc_2():
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "kinematics", "direct", "0", "3.14159265"],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stdout
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("sipfbm: ")
    assert "coincide" in proc.stderr and "COINCIDE_TOL" in proc.stderr


def test_the_issue_s_pose_is_refused_by_every_function_of_the_rule():
    q1, q2 = 0.0, 3.14159265
    assert distance(q1, q2) < TOL  # 3.6e-9 L
    for f in (kin.direct, kin.passive_angles, kin.singularity_measure, kin.base_jacobian, kin.jacobian):
        with pytest.raises(SingularityError, match="coincide"):
            f(q1, q2, P)
    z = PAPER_EQUILIBRIUM.copy()
    z[0], z[3] = q1, q2
    with pytest.raises(SingularityError):
        SIPFBM(P).forward_dynamics(z, np.zeros(2))
    assert K.passive_angles(q1, q2, L, 1, np.empty(2)) == K.STATUS_SINGULAR


# The elbows can only meet at C1 = C2 = (L, 0): q1 = 0 and q2 = pi (mod 2 pi). Offsets of either
# angle of any sign and of magnitudes around COINCIDE_TOL cover both sides of the band's edge.
offsets = st.tuples(st.floats(-10.0, -3.0).map(lambda e: 10.0**e), st.sampled_from((1.0, -1.0), )).map(
    lambda t: t[0] * t[1])


@settings(max_examples=800, deadline=None)
@given(turns=st.integers(-2, 2), a=st.one_of(st.just(0.0), offsets), b=st.one_of(st.just(0.0), offsets),
       branch=st.sampled_from(kin.BRANCHES))
def test_numpy_and_numba_agree_across_the_coinciding_band(turns, a, b, branch):
    q1, q2 = 2 * math.pi * turns + a, math.pi + b
    w = kin.elbow_distance_sq(math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2))
    try:
        kin.passive_angles(q1, q2, P, branch=branch)
        s_np = K.STATUS_OK
    except SingularityError:
        s_np = K.STATUS_SINGULAR
    s_nb = K.passive_angles(q1, q2, L, branch, np.empty(2))
    assert s_np == s_nb
    assert s_np == (K.STATUS_SINGULAR if w < kin.W_COINCIDE else K.STATUS_OK)


@pytest.mark.parametrize("branch", kin.BRANCHES)
@pytest.mark.parametrize("turns", [0, 1, -1])
def test_the_band_s_edge_and_why_it_is_there(turns, branch):
    # Just outside the band the tip answers, just inside it is refused. Just outside, a change of
    # q1 by twice the elbows' distance (in units of L, rad) flips the tip across its circle: the
    # answer is only as good as the angles are within |C2 - C1| / L rad.
    q1 = 2 * math.pi * turns
    out = q2_at_distance(q1, 1.01 * TOL, 1)
    inside = q2_at_distance(q1, 0.99 * TOL, 1)
    assert distance(q1, inside) < TOL < distance(q1, out)
    tip = np.array(kin.direct(q1, out, P, branch=branch))
    with pytest.raises(SingularityError, match="coincide"):
        kin.direct(q1, inside, P, branch=branch)
    moved = np.array(kin.direct(q1 + 2.02 * TOL, out, P, branch=branch))
    assert np.linalg.norm(moved - tip) > L
    # The condition L / |C2 - C1| is the inverse of the parallel measure there.
    m = kin.singularity_measure(q1, out, P, branch=branch)
    assert m.parallel == pytest.approx(1.01 * TOL, rel=1e-3)


def test_the_paper_s_square_and_ordinary_poses_still_answer():
    assert kin.direct(0.0, math.pi / 2, P) == pytest.approx((L, L))
    kin.direct(0.0, 3.1415, P)  # elbows 9e-5 L apart: condition about 1e4, answered
