"""Robustness of a state-feedback design at the plant input: loop transfers, classic and disk margins.

For ``zdot = A z + B tau`` and ``tau = -K z`` the loop broken at actuator ``i`` (the other
actuator's loop closed) is the SISO transfer

.. math::

    L_i(s) = K_i \\, (s I - A + B_{\\bar i} K_{\\bar i})^{-1} B_i ,

with the closed loop at ``1 + L_i = 0`` (negative feedback), the convention of python-control
and of MATLAB's ``allmargin``. Its margins, computed here from the frequency response alone:

* **gain margins**: ``1 / |L_i(j w)|`` at every phase crossover (``L_i`` real and <= 0, ``w = 0``
  included). The pendulum's plant is open-loop unstable, so a gain *reduction* below a margin
  < 1 destabilizes as surely as an increase above one > 1; :attr:`LoopMargins.gain_margin` is the
  one nearest 1 (in dB), as python-control's ``stability_margins`` reports it;
* **phase margin**: ``angle(L_i(j w_c)) mod 360 - 180`` deg at the gain crossover ``|L_i| = 1``
  (the one of smallest magnitude where there are several);
* **stability margin**: the smallest distance of the Nyquist curve to -1, ``min |1 + L_i|``;
* **disk margin** (balanced, skew 0): ``alpha = 1 / max_w |S - 1/2|`` with ``S = 1 / (1 + L_i)``:
  the loop tolerates any simultaneous gain and phase change in the disk it defines, i.e. gains in
  ``[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]`` or phases within ``+-2 atan(alpha / 2)``.

All frequencies in rad/s. ``tests/control/test_margins.py`` checks every number against
python-control on the same design.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError

#: Frequencies searched for crossings, rad/s (the loops' dynamics lie within 0.1-1000 rad/s).
W_MIN, W_MAX, N_GRID = 1e-3, 1e5, 20001


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the loop broken at one actuator (see the module docstring).

    Attributes
    ----------
    actuator : str
        ``"tau1"`` or ``"tau2"``.
    gain_margins : tuple of float
        ``1 / |L(j w)|`` at each phase crossover, in increasing frequency.
    phase_crossovers : tuple of float
        Their frequencies, rad/s.
    gain_margin : float
        The gain margin nearest 1 in dB (inf without a phase crossover).
    gain_margin_db : float
        ``20 log10(gain_margin)``, dB.
    phase_margin_deg : float
        Phase margin, deg (inf without a gain crossover).
    gain_crossover : float
        Its frequency, rad/s (nan without one).
    stability_margin : float
        ``min_w |1 + L(j w)|``.
    disk_margin : float
        Balanced disk margin ``alpha``.
    disk_gain_range : tuple of float
        Gains the loop tolerates by the disk margin, ``(low, high)`` (high inf for alpha >= 2).
    disk_phase_margin_deg : float
        Phase the loop tolerates by the disk margin, deg.
    """

    actuator: str
    gain_margins: tuple[float, ...]
    phase_crossovers: tuple[float, ...]
    gain_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    gain_crossover: float
    stability_margin: float
    disk_margin: float
    disk_gain_range: tuple[float, float]
    disk_phase_margin_deg: float

    def to_dict(self) -> dict:
        """The margins as plain data (JSON: infinities become None through :func:`sipfbm.core.outputs.dumps`)."""
        return asdict(self)


