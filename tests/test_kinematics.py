"""Tests of the five-bar kinematics (Sec. 3.1 of the paper).

The base joints are at (0, 0) and (2L, 0); link 1 (angle q1) and link 4 (angle
q2) are actuated, links 2 and 3 meet at the tip (xb, yb). At the paper's
equilibrium q = (0, pi/2) the four links form a square with the tip at (L, L).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, reject, settings
from hypothesis import strategies as st

from sipfbm.model import kinematics as kin
from sipfbm.core.errors import KinematicsError, ParameterError, SingularityError, UnreachableError
from sipfbm.core.params import Parameters
from sipfbm.core.state import PHI, Q1, Q2, THETA

P = Parameters()
L = P.L
PI = math.pi
EQ = (0.0, PI / 2)  # the paper's equilibrium (q1, q2)


# ----------------------------------------------------------------- helpers
def wrap(a):
    """Angle difference wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)


def tip_of_leg1(q1, beta1):
    """Tip reached by links 1 and 2 from the left base joint, eqs. (16)-(17)."""
    return L * np.cos(q1) + L * np.cos(q1 + beta1), L * np.sin(q1) + L * np.sin(q1 + beta1)


def tip_of_leg2(q2, beta2):
    """Tip reached by links 4 and 3 from the right base joint, eqs. (18)-(19)."""
    return (
        2 * L + L * np.cos(q2) + L * np.cos(q2 + beta2),
        L * np.sin(q2) + L * np.sin(q2 + beta2),
    )


def link_angles(q1, q2, xb, yb):
    """Absolute angles psi1, psi2 of links 2 and 3, computed from the geometry."""
    psi1 = math.atan2(yb - L * math.sin(q1), xb - L * math.cos(q1))
    psi2 = math.atan2(yb - L * math.sin(q2), xb - 2 * L - L * math.cos(q2))
    return psi1, psi2


def sign(x):
    return 1 if x > 0 else -1


angles = st.floats(min_value=-PI, max_value=PI, allow_nan=False, allow_infinity=False)
branches = st.sampled_from(kin.BRANCHES)
modes = st.sampled_from(kin.MODES)


@st.composite
def regular_configurations(draw, min_measure=1e-3):
    """(q1, q2, branch) that assemble and are at least min_measure from any singularity."""
    q1, q2, branch = draw(angles), draw(angles), draw(branches)
    try:
        m = kin.singularity_measure(q1, q2, branch=branch)
    except (UnreachableError, SingularityError):
        reject()
    if min(m) <= min_measure:
        reject()
    return q1, q2, branch


@st.composite
def regular_tips(draw, min_measure=1e-3):
    """(xb, yb, mode, branch): a reachable tip, a mode and the branch it assembles in."""
    xb = draw(st.floats(min_value=0.0, max_value=2 * L))
    yb = draw(st.floats(min_value=-1.8 * L, max_value=1.8 * L))
    mode = draw(modes)
    if not kin.is_reachable(xb, yb):
        reject()
    try:
        q1, q2 = kin.inverse(xb, yb, mode=mode)
    except SingularityError:
        reject()
    psi1, psi2 = link_angles(q1, q2, xb, yb)
    serial = min(abs(math.sin(psi1 - q1)), abs(math.sin(psi2 - q2)))
    parallel = abs(math.sin(psi2 - psi1))
    if min(serial, parallel) <= min_measure:
        reject()
    return xb, yb, mode, sign(math.sin(psi2 - psi1))


# Regular configurations are drawn by rejection (about half of the (q1, q2) torus
# does not assemble, more is near a singularity), so filtering is expected.
fast = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


# -------------------------------------------------------- the equilibrium
def test_equilibrium_tip_is_the_corner_of_the_square():
    xb, yb = kin.direct(*EQ)
    assert type(xb) is float and type(yb) is float
    assert xb == pytest.approx(L, abs=1e-15)
    assert yb == pytest.approx(L, abs=1e-15)


def test_equilibrium_inverse_in_the_papers_working_mode():
    q1, q2 = kin.inverse(L, L)
    assert type(q1) is float
    assert q1 == pytest.approx(0.0, abs=1e-15)
    assert q2 == pytest.approx(PI / 2, abs=1e-15)


