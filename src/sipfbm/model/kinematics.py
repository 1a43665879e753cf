r"""Kinematics of the planar five-bar mechanism (Sec. 3.1 of the paper).

Geometry
--------
All four moving links have length ``L = params.L``. The left base joint is at
``(0, 0)``, the right one at ``(2 L, 0)``.

* Link 1 (actuated, absolute angle ``q1``) runs from ``(0, 0)`` to the elbow
  ``C1 = (L cos q1, L sin q1)``.
* Link 4 (actuated, absolute angle ``q2``) runs from ``(2 L, 0)`` to the elbow
  ``C2 = (2 L + L cos q2, L sin q2)``.
* Link 2 runs from ``C1`` to the tip ``(xb, yb)`` (the pendulum base) at the
  absolute angle ``psi1 = q1 + beta1``; link 3 runs from ``C2`` to the tip at
  ``psi2 = q2 + beta2``. ``beta1`` and ``beta2`` are the passive (relative)
  joint angles.

The loop closes when, eqs. (16)-(19),

.. math::

    x_b = L\cos q_1 + L\cos\psi_1 = 2L + L\cos q_2 + L\cos\psi_2, \qquad
    y_b = L\sin q_1 + L\sin\psi_1 = L\sin q_2 + L\sin\psi_2 .

The paper's equilibrium ``q1 = 0, q2 = pi/2`` puts the tip at ``(L, L)`` with
``beta1 = beta2 = pi/2`` (the four links form a square).

Assembly branches and working modes
-----------------------------------
Direct kinematics has two solutions (the two intersections of the circles of
radius ``L`` about ``C1`` and ``C2``). ``branch`` is the sign of
``sin(psi2 - psi1)`` of the solution; ``branch = +1`` (default) is the tip to
the left of the directed segment ``C1 -> C2`` and gives ``(L, L)`` at the
paper's equilibrium (``branch = -1`` there puts the tip on the right base
joint ``(2 L, 0)``).

Inverse kinematics has four solutions; ``mode = "s1s2"`` gives the signs of
``beta1`` and ``beta2``:
``q_i = a_i - s_i d_i``, ``beta_i = 2 s_i d_i`` with
``a_1 = atan2(yb, xb)``, ``a_2 = atan2(yb, xb - 2 L)``,
``d_i = acos(r_i / (2 L))``, ``r_1 = |(xb, yb)|``, ``r_2 = |(xb - 2 L, yb)|``.
The paper works in mode ``"++"``.

The closure rule (one rule, two implementations)
------------------------------------------------
Whether the elbows assemble is decided on ``w = |C2 - C1|^2 / L^2``, computed
by :func:`elbow_distance_sq` (the same function, compiled, in the numba kernel
``sipfbm.engine.kernels.passive_angles`` that the dynamics use):

* ``w > W_UNREACHABLE``: :class:`UnreachableError`, the elbows are more than
  ``2 L (1 + REACH_TOL)`` apart;
* ``W_MERGED <= w <= W_UNREACHABLE``: :class:`SingularityError`, links 2 and 3
  stretched collinear, the branches merge;
* ``w < W_COINCIDE``: :class:`SingularityError`, the elbows (nearly)
  coincide, ``|C2 - C1| < COINCIDE_TOL * L`` (below);
* otherwise the mechanism assembles, on either branch.

Where the elbows nearly coincide the tip is ill-conditioned: with them exactly
together (only at ``q1 = 0``, ``q2 = pi``, both elbows at ``(L, 0)``) it may
be anywhere on the circle of radius ``L`` about them, and near that, the tip,
normal to ``C2 - C1`` at the half-chord ``~L``, turns by ``delta / |C2 - C1|``
for a move ``delta`` of an elbow across ``C2 - C1``. The measure is this
condition of the tip's position with respect to the elbows, ``L / |C2 - C1|``
(the inverse of the parallel measure ``|sin(psi2 - psi1)|``, about
``|C2 - C1| / L`` for close elbows: links 2 and 3 fold onto each other). With
respect to ``(q1, q2)`` the first-order sensitivity can be smaller (at
``q1 = 0`` both elbows move along ``C2 - C1``), but a change of the angles of
the order of ``|C2 - C1| / L`` rad can flip the tip across its circle. The rule
refuses a condition above ``1 / COINCIDE_TOL = 1e6``, i.e. elbows closer than
``COINCIDE_TOL * L`` (0.13 um on the paper's rig): there a joint angle rounded
to 9 digits (``q2 = 3.14159265`` for pi, with ``q1 = 0`` the elbows are
``3.6e-9 L`` apart) leaves the tip anywhere on its circle.

At ``|C2 - C1| = 2 L`` exactly the loop does close, in one configuration only:
links 2 and 3 stretched along ``C1 C2``, the tip at its midpoint. That is the
parallel (type-II) singularity, ``sin(psi2 - psi1) = 0``, where the two
branches merge and ``J_beta`` is infinite, so the right answer there is
"singular", not "unreachable". A computed ``|C2 - C1|`` carries a round-off of
a few ulps, so on which side of ``2 L`` it falls means nothing: the band
``|C2 - C1| / 2L = 1 +- REACH_TOL`` (``REACH_TOL = 1e-12``, some ten thousand
ulps, about ``1e-12`` rad of ``q1`` or ``q2``) is the singular configuration on
both sides, and only beyond it is the pose unreachable. Just inside the band the
mechanism assembles with ``|sin(psi2 - psi1)|`` of ``2 sqrt(2 REACH_TOL)``
(about ``3e-6``) or more. The parallel measure of every configuration that
passes the rule is thus at least about ``COINCIDE_TOL`` (at the
coinciding-elbows edge; about ``3e-6`` at the other), far above
``SINGULARITY_TOL``, so the compiled kernel needs no test of its own on
``sin(psi2 - psi1)``. ``tests/test_closure_rule.py`` checks, over both
branches and the edge bands, that both implementations give the same status
and the same passive angles.

Singularities
-------------
* **Serial** (type I, a leg stretched or folded, ``sin beta_i = 0``): the base
  Jacobian ``d(xb, yb)/d(q1, q2)`` loses rank; the tip cannot move along the
  stretched leg. Measured by ``min(|sin beta1|, |sin beta2|)``.
* **Parallel** (type II, links 2 and 3 collinear, ``sin(psi2 - psi1) = 0``):
  the two assembly branches merge, the passive rates ``J_beta`` and the base
  Jacobian blow up, and the actuators lose control of the tip. Measured by
  ``|sin(psi2 - psi1)|``.

See :func:`singularity_measure`.

Errata to Sec. 3.1 of the paper (checked against the derivation and the tests)
------------------------------------------------------------------------------
* The printed ``beta1 = atan((yb - L sin q1)/(xb - L cos q1))`` is the absolute
  angle ``psi1`` of link 2, not ``beta1``; correctly
  ``beta1 = atan2(yb - L sin q1, xb - L cos q1) - q1`` (and likewise
  ``beta2 = atan2(yb - L sin q2, xb - 2L - L cos q2) - q2``). ``atan`` must be
  the quadrant-aware ``atan2`` here and in the inverse kinematics (with
  ``atan``, ``q2`` at ``(L, L)`` comes out as ``-pi/2`` or ``0``, not ``pi/2``).
* In the inverse kinematics of leg 2 the signs must pair as in leg 1:
  ``q2 = atan2(yb, xb - 2L) -+ acos(r2/(2L))`` goes with
  ``beta2 = +-2 acos(r2/(2L))`` (the text, as extracted, prints ``-+2 acos``
  for ``beta2``, which does not close the loop).
* In eq. (15) the radicand, as extracted, reads ``(a - 1)/(a - 3)`` with
  ``a = cos(q1 - q2) + 2 cos q1 - 2 cos q2``; it is ``<= 0`` wherever the
  mechanism assembles. The correct factor is ``sqrt((a - 1)/(3 - a))``.
* The ``L`` printed in front of the whole of ``J(rho)`` (eq. (15)/(26)) belongs
  only to its ``xb``, ``yb`` rows; the ``phi``, ``theta`` rows are the identity.
"""