def loop_at_input(A, B, K, actuator: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The state-space form ``(A_i, b_i, k_i)`` of ``L_i(s) = k_i (s I - A_i)^-1 b_i``.

    Parameters
    ----------
    A : array_like, shape (8, 8)
    B : array_like, shape (8, 2)
    K : array_like, shape (2, 8)
        State feedback ``tau = -K z``.
    actuator : {0, 1}
        Where the loop is broken.

    Returns
    -------
    A_i : numpy.ndarray, shape (8, 8)
        ``A - B_j K_j``, the other actuator's loop closed.
    b_i : numpy.ndarray, shape (8,)
    k_i : numpy.ndarray, shape (8,)

    Raises
    ------
    SettingsError
        Shapes other than the above, non-finite entries, or an actuator other than 0 or 1.
    """
    A, B, K = (np.asarray(m, dtype=float) for m in (A, B, K))
    n, m = S.N_STATE, S.N_INPUT
    if A.shape != (n, n) or B.shape != (n, m) or K.shape != (m, n):
        raise SettingsError(f"margins need A (8, 8), B (8, 2), K (2, 8); got {A.shape}, {B.shape}, {K.shape}",
                            ("K",))
    if not all(np.all(np.isfinite(x)) for x in (A, B, K)):
        raise SettingsError("margins need finite A, B and K", ("K",))
    if actuator not in (0, 1):
        raise SettingsError(f"actuator must be 0 or 1, got {actuator!r}", ("actuator",))
    other = 1 - actuator
    return A - np.outer(B[:, other], K[other]), B[:, actuator].copy(), K[actuator].copy()


def response(loop: tuple[np.ndarray, np.ndarray, np.ndarray], w) -> np.ndarray:
    """``L(j w)`` of a loop of :func:`loop_at_input` at the frequencies ``w`` (rad/s).

    Parameters
    ----------
    loop : (A_i, b_i, k_i)
    w : array_like, shape (N,)
        Frequencies, rad/s, >= 0.

    Returns
    -------
    numpy.ndarray of complex, shape (N,)
    """
    Ai, bi, ki = loop
    w = np.atleast_1d(np.asarray(w, dtype=float))
    resolvent = 1j * w[:, None, None] * np.eye(Ai.shape[0]) - Ai  # (N, 8, 8), solved all at once
    return np.linalg.solve(resolvent, np.broadcast_to(bi, (len(w), len(bi)))[..., None])[..., 0] @ ki


def _roots(f, grid: np.ndarray) -> list[float]:
    """Every sign change of ``f`` on ``grid``, refined by Brent's method."""
    from scipy.optimize import brentq

    values = f(grid)
    out = []
    for k in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        out.append(float(brentq(lambda w: float(f(w)[0]), grid[k], grid[k + 1], xtol=1e-14,
                                rtol=4 * np.finfo(float).eps)))
    return out


def _smallest(f, grid: np.ndarray) -> tuple[float, float]:
    """``(min f, argmin)`` over ``grid`` refined by a bounded search around the grid's minimum."""
    from scipy.optimize import minimize_scalar

    values = f(grid)
    k = int(np.argmin(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(lambda w: float(f(w)[0]), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12 * max(hi, 1.0)})
    return (float(res.fun), float(res.x)) if res.fun < values[k] else (float(values[k]), float(grid[k]))


def loop_margins(A, B, K, actuator: int) -> LoopMargins:
    """The margins of the loop broken at ``actuator`` (see the module docstring).

    Parameters
    ----------
    A : array_like, shape (8, 8)
    B : array_like, shape (8, 2)
    K : array_like, shape (2, 8)
    actuator : {0, 1}

    Returns
    -------
    LoopMargins
    """
    loop = loop_at_input(A, B, K, actuator)
    grid = np.geomspace(W_MIN, W_MAX, N_GRID)
    L = lambda w: response(loop, w)  # noqa: E731  (vectorized over w)
    one = lambda w: complex(L(w)[0])  # noqa: E731
    crossings = [w for w in _roots(lambda w: L(w).imag, grid) if one(w).real <= 0]
    if np.linalg.matrix_rank(loop[0]) == S.N_STATE and one(0.0).real <= 0:  # w = 0, where L is finite
        crossings = [0.0] + crossings
    gms = [float(1.0 / abs(one(w))) for w in crossings]
    gm = min(gms, key=lambda g: abs(math.log(g))) if gms else math.inf
    gain_crossings = _roots(lambda w: np.abs(L(w)) - 1.0, grid)
    pms = [float(np.remainder(np.degrees(np.angle(one(w))), 360.0) - 180.0) for w in gain_crossings]
    k = int(np.argmin(np.abs(pms))) if pms else -1
    sm, _ = _smallest(lambda w: np.abs(1.0 + L(w)), grid)
    worst, _ = _smallest(lambda w: -np.abs(1.0 / (1.0 + L(w)) - 0.5), grid)
    alpha = 1.0 / -worst
    lo = (2.0 - alpha) / (2.0 + alpha)
    hi = (2.0 + alpha) / (2.0 - alpha) if alpha < 2.0 else math.inf
    return LoopMargins(
        actuator=S.INPUT_NAMES[actuator], gain_margins=tuple(gms), phase_crossovers=tuple(map(float, crossings)),
        gain_margin=float(gm), gain_margin_db=20.0 * math.log10(gm) if gms else math.inf,
        phase_margin_deg=pms[k] if pms else math.inf, gain_crossover=gain_crossings[k] if pms else math.nan,
        stability_margin=float(sm), disk_margin=float(alpha), disk_gain_range=(float(lo), float(hi)),
        disk_phase_margin_deg=math.degrees(2.0 * math.atan(alpha / 2.0)) if alpha < 2.0 else 90.0,
    )


def input_margins(A, B, K) -> tuple[LoopMargins, LoopMargins]:
    """The margins of the loops broken at each actuator, ``tau1`` then ``tau2``.

    Parameters
    ----------
    A : array_like, shape (8, 8)
        Continuous-time linearization (e.g. ``SIPFBM(params).linearize()[0]``).
    B : array_like, shape (8, 2)
    K : array_like, shape (2, 8)
        State feedback ``tau = -K (z - z_eq)``.

    Returns
    -------
    (LoopMargins, LoopMargins)
    """
    return loop_margins(A, B, K, 0), loop_margins(A, B, K, 1)