def test_equilibrium_passive_joints_are_right_angles():
    beta1, beta2 = kin.passive_angles(*EQ)
    assert beta1 == pytest.approx(PI / 2, abs=1e-15)
    assert beta2 == pytest.approx(PI / 2, abs=1e-15)


def test_equilibrium_is_as_far_as_possible_from_both_singularities():
    m = kin.singularity_measure(*EQ)
    assert m.serial == pytest.approx(1.0, abs=1e-15)
    assert m.parallel == pytest.approx(1.0, abs=1e-15)


def test_other_branch_at_equilibrium_puts_the_tip_on_the_right_base_joint():
    # The second intersection of the circles about C1 = (L, 0) and C2 = (2L, L):
    # leg 1 stretched along the x axis, leg 2 folded back onto its base joint.
    xb, yb = kin.direct(*EQ, branch=-1)
    assert (xb, yb) == pytest.approx((2 * L, 0.0), abs=1e-15)
    beta1, beta2 = kin.passive_angles(*EQ, branch=-1)
    assert beta1 == pytest.approx(0.0, abs=1e-12)
    assert abs(beta2) == pytest.approx(PI, abs=1e-12)
    assert kin.singularity_measure(*EQ, branch=-1).serial == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "mode, q_expected",
    [("++", (0.0, PI / 2)), ("--", (PI / 2, PI)), ("+-", (0.0, PI)), ("-+", (PI / 2, PI / 2))],
)
def test_the_four_working_modes_at_the_square_corner(mode, q_expected):
    q = kin.inverse(L, L, mode=mode)
    assert np.allclose(wrap(np.subtract(q, q_expected)), 0.0, atol=1e-15)


def test_square_corner_in_mode_minus_plus_is_the_collinear_singularity():
    # mode "-+" at (L, L): elbows at (0, L) and (2L, L), links 2 and 3 in line.
    q1, q2 = kin.inverse(L, L, mode="-+")
    assert kin.singularity_measure(q1, q2).parallel == 0.0
    with pytest.raises(SingularityError):
        kin.direct(q1, q2)


def test_square_corner_in_mode_plus_minus_makes_the_elbows_coincide():
    q1, q2 = kin.inverse(L, L, mode="+-")
    C1, C2 = kin.elbows(q1, q2)
    assert np.allclose(C1, C2, atol=1e-15)
    with pytest.raises(SingularityError, match="coincide"):
        kin.direct(q1, q2)


def test_square_corner_in_mode_minus_minus_needs_branch_plus():
    q1, q2 = kin.inverse(L, L, mode="--")
    assert kin.direct(q1, q2, branch=1) == pytest.approx((L, L), abs=1e-15)


# --------------------------------------------------------------- round trips
@fast
@given(regular_tips())
def test_direct_after_inverse_returns_the_tip(tip):
    xb, yb, mode, branch = tip
    q1, q2 = kin.inverse(xb, yb, mode=mode)
    assert kin.direct(q1, q2, branch=branch) == pytest.approx((xb, yb), abs=1e-12)


@fast
@given(regular_configurations())
def test_inverse_after_direct_returns_the_joint_angles(config):
    q1, q2, branch = config
    xb, yb = kin.direct(q1, q2, branch=branch)
    beta1, beta2 = kin.passive_angles(q1, q2, branch=branch)
    mode = ("+" if beta1 > 0 else "-") + ("+" if beta2 > 0 else "-")
    q1_back, q2_back = kin.inverse(xb, yb, mode=mode)
    assert abs(wrap(q1_back - q1)) < 1e-10
    assert abs(wrap(q2_back - q2)) < 1e-10


@fast
@given(regular_configurations())
def test_both_legs_reach_the_same_tip(config):
    q1, q2, branch = config
    beta1, beta2 = kin.passive_angles(q1, q2, branch=branch)
    tip = kin.direct(q1, q2, branch=branch)
    assert tip_of_leg1(q1, beta1) == pytest.approx(tip, abs=1e-14)
    assert tip_of_leg2(q2, beta2) == pytest.approx(tip, abs=1e-14)
    assert -PI < beta1 <= PI and -PI < beta2 <= PI