from __future__ import annotations

from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from sipfbm.core.errors import KinematicsError, ParameterError, SingularityError, UnreachableError
from sipfbm.core.params import Parameters
from sipfbm.core.state import PHI, Q1, Q2, THETA

__all__ = [
    "BRANCHES",
    "COINCIDE_TOL",
    "MODES",
    "LOOP_TOL",
    "REACH_TOL",
    "SINGULARITY_TOL",
    "SingularityMeasure",
    "W_COINCIDE",
    "W_MERGED",
    "W_UNREACHABLE",
    "X_NAMES",
    "base_jacobian",
    "base_jacobian_at",
    "branch_of",
    "direct",
    "elbow_distance_sq",
    "elbows",
    "inverse",
    "is_reachable",
    "jacobian",
    "passive_angles",
    "passive_jacobian",
    "passive_jacobian_at",
    "singularity_measure",
]

#: Threshold on the dimensionless singularity measures: the Jacobians refuse
#: ``|sin(psi2 - psi1)| < SINGULARITY_TOL``; inverse kinematics refuses a tip closer
#: than ``SINGULARITY_TOL * L`` to a base joint. (Direct kinematics refuses elbows
#: closer than ``COINCIDE_TOL * L``, a wider band.)
SINGULARITY_TOL: Final = 1e-9
#: Direct kinematics (and everything that assembles the five-bar from ``(q1, q2)``:
#: the passive angles, the Jacobians, the dynamics) refuses elbows closer than
#: ``COINCIDE_TOL * L``: there the tip's condition with respect to the elbows,
#: ``L / |C2 - C1|``, exceeds ``1e6`` (see "The closure rule" in the module docstring).
COINCIDE_TOL: Final = 1e-6
#: Relative tolerance on distances compared with the reach ``2 L``: a distance
#: ``<= 2 L (1 + REACH_TOL)`` counts as reachable (and is clamped to ``2 L``);
#: in direct kinematics, an elbow distance within ``2 L REACH_TOL`` of ``2 L``
#: counts as the merged-branch (parallel) singularity.
REACH_TOL: Final = 1e-12
#: The closure rule on ``w = |C2 - C1|^2 / L^2`` (:func:`elbow_distance_sq`), shared with the
#: compiled kernel ``sipfbm.engine.kernels.passive_angles``: ``w > W_UNREACHABLE`` cannot assemble,
#: i.e. ``|C2 - C1| > 2 L (1 + REACH_TOL)``.
W_UNREACHABLE: Final = 4.0 * (1.0 + REACH_TOL) ** 2
#: ``W_MERGED <= w <= W_UNREACHABLE`` is the parallel singularity of links 2 and 3 stretched
#: collinear (``|C2 - C1|`` equals ``2 L`` within ``REACH_TOL``): the branches merge.
W_MERGED: Final = 4.0 * (1.0 - REACH_TOL) ** 2
#: ``w < W_COINCIDE`` is the singularity of coinciding elbows (``|C2 - C1| < COINCIDE_TOL * L``),
#: where the tip is ill-conditioned.
W_COINCIDE: Final = COINCIDE_TOL**2
#: Relative tolerance (times ``L``) on the link lengths when :func:`branch_of`
#: checks that a tip closes the loop with the given joint angles.
LOOP_TOL: Final = 1e-9
#: Admissible values of ``branch``.
BRANCHES: Final = (1, -1)
#: Admissible working modes of the inverse kinematics (signs of beta1, beta2).
MODES: Final = ("++", "+-", "-+", "--")
#: Names of the pose variables x of the differential kinematics, eq. (15).
X_NAMES: Final = ("xb", "yb", "phi", "theta")
# Indices into x (rows of J(rho)); the columns of J(rho) follow q (sipfbm.core.state).
_XB: Final = 0
_YB: Final = 1
_X_PHI: Final = 2
_X_THETA: Final = 3

FloatOrArray = float | npt.NDArray[np.float64]


class SingularityMeasure(NamedTuple):
    """Distances of a five-bar configuration from its two kinds of singularity.

    Both fields are dimensionless, in ``[0, 1]``, floats for scalar input and
    arrays of the broadcast input shape otherwise; 0 means singular.

    Attributes
    ----------
    serial : float or numpy.ndarray
        ``min(|sin beta1|, |sin beta2|)``: 0 when a leg is stretched
        (``beta_i = 0``) or folded (``beta_i = pi``). There the base Jacobian
        ``d(xb, yb)/d(q1, q2)`` loses rank (serial or type-I singularity: the
        tip cannot move along the leg, at the edge of the workspace).
    parallel : float or numpy.ndarray
        ``|sin(psi2 - psi1)|``: 0 when links 2 and 3 are collinear. There the
        two assembly branches merge and ``J_beta`` and the base Jacobian blow
        up (parallel or type-II singularity: the actuators lose control of the
        tip). It equals ``2 rho sqrt(1 - rho^2)`` with
        ``rho = |C2 - C1| / (2 L)``, so it does not depend on the branch and is
        largest (1) for the square of the paper's equilibrium.
    """

    serial: FloatOrArray
    parallel: FloatOrArray


# --------------------------------------------------------------- validation
def _length(params: Parameters, func: str) -> float:
    if not isinstance(params, Parameters):
        raise ParameterError(
            f"{func}: argument 'params' must be a sipfbm.Parameters, got {type(params).__name__}"
        )
    return params.L


def _as_float(name: str, value: npt.ArrayLike, func: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{func}: argument {name!r} is not a numeric array: {exc}") from None
    if arr.dtype.kind not in "iuf":
        raise KinematicsError(
            f"{func}: argument {name!r} must be real numbers, got dtype {arr.dtype} ({value!r})"
        )
    arr = arr.astype(float)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = _first(bad)
        raise KinematicsError(
            f"{func}{_where(idx)}: argument {name!r} must be finite, got {_f(arr[idx])}"
        )
    return arr


def _inputs(func: str, **values: npt.ArrayLike) -> list[np.ndarray]:
    arrays = [_as_float(name, value, func) for name, value in values.items()]
    try:
        return [np.array(a) for a in np.broadcast_arrays(*arrays)]
    except ValueError:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(values, arrays))
        raise KinematicsError(f"{func}: arguments do not broadcast: shapes {shapes}") from None


def _check_branch(branch: int, func: str) -> int:
    ok = (
        not isinstance(branch, (bool, np.bool_))
        and isinstance(branch, (int, float, np.integer, np.floating))
        and branch in BRANCHES
    )
    if not ok:
        raise KinematicsError(f"{func}: argument 'branch' must be +1 or -1, got {branch!r}")
    return int(branch)


def _check_mode(mode: str, func: str) -> tuple[int, int]:
    if not isinstance(mode, str) or mode not in MODES:
        raise KinematicsError(
            f"{func}: argument 'mode' must be one of {', '.join(map(repr, MODES))}, got {mode!r}"
        )
    return (1 if mode[0] == "+" else -1), (1 if mode[1] == "+" else -1)


def _first(mask: np.ndarray) -> tuple[int, ...]:
    """Index of the first True element of ``mask`` (``()`` for 0-d)."""
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(mask)), mask.shape))


def _where(idx: tuple[int, ...]) -> str:
    return f" at index {idx}" if idx else ""


def _f(x: np.ndarray | float) -> str:
    return repr(float(x))


def _out(x: np.ndarray) -> FloatOrArray:
    return float(x) if np.ndim(x) == 0 else x


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


# ------------------------------------------------------------------ kernels
class _Assembly(NamedTuple):
    xb: np.ndarray
    yb: np.ndarray
    ratio: np.ndarray  # |C2 - C1| / (2 L)
    ecc: np.ndarray  # 1 - ratio**2 (0 on the merged band): (h / L)**2