@fast
@given(regular_configurations())
def test_branch_is_the_sign_of_sin_psi2_minus_psi1(config):
    q1, q2, branch = config
    beta1, beta2 = kin.passive_angles(q1, q2, branch=branch)
    assert sign(math.sin((q2 + beta2) - (q1 + beta1))) == branch


@fast
@given(regular_configurations())
def test_direct_kinematics_matches_papers_eq15_with_corrected_radicand(config):
    # Eq. (15), branch +1, with the radicand (a - 1)/(3 - a); as extracted the
    # paper prints (a - 1)/(a - 3), which is <= 0 wherever the loop closes.
    q1, q2, _ = config
    c1, c2, s1, s2 = math.cos(q1), math.cos(q2), math.sin(q1), math.sin(q2)
    a = math.cos(q1 - q2) + 2 * c1 - 2 * c2
    assert (a - 1) / (a - 3) <= 0.0
    # The closed form is ill-conditioned as the elbows approach each other (3 - a -> 0:
    # d(root)/da ~ (3 - a)^(-3/2)); compare it where it is well-conditioned.
    assume(3 - a > 1e-2)
    root = math.sqrt((a - 1) / (3 - a))
    xb = L / 2 * (2 + c1 + c2) + L / 2 * (s1 - s2) * root
    yb = L / 2 * (s1 + s2) + L / 2 * (2 + c2 - c1) * root
    assert kin.direct(q1, q2, branch=1) == pytest.approx((xb, yb), abs=1e-13)


@fast
@given(regular_tips())
def test_branch_of_finds_the_assembly_that_inverse_kinematics_chose(tip):
    xb, yb, mode, branch = tip
    q1, q2 = kin.inverse(xb, yb, mode=mode)
    assert kin.branch_of(q1, q2, xb, yb) == branch


def test_branch_of_at_the_equilibrium_and_its_errors():
    assert kin.branch_of(*EQ, L, L) == 1
    assert kin.branch_of(*EQ, 2 * L, 0.0) == -1
    assert np.array_equal(kin.branch_of(0.0, PI / 2, [L, 2 * L], [L, 0.0]), [1, -1])
    with pytest.raises(KinematicsError, match="does not close the loop"):
        kin.branch_of(*EQ, L, 1.01 * L)
    with pytest.raises(SingularityError):
        kin.branch_of(PI / 2, PI / 2, L, L)  # links 2, 3 collinear


def test_a_tip_on_the_edge_of_the_workspace_is_clamped_to_a_stretched_leg():
    # Just beyond 2L from the left base joint, along 45 degrees: within
    # REACH_TOL the tip is clamped onto the circle and leg 1 is stretched.
    c = math.sqrt(2) * L
    q1, q2 = kin.inverse(c * (1 + 1e-13), c * (1 + 1e-13))
    assert q1 == pytest.approx(PI / 4, abs=1e-15)
    assert kin.is_reachable(c * (1 + 1e-13), c * (1 + 1e-13))
    assert not kin.is_reachable(c * (1 + 1e-9), c * (1 + 1e-9))
    with pytest.raises(UnreachableError):
        kin.inverse(c * (1 + 1e-9), c * (1 + 1e-9))


# ----------------------------------------------------- differential kinematics
def test_base_jacobian_at_equilibrium_in_closed_form():
    # Turning link 1 lifts C1; link 2 is vertical, link 3 horizontal from the
    # fixed C2, so the tip rises at L q1d. Turning link 4 pushes the tip to -x.
    Jb = kin.base_jacobian(*EQ)
    assert np.allclose(Jb, L * np.array([[0.0, -1.0], [1.0, 0.0]]), atol=1e-15)


def test_passive_jacobian_at_equilibrium_in_closed_form():
    # q1d alone: link 2 translates (beta1d = -q1d) and link 3 turns clockwise
    # about C2 (beta2d = -q1d); q2d alone by symmetry.
    Jbeta = kin.passive_jacobian(*EQ)
    assert np.allclose(Jbeta, [[-1.0, 1.0], [-1.0, -1.0]], atol=1e-15)