def elbow_distance_sq(c1: FloatOrArray, s1: FloatOrArray, c2: FloatOrArray, s2: FloatOrArray) -> FloatOrArray:
    """``w = |C2 - C1|^2 / L^2`` from ``cos q1, sin q1, cos q2, sin q2``: the input of the closure rule.

    Written as ``(2 + c2 - c1)**2 + (s2 - s1)**2``, in this order of
    operations, by :func:`direct` and by the compiled
    ``sipfbm.engine.kernels.passive_angles`` alike, so that both compare the same
    floating-point number with :data:`W_UNREACHABLE`, :data:`W_MERGED` and
    :data:`W_COINCIDE` (see "The closure rule" in the module docstring).

    Parameters
    ----------
    c1, s1, c2, s2 : float or numpy.ndarray
        ``cos q1``, ``sin q1``, ``cos q2``, ``sin q2``; broadcastable.

    Returns
    -------
    float or numpy.ndarray
        ``w``, dimensionless; ``4`` when the elbows are exactly ``2 L`` apart.
    """
    ex = 2.0 + c2 - c1
    ey = s2 - s1
    return ex * ex + ey * ey


def _assemble(
    q1: np.ndarray, q2: np.ndarray, L: float, branch: int, func: str, *, allow_merged: bool
) -> _Assembly:
    """Tip of the five-bar at joint angles (q1, q2), with the checks of :func:`direct`."""
    cq1, sq1, cq2, sq2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
    ex = 2.0 + cq2 - cq1  # (C2 - C1) / L, as in elbow_distance_sq
    ey = sq2 - sq1
    w = elbow_distance_sq(cq1, sq1, cq2, sq2)
    root = np.sqrt(w)
    dist = L * root
    ratio = 0.5 * root

    far = w > W_UNREACHABLE
    if far.any():
        i = _first(far)
        raise UnreachableError(
            f"{func}{_where(i)}: the five-bar cannot be assembled at q1 = {_f(q1[i])} rad, "
            f"q2 = {_f(q2[i])} rad: the elbows are |C2 - C1| = {_f(dist[i])} m apart, "
            f"more than 2L = {_f(2 * L)} m"
        )
    coincide = w < W_COINCIDE
    if coincide.any():
        i = _first(coincide)
        raise SingularityError(
            f"{func}{_where(i)}: the elbows C1 and C2 coincide at q1 = {_f(q1[i])} rad, "
            f"q2 = {_f(q2[i])} rad (|C2 - C1| = {_f(dist[i])} m < COINCIDE_TOL * L = "
            f"{COINCIDE_TOL * L:.3g} m): the tip can be anywhere on a circle of radius L about "
            f"them, and its position is ill-conditioned (condition about L/|C2 - C1| > 1e6)"
        )
    merged = w >= W_MERGED
    if not allow_merged and merged.any():
        i = _first(merged)
        raise SingularityError(
            f"{func}{_where(i)}: parallel singularity at q1 = {_f(q1[i])} rad, "
            f"q2 = {_f(q2[i])} rad: |C2 - C1| = {_f(dist[i])} m equals 2L = {_f(2 * L)} m "
            f"within REACH_TOL = {REACH_TOL:g}, links 2 and 3 are collinear and the two "
            f"assembly branches merge (parallel measure 0)"
        )
    ecc = np.where(merged, 0.0, np.clip(1.0 - 0.25 * w, 0.0, None))
    # Half-chord h = L sqrt(ecc); the tip is the midpoint of C1 C2 plus
    # branch * h along the unit normal rot90(C2 - C1) / |C2 - C1|.
    k = branch * np.sqrt(ecc) / root
    xb = L * (0.5 * (cq1 + 2.0 + cq2) - k * ey)
    yb = L * (0.5 * (sq1 + sq2) + k * ex)
    return _Assembly(xb, yb, ratio, ecc)


def _passive_angles_from_base(
    q1: np.ndarray, q2: np.ndarray, xb: np.ndarray, yb: np.ndarray, L: float
) -> tuple[np.ndarray, np.ndarray]:
    """Passive angles (beta1, beta2), wrapped to (-pi, pi], for a tip known to close the loop.

    ``psi1 = atan2(yb - L sin q1, xb - L cos q1)`` (what the paper prints as
    ``beta1``), ``beta1 = psi1 - q1``; likewise for leg 2 about ``(2 L, 0)``.
    """
    psi1 = np.arctan2(yb - L * np.sin(q1), xb - L * np.cos(q1))
    psi2 = np.arctan2(yb - L * np.sin(q2), xb - 2.0 * L - L * np.cos(q2))
    return _wrap(psi1 - q1), _wrap(psi2 - q2)


def _parallel_check(
    func: str, q1: np.ndarray, beta1: np.ndarray, q2: np.ndarray, beta2: np.ndarray
) -> np.ndarray:
    """``sin(psi2 - psi1)``, after refusing ``|sin(psi2 - psi1)| < SINGULARITY_TOL``."""
    s = np.sin((q2 + beta2) - (q1 + beta1))
    bad = np.abs(s) < SINGULARITY_TOL
    if bad.any():
        i = _first(bad)
        raise SingularityError(
            f"{func}{_where(i)}: parallel singularity at q1 = {_f(q1[i])} rad, "
            f"q2 = {_f(q2[i])} rad (beta1 = {_f(beta1[i])} rad, beta2 = {_f(beta2[i])} rad): "
            f"parallel measure |sin(psi2 - psi1)| = {_f(abs(s[i]))} < SINGULARITY_TOL = "
            f"{SINGULARITY_TOL:g}; links 2 and 3 are collinear"
        )
    return s