def central_difference(f, q1, q2, h=1e-6):
    """Columns d f / d q1, d f / d q2 of a function returning two values."""
    cols = []
    for dq1, dq2 in ((h, 0.0), (0.0, h)):
        plus = np.array(f(q1 + dq1, q2 + dq2))
        minus = np.array(f(q1 - dq1, q2 - dq2))
        cols.append(wrap(plus - minus) / (2 * h))
    return np.column_stack(cols)


@fast
@given(regular_configurations(min_measure=0.1))
def test_base_jacobian_is_the_derivative_of_direct_kinematics(config):
    q1, q2, branch = config
    Jb = kin.base_jacobian(q1, q2, branch=branch)
    fd = central_difference(lambda a, b: kin.direct(a, b, branch=branch), q1, q2)
    np.testing.assert_allclose(Jb, fd, rtol=1e-7, atol=1e-7 * np.abs(Jb).max())


@fast
@given(regular_configurations(min_measure=0.1))
def test_passive_jacobian_is_the_derivative_of_the_passive_angles(config):
    q1, q2, branch = config
    Jbeta = kin.passive_jacobian(q1, q2, branch=branch)
    fd = central_difference(lambda a, b: kin.passive_angles(a, b, branch=branch), q1, q2)
    np.testing.assert_allclose(Jbeta, fd, rtol=1e-7, atol=1e-7 * np.abs(Jbeta).max())


@fast
@given(regular_configurations())
def test_passive_rates_keep_the_loop_closed(config):
    # gamma(q, beta) = tip of leg 1 - tip of leg 2 = 0; along any motion
    # d gamma/dq qd + d gamma/dbeta beta_d = 0 with beta_d = J_beta qd.
    q1, q2, branch = config
    b1, b2 = kin.passive_angles(q1, q2, branch=branch)
    psi1, psi2 = q1 + b1, q2 + b2
    dgamma_dq = L * np.array(
        [[-math.sin(q1) - math.sin(psi1), math.sin(q2) + math.sin(psi2)],
         [math.cos(q1) + math.cos(psi1), -math.cos(q2) - math.cos(psi2)]]
    )
    dgamma_dbeta = L * np.array(
        [[-math.sin(psi1), math.sin(psi2)], [math.cos(psi1), -math.cos(psi2)]]
    )
    Jbeta = kin.passive_jacobian(q1, q2, branch=branch)
    residual = dgamma_dq + dgamma_dbeta @ Jbeta
    assert np.abs(residual).max() < 1e-12 * max(1.0, np.abs(Jbeta).max())


@fast
@given(regular_configurations())
def test_base_jacobian_is_the_velocity_of_the_left_leg(config):
    # vb = d/dt tip_of_leg1(q1, beta1) with beta1d from J_beta (eq. (23)-(24)).
    q1, q2, branch = config
    b1, b2 = kin.passive_angles(q1, q2, branch=branch)
    psi1 = q1 + b1
    Jbeta = kin.passive_jacobian(q1, q2, branch=branch)
    via_leg1 = L * np.array(
        [[-math.sin(q1) - math.sin(psi1) * (1 + Jbeta[0, 0]), -math.sin(psi1) * Jbeta[0, 1]],
         [math.cos(q1) + math.cos(psi1) * (1 + Jbeta[0, 0]), math.cos(psi1) * Jbeta[0, 1]]]
    )
    Jb = kin.base_jacobian(q1, q2, branch=branch)
    assert np.abs(Jb - via_leg1).max() < 1e-12 * max(L, np.abs(Jb).max())


@fast
@given(regular_configurations())
def test_base_jacobian_satisfies_the_projected_rate_equations(config):
    # Eq. (25): [cos psi_i, sin psi_i] . vb = L sin(beta_i) qd_i.
    q1, q2, branch = config
    b1, b2 = kin.passive_angles(q1, q2, branch=branch)
    A = np.array([[math.cos(q1 + b1), math.sin(q1 + b1)], [math.cos(q2 + b2), math.sin(q2 + b2)]])
    Jb = kin.base_jacobian(q1, q2, branch=branch)
    assert np.allclose(A @ Jb, L * np.diag([math.sin(b1), math.sin(b2)]), atol=1e-14)