def _base_jacobian(
    q1: np.ndarray, beta1: np.ndarray, q2: np.ndarray, beta2: np.ndarray, L: float, s: np.ndarray
) -> np.ndarray:
    psi1, psi2 = q1 + beta1, q2 + beta2
    sb1, sb2 = np.sin(beta1), np.sin(beta2)
    J = np.empty(np.shape(s) + (2, 2))
    J[..., 0, 0] = L * np.sin(psi2) * sb1 / s
    J[..., 0, 1] = -L * np.sin(psi1) * sb2 / s
    J[..., 1, 0] = -L * np.cos(psi2) * sb1 / s
    J[..., 1, 1] = L * np.cos(psi1) * sb2 / s
    return J


def _passive_jacobian(
    q1: np.ndarray, beta1: np.ndarray, q2: np.ndarray, beta2: np.ndarray, s: np.ndarray
) -> np.ndarray:
    psi1, psi2 = q1 + beta1, q2 + beta2
    J = np.empty(np.shape(s) + (2, 2))
    J[..., 0, 0] = -np.sin(psi2 - q1) / s - 1.0
    J[..., 0, 1] = np.sin(beta2) / s
    J[..., 1, 0] = -np.sin(beta1) / s
    J[..., 1, 1] = np.sin(psi1 - q2) / s - 1.0
    return J