def test_full_jacobian_structure():
    q1 = np.array([0.0, 0.2, -0.1])
    q2 = np.array([PI / 2, 1.4, 1.9])
    J = kin.jacobian(q1, q2)
    Jb = kin.base_jacobian(q1, q2)
    assert J.shape == (3, 4, 4)
    assert np.array_equal(J[:, :2][..., [Q1, Q2]], Jb)
    # The pendulum angles pass through unscaled (the paper's overall L is a typo).
    assert np.array_equal(J[:, 2:, [PHI, THETA]], np.broadcast_to(np.eye(2), (3, 2, 2)))
    assert np.all(J[:, :2][..., [PHI, THETA]] == 0.0)
    assert np.all(J[:, 2:][..., [Q1, Q2]] == 0.0)
    assert kin.X_NAMES == ("xb", "yb", "phi", "theta")


def test_jacobians_at_given_angles_equal_the_joint_angle_versions():
    q1 = np.array([0.0, 0.3, -0.2])
    q2 = np.array([PI / 2, 1.2, 2.0])
    b1, b2 = kin.passive_angles(q1, q2)
    assert np.array_equal(kin.base_jacobian_at(q1, b1, q2, b2), kin.base_jacobian(q1, q2))
    assert np.array_equal(kin.passive_jacobian_at(q1, b1, q2, b2), kin.passive_jacobian(q1, q2))


# ------------------------------------------------------- singularity measure
@fast
@given(regular_configurations(min_measure=0.0))
def test_singularity_measure_is_the_sines_of_the_joint_angles(config):
    q1, q2, branch = config
    b1, b2 = kin.passive_angles(q1, q2, branch=branch)
    m = kin.singularity_measure(q1, q2, branch=branch)
    assert 0.0 <= m.serial <= 1.0 and 0.0 <= m.parallel <= 1.0
    assert m.serial == pytest.approx(min(abs(math.sin(b1)), abs(math.sin(b2))), abs=1e-12)
    assert m.parallel == pytest.approx(abs(math.sin((q2 + b2) - (q1 + b1))), abs=1e-12)
    # Both assembly branches are equally far from the parallel singularity.
    assert kin.singularity_measure(q1, q2, branch=-branch).parallel == pytest.approx(m.parallel)


def test_stretched_leg_is_a_serial_singularity_with_a_rank_deficient_jacobian():
    # Tip 2L from the left base joint at 45 degrees: links 1 and 2 in line.
    xb = yb = math.sqrt(2) * L
    q1, q2 = kin.inverse(xb, yb)
    psi1, psi2 = link_angles(q1, q2, xb, yb)
    branch = sign(math.sin(psi2 - psi1))
    assert kin.direct(q1, q2, branch=branch) == pytest.approx((xb, yb), abs=1e-12)
    m = kin.singularity_measure(q1, q2, branch=branch)
    assert m.serial == pytest.approx(0.0, abs=1e-7)
    assert m.parallel > 0.1
    Jb = kin.base_jacobian(q1, q2, branch=branch)
    assert abs(np.linalg.det(Jb)) < 1e-7 * L**2
    # The tip cannot move along the stretched leg: J_b^T u = 0 for u along it.
    u = np.array([math.cos(PI / 4), math.sin(PI / 4)])
    assert np.abs(u @ Jb).max() < 1e-7 * L


def test_collinear_links_are_a_parallel_singularity():
    m = kin.singularity_measure(PI / 2, PI / 2)
    assert m.parallel == 0.0
    assert m.serial == pytest.approx(1.0)


# -------------------------------------------------------------------- errors
def test_unreachable_joint_angles():
    with pytest.raises(UnreachableError) as info:
        kin.direct(PI, 0.0)  # elbows 4L apart
    assert isinstance(info.value, ValueError)
    assert repr(PI) in str(info.value)
    with pytest.raises(UnreachableError):
        kin.passive_angles(PI, 0.0)
    with pytest.raises(UnreachableError):
        kin.singularity_measure(PI, 0.0)
    with pytest.raises(UnreachableError):
        kin.base_jacobian(PI, 0.0)


def test_unreachable_tip():
    with pytest.raises(UnreachableError) as info:
        kin.inverse(1.0, 0.0)
    assert isinstance(info.value, ValueError)
    assert "1.0" in str(info.value) and "leg 1" in str(info.value)
    with pytest.raises(UnreachableError, match="leg 2"):
        kin.inverse(-0.05, 0.0)  # within reach of leg 1 only
    assert not kin.is_reachable(1.0, 0.0)
    assert kin.is_reachable(L, L) is True


def test_elbows_2L_apart_is_singular():
    # q1 = q2 = pi/2: C1 = (0, L), C2 = (2L, L); links 2, 3 collinear.
    with pytest.raises(SingularityError, match="collinear") as info:
        kin.direct(PI / 2, PI / 2)
    assert repr(PI / 2) in str(info.value)
    for f in (kin.passive_angles, kin.base_jacobian, kin.passive_jacobian, kin.jacobian):
        with pytest.raises(SingularityError):
            f(PI / 2, PI / 2)


def test_jacobians_at_collinear_links_refuse_with_the_measure():
    # tip (L, L) with elbows (0, L) and (2L, L): psi1 = 0, psi2 = pi.
    args = (PI / 2, -PI / 2, PI / 2, PI / 2)
    for f in (kin.base_jacobian_at, kin.passive_jacobian_at):
        with pytest.raises(SingularityError, match="parallel") as info:
            f(*args)
        msg = str(info.value)
        assert repr(PI / 2) in msg and "SINGULARITY_TOL" in msg


def test_tip_on_a_base_joint_is_singular_for_inverse_kinematics():
    with pytest.raises(SingularityError, match="leg 1"):
        kin.inverse(0.0, 0.0)
    with pytest.raises(SingularityError, match="leg 2"):
        kin.inverse(2 * L, 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    "func, names",
    [
        (kin.direct, ("q1", "q2")),
        (kin.passive_angles, ("q1", "q2")),
        (kin.singularity_measure, ("q1", "q2")),
        (kin.base_jacobian, ("q1", "q2")),
        (kin.passive_jacobian, ("q1", "q2")),
        (kin.jacobian, ("q1", "q2")),
        (kin.elbows, ("q1", "q2")),
        (kin.inverse, ("xb", "yb")),
        (kin.is_reachable, ("xb", "yb")),
    ],
)
def test_non_finite_input_is_refused_by_name(func, names, bad):
    good = (L, L) if names[0] == "xb" else EQ
    for k, name in enumerate(names):
        args = list(good)
        args[k] = bad
        with pytest.raises(KinematicsError, match=f"'{name}'"):
            func(*args)


def test_non_finite_full_angles_are_refused_by_name():
    with pytest.raises(KinematicsError, match="'beta2'"):
        kin.base_jacobian_at(0.0, PI / 2, PI / 2, math.nan)
    with pytest.raises(KinematicsError, match="'beta1'"):
        kin.passive_jacobian_at(0.0, [PI / 2, math.nan], PI / 2, PI / 2)


@pytest.mark.parametrize("branch", [0, 2, -2, 0.5, True, "1", None])
def test_bad_branch(branch):
    with pytest.raises(KinematicsError, match="branch") as info:
        kin.direct(*EQ, branch=branch)
    assert repr(branch) in str(info.value)


@pytest.mark.parametrize("mode", ["+", "+++", "+0", "pp", "", None, 1])
def test_bad_mode(mode):
    with pytest.raises(KinematicsError, match="mode") as info:
        kin.inverse(L, L, mode=mode)
    assert repr(mode) in str(info.value)


def test_non_numeric_and_non_broadcasting_input():
    with pytest.raises(KinematicsError, match="'q1'"):
        kin.direct("zero", 1.0)
    with pytest.raises(KinematicsError, match="'q2'"):
        kin.direct(0.0, 1j)
    with pytest.raises(KinematicsError, match="broadcast"):
        kin.direct(np.zeros(3), np.zeros(2))
    with pytest.raises(ParameterError, match="params"):
        kin.direct(*EQ, params={"L": 0.127})