# ------------------------------------------------------------ public API
def elbows(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters()
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the elbows C1 (end of link 1) and C2 (end of link 4).

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.

    Returns
    -------
    C1, C2 : numpy.ndarray, shape (..., 2)
        ``C1 = (L cos q1, L sin q1)``, ``C2 = (2 L + L cos q2, L sin q2)``, m.

    Raises
    ------
    KinematicsError
        On non-finite or non-numeric input.
    """
    L = _length(params, "elbows")
    q1a, q2a = _inputs("elbows", q1=q1, q2=q2)
    C1 = np.stack([L * np.cos(q1a), L * np.sin(q1a)], axis=-1)
    C2 = np.stack([2.0 * L + L * np.cos(q2a), L * np.sin(q2a)], axis=-1)
    return C1, C2


def direct(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> tuple[FloatOrArray, FloatOrArray]:
    """Direct kinematics: the tip (pendulum base) from the actuated angles, eq. (15).

    The tip is the intersection of the circles of radius ``L`` about the
    elbows ``C1`` and ``C2`` on the side selected by ``branch``.

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Sign of ``sin(psi2 - psi1)`` of the solution. ``+1`` puts the tip to
        the left of ``C1 -> C2`` and gives ``(L, L)`` at the paper's
        equilibrium ``(q1, q2) = (0, pi/2)``.

    Returns
    -------
    xb, yb : float or numpy.ndarray
        Tip coordinates, m; floats for scalar input, else arrays of the
        broadcast shape.

    Raises
    ------
    UnreachableError
        If ``|C2 - C1| > 2 L (1 + REACH_TOL)``: the loop cannot close.
    SingularityError
        If ``|C2 - C1|`` is within ``2 L REACH_TOL`` of ``2 L`` (links 2 and 3
        collinear, the branches merge) or below ``COINCIDE_TOL * L`` (the
        elbows coincide: the tip is undetermined, and near that, ill-conditioned,
        with a condition ``L / |C2 - C1|`` above ``1e6``; see "The closure
        rule" in the module docstring).
    KinematicsError
        On non-finite input or an invalid ``branch``.

    Notes
    -----
    For arrays, error messages name the first offending index and its values.
    """
    L = _length(params, "direct")
    b = _check_branch(branch, "direct")
    q1a, q2a = _inputs("direct", q1=q1, q2=q2)
    tip = _assemble(q1a, q2a, L, b, "direct", allow_merged=False)
    return _out(tip.xb), _out(tip.yb)


def inverse(
    xb: npt.ArrayLike, yb: npt.ArrayLike, params: Parameters = Parameters(), mode: str = "++"
) -> tuple[FloatOrArray, FloatOrArray]:
    """Inverse kinematics: the actuated angles that put the tip at (xb, yb).

    ``q1 = atan2(yb, xb) - s1 acos(r1 / 2L)`` with ``r1 = |(xb, yb)|``, and
    ``q2 = atan2(yb, xb - 2L) - s2 acos(r2 / 2L)`` with
    ``r2 = |(xb - 2L, yb)|``; then ``beta_i = 2 s_i acos(r_i / 2L)``.

    Parameters
    ----------
    xb, yb : array_like
        Tip coordinates, m; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    mode : {"++", "+-", "-+", "--"}
        Working mode: the signs ``(s1, s2)`` of ``(beta1, beta2)``. The
        paper's ``"++"`` gives ``(0, pi/2)`` at ``(L, L)``.

    Returns
    -------
    q1, q2 : float or numpy.ndarray
        Actuated angles, rad, wrapped to (-pi, pi]; floats for scalar input.

    Raises
    ------
    UnreachableError
        If ``r1`` or ``r2`` exceeds ``2 L (1 + REACH_TOL)``; distances within
        that tolerance of ``2 L`` are clamped to ``2 L`` (leg stretched).
    SingularityError
        If ``r1`` or ``r2`` is below ``SINGULARITY_TOL * L``: the leg is folded
        onto its base joint and its angle is undetermined.
    KinematicsError
        On non-finite input or an invalid ``mode``.
    """
    L = _length(params, "inverse")
    s1, s2 = _check_mode(mode, "inverse")
    x, y = _inputs("inverse", xb=xb, yb=yb)
    with np.errstate(over="ignore"):  # a huge tip distance overflows to inf: reported as out of reach below
        legs = (
            (1, "(0, 0)", np.hypot(x, y), np.arctan2(y, x), s1),
            (2, "(2L, 0)", np.hypot(x - 2.0 * L, y), np.arctan2(y, x - 2.0 * L), s2),
        )
    for leg, base, r, _, _ in legs:
        far = r > 2.0 * L * (1.0 + REACH_TOL)
        if far.any():
            i = _first(far)
            raise UnreachableError(
                f"inverse{_where(i)}: tip (xb, yb) = ({_f(x[i])}, {_f(y[i])}) m is out of reach "
                f"of leg {leg}: its distance r{leg} = {_f(r[i])} m from the base joint {base} "
                f"exceeds 2L = {_f(2 * L)} m"
            )
    for leg, base, r, _, _ in legs:
        folded = r < SINGULARITY_TOL * L
        if folded.any():
            i = _first(folded)
            raise SingularityError(
                f"inverse{_where(i)}: tip (xb, yb) = ({_f(x[i])}, {_f(y[i])}) m is on the base "
                f"joint {base} of leg {leg} (r{leg} = {_f(r[i])} m < SINGULARITY_TOL * L): "
                f"the leg is folded and q{leg} is undetermined"
            )
    q = [
        _wrap(a - s * np.arccos(np.minimum(r / (2.0 * L), 1.0)))
        for _, _, r, a, s in legs
    ]
    return _out(q[0]), _out(q[1])


def is_reachable(
    xb: npt.ArrayLike, yb: npt.ArrayLike, params: Parameters = Parameters()
) -> bool | npt.NDArray[np.bool_]:
    """Whether the tip can be placed at (xb, yb): both ``r1, r2 <= 2 L (1 + REACH_TOL)``.

    Parameters
    ----------
    xb, yb : array_like
        Tip coordinates, m; broadcastable.
    params : Parameters
        Uses ``params.L``, m.

    Returns
    -------
    bool or numpy.ndarray of bool
        True where :func:`inverse` does not raise :class:`UnreachableError`
        (a tip on a base joint is reachable, though :func:`inverse` refuses it
        as singular). A plain bool for scalar input.

    Raises
    ------
    KinematicsError
        On non-finite input.
    """
    L = _length(params, "is_reachable")
    x, y = _inputs("is_reachable", xb=xb, yb=yb)
    reach = 2.0 * L * (1.0 + REACH_TOL)
    ok = (np.hypot(x, y) <= reach) & (np.hypot(x - 2.0 * L, y) <= reach)
    return bool(ok) if ok.ndim == 0 else ok


def passive_angles(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> tuple[FloatOrArray, FloatOrArray]:
    """Passive joint angles beta1 (link 2 to link 1) and beta2 (link 3 to link 4).

    ``beta1 = atan2(yb - L sin q1, xb - L cos q1) - q1`` and
    ``beta2 = atan2(yb - L sin q2, xb - 2L - L cos q2) - q2`` with the tip
    ``(xb, yb)`` of :func:`direct` (eqs. (16)-(19); the paper prints the
    atan2 term alone, which is the absolute angle ``psi_i``).

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Assembly branch, as in :func:`direct`.

    Returns
    -------
    beta1, beta2 : float or numpy.ndarray
        Passive angles, rad, wrapped to (-pi, pi]; ``(pi/2, pi/2)`` at the
        paper's equilibrium.

    Raises
    ------
    UnreachableError, SingularityError, KinematicsError
        As :func:`direct`; "The closure rule" in the module docstring says
        which, in particular at ``|C2 - C1| = 2 L`` (singular, not
        unreachable). The compiled kernel of the dynamics,
        ``sipfbm.engine.kernels.passive_angles``, follows the same rule.
    """
    L = _length(params, "passive_angles")
    b = _check_branch(branch, "passive_angles")
    q1a, q2a = _inputs("passive_angles", q1=q1, q2=q2)
    tip = _assemble(q1a, q2a, L, b, "passive_angles", allow_merged=False)
    beta1, beta2 = _passive_angles_from_base(q1a, q2a, tip.xb, tip.yb, L)
    return _out(beta1), _out(beta2)


def branch_of(
    q1: npt.ArrayLike,
    q2: npt.ArrayLike,
    xb: npt.ArrayLike,
    yb: npt.ArrayLike,
    params: Parameters = Parameters(),
) -> int | npt.NDArray[np.int_]:
    """Assembly branch of a configuration whose joint angles and tip are both known.

    Typical use: after :func:`inverse`, find the ``branch`` for which
    :func:`direct` returns the same tip.

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad.
    xb, yb : array_like
        Tip coordinates, m; all four broadcastable.
    params : Parameters
        Uses ``params.L``, m.

    Returns
    -------
    int or numpy.ndarray of int
        ``sign(sin(psi2 - psi1))``, +1 or -1 (see :func:`direct`); a plain int
        for scalar input.

    Raises
    ------
    KinematicsError
        If the tip is not at distance ``L`` (within ``LOOP_TOL * L``) from both
        elbows, i.e. the four values do not close the loop; on non-finite input.
    SingularityError
        If ``|sin(psi2 - psi1)| < SINGULARITY_TOL``: at the parallel singularity
        the branches merge and the branch is undefined.
    """
    L = _length(params, "branch_of")
    q1a, q2a, x, y = _inputs("branch_of", q1=q1, q2=q2, xb=xb, yb=yb)
    for link, cx, cy in (
        (2, L * np.cos(q1a), L * np.sin(q1a)),
        (3, 2.0 * L + L * np.cos(q2a), L * np.sin(q2a)),
    ):
        length = np.hypot(x - cx, y - cy)
        off = np.abs(length - L) > LOOP_TOL * L
        if off.any():
            i = _first(off)
            raise KinematicsError(
                f"branch_of{_where(i)}: tip (xb, yb) = ({_f(x[i])}, {_f(y[i])}) m does not close "
                f"the loop at q1 = {_f(q1a[i])} rad, q2 = {_f(q2a[i])} rad: link {link} would "
                f"be {_f(length[i])} m long instead of L = {_f(L)} m"
            )
    beta1, beta2 = _passive_angles_from_base(q1a, q2a, x, y, L)
    s = _parallel_check("branch_of", q1a, beta1, q2a, beta2)
    branch = np.where(s > 0, 1, -1)
    return int(branch) if branch.ndim == 0 else branch


def singularity_measure(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> SingularityMeasure:
    """How far the configuration (q1, q2) is from serial and parallel singularities.

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Assembly branch, as in :func:`direct` (``serial`` depends on it,
        ``parallel`` does not).

    Returns
    -------
    SingularityMeasure
        ``(serial, parallel)``, each in [0, 1]; see :class:`SingularityMeasure`.
        Unlike :func:`direct`, a configuration at the parallel singularity is
        accepted and gives ``parallel = 0`` (the merged tip is the midpoint of
        ``C1 C2``).

    Raises
    ------
    UnreachableError
        If the loop cannot close (``|C2 - C1| > 2 L (1 + REACH_TOL)``).
    SingularityError
        If the elbows coincide (``|C2 - C1| < COINCIDE_TOL * L``): the tip,
        and hence ``serial``, is undetermined or ill-conditioned.
    KinematicsError
        On non-finite input or an invalid ``branch``.
    """
    L = _length(params, "singularity_measure")
    b = _check_branch(branch, "singularity_measure")
    q1a, q2a = _inputs("singularity_measure", q1=q1, q2=q2)
    tip = _assemble(q1a, q2a, L, b, "singularity_measure", allow_merged=True)
    beta1, beta2 = _passive_angles_from_base(q1a, q2a, tip.xb, tip.yb, L)
    serial = np.minimum(np.abs(np.sin(beta1)), np.abs(np.sin(beta2)))
    parallel = np.clip(2.0 * tip.ratio * np.sqrt(tip.ecc), 0.0, 1.0)
    return SingularityMeasure(_out(serial), _out(parallel))


def base_jacobian_at(
    q1: npt.ArrayLike,
    beta1: npt.ArrayLike,
    q2: npt.ArrayLike,
    beta2: npt.ArrayLike,
    params: Parameters = Parameters(),
) -> np.ndarray:
    r"""Base Jacobian ``d(xb, yb)/d(q1, q2)`` at given full angles, eq. (25).

    Differentiating the loop equations and projecting on the link directions
    gives, for ``i = 1, 2``,
    ``cos(psi_i) xbd + sin(psi_i) ybd = L sin(beta_i) qd_i``, so

    .. math::

        J_b = \frac{L}{\sin(\psi_2 - \psi_1)}
        \begin{bmatrix} \sin\psi_2 \sin\beta_1 & -\sin\psi_1 \sin\beta_2 \\
                        -\cos\psi_2 \sin\beta_1 & \cos\psi_1 \sin\beta_2 \end{bmatrix},
        \qquad \psi_i = q_i + \beta_i .

    Parameters
    ----------
    q1, beta1, q2, beta2 : array_like
        Actuated and passive angles, rad, broadcastable; they must close the
        loop (e.g. from :func:`passive_angles`), which is not checked.
    params : Parameters
        Uses ``params.L``, m.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``[[dxb/dq1, dxb/dq2], [dyb/dq1, dyb/dq2]]``, m/rad.

    Raises
    ------
    SingularityError
        If ``|sin(psi2 - psi1)| < SINGULARITY_TOL`` (parallel singularity).
    KinematicsError
        On non-finite input.
    """
    L = _length(params, "base_jacobian_at")
    a = _inputs("base_jacobian_at", q1=q1, beta1=beta1, q2=q2, beta2=beta2)
    s = _parallel_check("base_jacobian_at", *a)
    return _base_jacobian(*a, L, s)


def passive_jacobian_at(
    q1: npt.ArrayLike,
    beta1: npt.ArrayLike,
    q2: npt.ArrayLike,
    beta2: npt.ArrayLike,
    params: Parameters = Parameters(),
) -> np.ndarray:
    r"""Passive-rate Jacobian ``J_beta`` at given full angles, eq. (26).

    ``[beta1d, beta2d] = J_beta [q1d, q2d]`` with

    .. math::

        J_\beta = \begin{bmatrix}
            -\dfrac{\sin(\psi_2 - q_1)}{\sin(\psi_2 - \psi_1)} - 1 &
             \dfrac{\sin\beta_2}{\sin(\psi_2 - \psi_1)} \\
            -\dfrac{\sin\beta_1}{\sin(\psi_2 - \psi_1)} &
             \dfrac{\sin(\psi_1 - q_2)}{\sin(\psi_2 - \psi_1)} - 1
        \end{bmatrix}, \qquad \psi_i = q_i + \beta_i,

    which is the paper's eq. (26) written with ``psi`` (there,
    ``sin(q1 - q2 + beta1 - beta2) = -sin(psi2 - psi1)``). Independent of ``L``.

    Parameters
    ----------
    q1, beta1, q2, beta2 : array_like
        Actuated and passive angles, rad, broadcastable; they must close the
        loop, which is not checked.
    params : Parameters
        Accepted for a uniform signature; ``J_beta`` does not depend on it.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``[[dbeta1/dq1, dbeta1/dq2], [dbeta2/dq1, dbeta2/dq2]]``, dimensionless.

    Raises
    ------
    SingularityError
        If ``|sin(psi2 - psi1)| < SINGULARITY_TOL`` (parallel singularity).
    KinematicsError
        On non-finite input.
    """
    _length(params, "passive_jacobian_at")
    a = _inputs("passive_jacobian_at", q1=q1, beta1=beta1, q2=q2, beta2=beta2)
    s = _parallel_check("passive_jacobian_at", *a)
    return _passive_jacobian(*a, s)


def _full_angles(
    func: str, q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters, branch: int
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    L = _length(params, func)
    b = _check_branch(branch, func)
    q1a, q2a = _inputs(func, q1=q1, q2=q2)
    tip = _assemble(q1a, q2a, L, b, func, allow_merged=False)
    beta1, beta2 = _passive_angles_from_base(q1a, q2a, tip.xb, tip.yb, L)
    s = _parallel_check(func, q1a, beta1, q2a, beta2)
    return L, q1a, beta1, q2a, beta2, s


def base_jacobian(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> np.ndarray:
    """Base Jacobian ``d(xb, yb)/d(q1, q2)`` at the actuated angles (q1, q2), eq. (25).

    Computes the passive angles with :func:`passive_angles` and calls
    :func:`base_jacobian_at`.

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Assembly branch, as in :func:`direct`.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``[[dxb/dq1, dxb/dq2], [dyb/dq1, dyb/dq2]]``, m/rad. Rank-deficient at
        a serial singularity (not an error).

    Raises
    ------
    UnreachableError, SingularityError, KinematicsError
        As :func:`direct`; also :class:`SingularityError` if
        ``|sin(psi2 - psi1)| < SINGULARITY_TOL``.
    """
    L, q1a, beta1, q2a, beta2, s = _full_angles("base_jacobian", q1, q2, params, branch)
    return _base_jacobian(q1a, beta1, q2a, beta2, L, s)


def passive_jacobian(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> np.ndarray:
    """Passive-rate Jacobian ``J_beta`` at the actuated angles (q1, q2), eq. (26).

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Assembly branch, as in :func:`direct`.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``[[dbeta1/dq1, dbeta1/dq2], [dbeta2/dq1, dbeta2/dq2]]``, dimensionless;
        see :func:`passive_jacobian_at`.

    Raises
    ------
    UnreachableError, SingularityError, KinematicsError
        As :func:`base_jacobian`.
    """
    _, q1a, beta1, q2a, beta2, s = _full_angles("passive_jacobian", q1, q2, params, branch)
    return _passive_jacobian(q1a, beta1, q2a, beta2, s)


def jacobian(
    q1: npt.ArrayLike, q2: npt.ArrayLike, params: Parameters = Parameters(), branch: int = 1
) -> np.ndarray:
    """Differential kinematics ``J(rho)`` of eqs. (15) and (26): ``xd = J qd``.

    Maps ``qd = [q1d, phid, thetad, q2d]`` (the order of :mod:`sipfbm.core.state`)
    to ``xd = [xbd, ybd, phid, thetad]`` (:data:`X_NAMES`). The ``xb``, ``yb``
    rows hold the base Jacobian in the ``q1``, ``q2`` columns; the ``phi``,
    ``theta`` rows are the identity on the ``phi``, ``theta`` columns.

    Parameters
    ----------
    q1, q2 : array_like
        Absolute angles of the actuated links 1 and 4, rad; broadcastable.
    params : Parameters
        Uses ``params.L``, m.
    branch : {1, -1}
        Assembly branch, as in :func:`direct`.

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
        Mixed units: m/rad in the ``xb``, ``yb`` rows, 1 in the ``phi``,
        ``theta`` rows.

    Raises
    ------
    UnreachableError, SingularityError, KinematicsError
        As :func:`base_jacobian`.
    """
    L, q1a, beta1, q2a, beta2, s = _full_angles("jacobian", q1, q2, params, branch)
    Jb = _base_jacobian(q1a, beta1, q2a, beta2, L, s)
    J = np.zeros(Jb.shape[:-2] + (4, 4))
    for row, r in ((_XB, 0), (_YB, 1)):
        J[..., row, Q1] = Jb[..., r, 0]
        J[..., row, Q2] = Jb[..., r, 1]
    # The paper prints L in front of the whole matrix; that is a typo for these
    # two rows: the pendulum angles pass through unscaled (dimensionless).
    J[..., _X_PHI, PHI] = 1.0
    J[..., _X_THETA, THETA] = 1.0
    return J