def test_one_bad_element_in_a_vector_is_named_by_index():
    q1 = np.array([0.0, 0.1, PI, 0.0])
    q2 = np.full(4, PI / 2)
    with pytest.raises(UnreachableError, match=r"index \(2,\)") as info:
        kin.direct(q1, q2)
    assert repr(PI) in str(info.value)
    xb = np.array([[L, L], [L, 1.0]])
    with pytest.raises(UnreachableError, match=r"index \(1, 1\)"):
        kin.inverse(xb, L)
    with pytest.raises(KinematicsError, match=r"index \(1,\).*'q2'"):
        kin.direct(0.0, [PI / 2, math.nan])
    with pytest.raises(SingularityError, match=r"index \(1,\)"):
        kin.base_jacobian_at([0.0, PI / 2], [PI / 2, -PI / 2], PI / 2, PI / 2)


# ------------------------------------------------------------- vectorisation
def _grid():
    q1 = np.linspace(-0.4, 0.4, 5)
    q2 = np.linspace(PI / 2 - 0.4, PI / 2 + 0.4, 3)
    return np.meshgrid(q1, q2, indexing="ij")  # shapes (5, 3)


@pytest.mark.parametrize("shape", ["1d", "2d"])
def test_arrays_give_the_same_as_scalar_calls(shape):
    Q1g, Q2g = _grid()
    if shape == "1d":
        Q1g, Q2g = Q1g.ravel(), Q2g.ravel()
    xb, yb = kin.direct(Q1g, Q2g)
    b1, b2 = kin.passive_angles(Q1g, Q2g)
    m = kin.singularity_measure(Q1g, Q2g)
    Jb = kin.base_jacobian(Q1g, Q2g)
    Jbeta = kin.passive_jacobian(Q1g, Q2g)
    J = kin.jacobian(Q1g, Q2g)
    C1, C2 = kin.elbows(Q1g, Q2g)
    q1_back, q2_back = kin.inverse(xb, yb)
    assert xb.shape == Q1g.shape and J.shape == Q1g.shape + (4, 4)
    assert Jb.shape == Jbeta.shape == Q1g.shape + (2, 2) and C1.shape == Q1g.shape + (2,)
    for idx in np.ndindex(Q1g.shape):
        a, b = float(Q1g[idx]), float(Q2g[idx])
        assert (xb[idx], yb[idx]) == kin.direct(a, b)
        assert (b1[idx], b2[idx]) == kin.passive_angles(a, b)
        assert (m.serial[idx], m.parallel[idx]) == tuple(kin.singularity_measure(a, b))
        assert np.array_equal(Jb[idx], kin.base_jacobian(a, b))
        assert np.array_equal(Jbeta[idx], kin.passive_jacobian(a, b))
        assert np.array_equal(J[idx], kin.jacobian(a, b))
        assert (q1_back[idx], q2_back[idx]) == kin.inverse(xb[idx], yb[idx])
        assert np.array_equal(C1[idx], kin.elbows(a, b)[0])
    assert np.allclose(q1_back, Q1g, atol=1e-12) and np.allclose(q2_back, Q2g, atol=1e-12)


def test_scalar_and_array_broadcasting():
    q2 = np.linspace(1.3, 1.8, 4)
    xb, yb = kin.direct(0.0, q2)
    assert xb.shape == (4,)
    assert isinstance(kin.is_reachable(xb, yb), np.ndarray)
    assert kin.is_reachable(xb, yb).all()
    m = kin.singularity_measure(0.0, 1.0)
    assert type(m.serial) is float and type(m.parallel) is float
    assert kin.base_jacobian(*EQ).shape == (2, 2) and kin.jacobian(*EQ).shape == (4, 4)


def test_elbows_are_the_ends_of_the_actuated_links():
    C1, C2 = kin.elbows(*EQ)
    assert np.allclose(C1, [L, 0.0], atol=1e-15)
    assert np.allclose(C2, [2 * L, L], atol=1e-15)
    other = Parameters(L=0.2)
    C1, C2 = kin.elbows(PI, 0.0, other)
    assert np.allclose(C1, [-0.2, 0.0]) and np.allclose(C2, [0.6, 0.0])
    assert kin.direct(*EQ, params=other) == pytest.approx((0.2, 0.2), abs=1e-15)
