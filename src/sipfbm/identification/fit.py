"""System identification of the SIP+FBM from logged runs: :func:`identify` and its helpers.

Pipeline (:func:`identify`): read the logs (``trajectory.csv`` of ``sipfbm
simulate`` or run logs of ``sipfbm run``, :mod:`sipfbm.identification.logs`), check them (uniform
sampling, finite, long enough, same columns), zero-phase filter the angles and torques
(Butterworth by ``scipy.signal.filtfilt``, optional), differentiate the angles
twice (Savitzky-Golay, symmetric: no lag), build Y on every sample
(:mod:`sipfbm.identification.regressor`), optionally
filter and decimate the equations, solve a weighted least-squares problem (each
actuated row weighted by the inverse of its residual's spread after an
unweighted first pass), and report each base parameter with its standard error
(Newey-West: the filtered residuals are correlated, :func:`sipfbm.identification.statistics.hac_stderr`) and the
condition number. Logs recorded with a zero-order hold (a torque held from each
sample to the next) have their torque weighted by the derivative filter's own
kernel (:func:`sipfbm.identification.signals.zoh_kernels`), behind the actuator lag if there is one (given, or
estimated by variable projection, :func:`identify`'s ``lag="fit"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import StateError
from sipfbm.core.params import Parameters
from sipfbm.identification.errors import IdentificationError
from sipfbm.identification.filters import _equation_filter
from sipfbm.identification.logs import MIN_SAMPLES, Log
from sipfbm.identification.regressor import (_FIELDS_OF, _STANDARD, DEFAULT_EPS, BaseParameters, base_parameters,
                                             regressor, standard_parameters)
from sipfbm.identification.result import Identification
from sipfbm.identification.signals import _angle_derivatives, _deriv_settings, _dt, applied_torque
from sipfbm.identification.statistics import _correlation_lags, hac_stderr

#: A scaled regressor with a larger condition number is "not identifiable".
MAX_CONDITION = 1e5


FRICTION = {"none": (), "viscous": ("b_",), "coulomb": ("Fc_",), "both": ("b_", "Fc_")}


def _include(friction: str, rotors: bool) -> tuple[str, ...]:
    if friction not in FRICTION:
        raise IdentificationError(f"friction must be one of {', '.join(FRICTION)}, got {friction!r}")
    from_friction = [n for n in _STANDARD if any(n.startswith(p) for p in FRICTION[friction])]
    inertial = [n for n in _STANDARD if n in _FIELDS_OF or (rotors and n.startswith("Jr"))]
    return tuple(inertial + from_friction)


@dataclass
class _Equations:
    """The logs' equations ``A theta = rhs``, stacked; the torques recomputable for another lag.

    Attributes
    ----------
    A : numpy.ndarray, shape (n, 4, r)
        The regressor's base columns on each (filtered, decimated) sample.
    known : numpy.ndarray, shape (n, 4)
        The fixed parameters' terms (moved to the right-hand side).
    lengths : list of int
        Samples per log.
    logs : sequence of Log
        The logs, for the torques (:meth:`rhs`).
    settings : dict
        The fit's settings (filters, derivative).
    """

    A: np.ndarray
    known: np.ndarray
    lengths: list
    logs: Sequence[Log]
    settings: dict

    def rhs(self, T_act: float) -> np.ndarray:
        """The right-hand side with the torques applied behind a lag of ``T_act`` s, shape (n, 4)."""
        parts = []
        for log in self.logs:
            tau = applied_torque(log, **_deriv_settings(self.settings), T_act=T_act)
            rows = np.zeros((len(tau), S.N_Q))
            rows[:, S.Q1], rows[:, S.Q2] = tau[:, 0], tau[:, 1]
            parts.append(_equation_filter(rows, self.settings["equation_cutoff_hz"], _dt(log)))
        return np.concatenate(parts) - self.known


def _motions(logs: Sequence[Log], settings: dict) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each log's filtered angles, rates and accelerations ``(q, qd, qdd)``, edges trimmed."""
    out = []
    for log in logs:
        q, qd, qdd = _angle_derivatives(log, **_deriv_settings(settings))
        if len(q) < MIN_SAMPLES // 2:
            raise StateError(f"{log.name}: {len(q)} samples left after trimming the filter's edges "
                             f"(at least {MIN_SAMPLES // 2}); use a longer log or a higher cutoff")
        out.append((q, qd, qdd))
    return out


def _stack(logs: Sequence[Log], params: Parameters, base: BaseParameters, settings: dict,
           motions: list | None = None, offset: np.ndarray | None = None) -> _Equations:
    """The logs' equations; ``offset`` (4,) rad is added to the logged angles (encoder zeros)."""
    fixed = [_STANDARD.index(n) for n in settings["fixed"]]
    prior = standard_parameters(params)[fixed]
    A, known = [], []
    for log, (q, qd, qdd) in zip(logs, motions if motions is not None else _motions(logs, settings)):
        Y = regressor(q if offset is None else q + offset, qd, qdd, params, eps=settings["eps"])
        # known parameters: their terms move to the right-hand side
        terms = Y[:, :, fixed] @ prior if fixed else np.zeros((len(q), S.N_Q))
        A.append(_equation_filter(Y[:, :, list(base.columns)], settings["equation_cutoff_hz"], _dt(log)))
        known.append(_equation_filter(terms, settings["equation_cutoff_hz"], _dt(log)))
    return _Equations(np.concatenate(A), np.concatenate(known), [len(a) for a in A], logs, settings)


#: The encoder zeros ``identify(..., offsets=True)`` fits: the pendulum's two angles.
OFFSET_ANGLES = (S.PHI, S.THETA)
#: Largest encoder offset accepted, rad (beyond it the fit is refused as not identifiable).
OFFSET_BOUND = math.radians(10.0)


def _lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-scaled least squares of the stacked equations ``A (n, 4, r) x = b (n, 4)``."""
    Af = A.reshape(-1, A.shape[2])
    scale = np.linalg.norm(Af, axis=0)
    scale[scale == 0] = 1.0
    return np.linalg.lstsq(Af / scale, b.reshape(-1), rcond=None)[0] / scale


def _offset_jacobian(logs, params, base, settings, motions, offset, theta) -> np.ndarray:
    """d(A theta + known) / d offset of the pendulum's angles, shape (n, 4, 2), N m / rad.

    Differenced on the raw samples (central, 1e-6 rad), then through the equation filter: the
    filter is linear, so only the (n, 4) products are filtered, not every column of Y.
    """
    h = 1e-6
    fixed = [_STANDARD.index(n) for n in settings["fixed"]]
    full = np.zeros(len(_STANDARD))
    full[list(base.columns)] = theta
    full[fixed] = standard_parameters(params)[fixed]
    out = []
    for log, (q, qd, qdd) in zip(logs, motions):
        cols = []
        for j in OFFSET_ANGLES:
            step = np.zeros(S.N_Q)
            step[j] = h
            up = regressor(q + offset + step, qd, qdd, params, eps=settings["eps"]) @ full
            down = regressor(q + offset - step, qd, qdd, params, eps=settings["eps"]) @ full
            cols.append(_equation_filter((up - down) / (2 * h), settings["equation_cutoff_hz"], _dt(log)))
        out.append(np.stack(cols, axis=2))
    return np.concatenate(out)


def _fit_offsets(logs, params, base, settings, motions, lag) -> np.ndarray:
    """The pendulum's encoder offsets by Gauss-Newton on the joint problem (with the lag's search inside).

    The angles enter the regressor nonlinearly (``mzp g sin(phi + delta)``): each iteration solves the
    equations linearized in the offsets together with the base parameters, until the step is below
    1e-9 rad (two or three iterations). Returns the offsets (4,), rad (zero but for phi and theta).
    """
    offset, theta = np.zeros(S.N_Q), None
    for _ in range(12):
        eq = _stack(logs, params, base, settings, motions, offset)
        b = eq.rhs(_fit_lag(eq)[0] if lag == "fit" else lag)
        if theta is None:
            theta = _lstsq(eq.A, b)
        # the base parameters of the last joint step: with those of the current offsets alone (biased
        # by the offsets' error) the step would be short and the iteration only linear
        J = _offset_jacobian(logs, params, base, settings, motions, offset, theta)
        sol = _lstsq(np.concatenate([eq.A, J], axis=2), b)
        theta, step = sol[:-len(OFFSET_ANGLES)], sol[-len(OFFSET_ANGLES):]
        offset[list(OFFSET_ANGLES)] += step
        if not np.abs(offset).max() <= OFFSET_BOUND:
            raise IdentificationError(f"not identifiable: the encoder offsets ran beyond {math.degrees(OFFSET_BOUND):g} "
                                      f"deg (check the logs' angles, or fit without offsets)")
        if np.abs(step).max() < 1e-9:
            break
    return offset


def _weighted_fit(A: np.ndarray, b: np.ndarray):
    """Two-pass least squares: unweighted, then each equation weighted by 1/its residual RMS."""
    n, rows, r = A.shape
    w = np.ones(rows)
    for _ in range(2):
        Aw = (A * w[None, :, None]).reshape(-1, r)
        bw = (b * w[None, :]).reshape(-1)
        scale = np.linalg.norm(Aw, axis=0)
        scale[scale == 0] = 1.0
        sol, *_ = np.linalg.lstsq(Aw / scale, bw, rcond=None)
        x = sol / scale
        res = b - A @ x
        rms = np.sqrt((res ** 2).mean(axis=0))
        # The passive rows (no torque) are homogeneous in the pendulum's parameters: weighted by
        # their (small) residual they would pull those parameters to zero when Y is noisy. They
        # keep the weight of the actuated rows; the two actuated rows are weighted by their residual.
        act = np.maximum(rms[list(S.ACTUATED)], 1e-12 * max(rms.max(), 1e-300))
        w = np.full(rows, 1.0 / act.mean())
        w[list(S.ACTUATED)] = 1.0 / act
    return x, Aw / scale, scale, bw, rms


def identify(logs: Sequence[Log], params: Parameters | None = None, *, friction: str = "both",
             rotors: bool = True, eps: float = DEFAULT_EPS, cutoff_hz: float | None = None,
             equation_cutoff_hz: float | None = None, window: int = 9, order: int = 6,
             fixed: Sequence[str] = ("zzp",), max_condition: float = MAX_CONDITION,
             lag: float | str | None = None, offsets: bool = False) -> Identification:
    """Estimate the base parameters from one or more logs by weighted least squares.

    Parameters
    ----------
    logs : sequence of Log
        Their equations are stacked.
    params : Parameters, optional
        Geometry (L, g) and the prior for what cannot be split (default Table 1).
    friction : {"both", "viscous", "coulomb", "none"}
        Which friction columns to fit.
    rotors : bool
        Fit rotor inertias (they group with link 1 and link 4: the sums are what is identified).
    eps : float
        Coulomb smoothing rate, rad/s.
    cutoff_hz : float, optional
        Zero-phase low-pass on angles and torques before differentiating, Hz (None: clean logs).
        Keep it well above the motion's band (it filters before the nonlinear regressor).
    equation_cutoff_hz : float, optional
        Zero-phase low-pass on the equations (every column of Y and the torques), then decimation,
        Hz (None: none). Exact for any value; for quantized encoders at 1 kHz, 20 and 3 Hz did well.
    window, order : int
        Savitzky-Golay derivative settings (see :func:`derivatives`).
    fixed : sequence of str
        Standard parameters taken as known (from ``params``) rather than fitted. Default ``zzp``
        (Ipz, 3e-6 kg m^2 in Table 1): at the tilts of a balancing run its column is within
        O(tilt^2) of link 2's ``zz2`` column, and a small bias of the filtered data then moves
        both by far more than their size.
    max_condition : float
        Largest accepted condition number of the scaled regressor.
    lag : float or "fit", optional
        The actuator lag between the logged (commanded) torques and the applied ones, s: known
        (a number), estimated (``"fit"``: a bounded scalar search on the residual of the fit of the
        rest, then one joint Gauss-Newton step that gives its standard error), or None: ``params.T_act``.
    offsets : bool
        Also fit the zeros of the pendulum's encoders (phi, theta): the true angle is the logged one
        plus the offset, rad. Half a degree left out puts mzp 40 % off.

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        ``not identifiable: ...`` when the logs do not excite every base parameter.
    StateError
        A log is unusable (see :func:`check_log`).
    """
    params = params or Parameters()
    if not logs:
        raise StateError("no log to identify from")
    steps = {round(float(np.median(np.diff(lg.t))), 12) for lg in logs}
    if len(steps) > 1:
        raise StateError(f"the logs are sampled at different periods {sorted(steps)} s; resample them alike")
    settings = {"eps": float(eps), "cutoff_hz": cutoff_hz, "equation_cutoff_hz": equation_cutoff_hz,
                "window": int(window), "order": int(order), "friction": friction, "rotors": bool(rotors),
                "fixed": tuple(fixed), "lag": _lag_setting(lag, params), "offset": [0.0] * S.N_Q}
    unknown = sorted(set(fixed) - set(_STANDARD))
    if unknown:
        raise IdentificationError(f"cannot fix {unknown[0]!r}: not a standard parameter ({', '.join(_STANDARD)})")
    include = tuple(n for n in _include(friction, rotors) if n not in fixed)
    base = base_parameters(params, eps=eps, include=include)
    motions = _motions(logs, settings)
    offset = _fit_offsets(logs, params, base, settings, motions, settings["lag"]) if offsets else np.zeros(S.N_Q)
    eq = _stack(logs, params, base, settings, motions, offset)
    T, J = (_fit_lag(eq, LAG_BOUND) if settings["lag"] == "fit" else (settings["lag"], None))
    b = eq.rhs(T)
    extra, names = [], list(base.names)
    if J is not None:                                  # unknowns: theta, dT, d offsets
        extra.append(-J[:, :, None])
        names.append("T_act")
    if offsets:
        extra.append(_offset_jacobian(logs, params, base, settings, motions, offset, _lstsq(eq.A, b)))
        names += [f"{S.Q_NAMES[j]} offset" for j in OFFSET_ANGLES]
    A = np.concatenate([eq.A, *extra], axis=2)
    x, As, scale, bw, rms = _weighted_fit(A, b)
    s = np.linalg.svd(As, compute_uv=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not condition <= max_condition:
        raise IdentificationError(_not_identifiable(As, names, condition, max_condition))
    lags = _correlation_lags(settings, _dt(logs[0]))
    stderr = hac_stderr(As, bw - As @ (x * scale), A.shape[1], eq.lengths, lags) / scale
    share = np.abs(x) * np.sqrt((A ** 2).sum(axis=1).mean(axis=0)) / max(math.sqrt((b ** 2).sum(axis=1).mean()), 1e-300)
    r = len(base.names)
    lag_fit = None if J is None else (float(T + x[r]), float(stderr[r]))
    settings["T_act"] = float(T) if lag_fit is None else max(lag_fit[0], 0.0)
    offset_fit = None
    if offsets:
        k = len(OFFSET_ANGLES)
        offset[list(OFFSET_ANGLES)] += x[-k:]
        offset_fit = (offset[list(OFFSET_ANGLES)].copy(), stderr[-k:].copy())
    settings["offset"] = [float(v) for v in offset]
    return Identification(base, x[:r], stderr[:r], condition, rms, A.shape[0], params, settings, share[:r], lag_fit,
                          offset_fit)


#: The longest actuator lag ``identify(..., lag="fit")`` looks for, s.
LAG_BOUND = 0.05


def _lag_setting(lag, params: Parameters):
    if lag is None:
        return float(params.T_act)
    if isinstance(lag, str):
        if lag != "fit":
            raise IdentificationError(f"lag must be a time constant in s or 'fit', got {lag!r}")
        return lag
    if not (isinstance(lag, (int, float)) and math.isfinite(lag) and 0 <= lag <= LAG_BOUND):
        raise IdentificationError(f"lag must be a time constant in [0, {LAG_BOUND:g}] s or 'fit', got {lag!r}")
    return float(lag)


def _fit_lag(eq: _Equations, bound: float = LAG_BOUND) -> tuple[float, np.ndarray]:
    """The actuator lag that best explains the logs, and the equations' derivative with respect to it.

    The equations are linear in the base parameters for a given lag, so the lag is found by a
    bounded scalar search (Brent, ``scipy.optimize.minimize_scalar``) on the residual of the least-
    squares fit over the other parameters (variable projection): only the torques are recomputed.
    The derivative (central differences) lets the caller solve for a last correction together with
    the other parameters and report the lag's standard error with theirs.

    Parameters
    ----------
    eq : _Equations
    bound : float
        Longest lag searched, s.

    Returns
    -------
    T : float
        s.
    J : numpy.ndarray, shape (n, 4)
        d rhs / d T, N m / s.

    Raises
    ------
    IdentificationError
        If the best lag is at the bound (the logs ask for a longer one, or do not tell it).
    """
    from scipy.optimize import minimize_scalar

    n, rows, r = eq.A.shape
    A = eq.A.reshape(-1, r)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    Qm, _ = np.linalg.qr(A / scale)

    def residual(T: float) -> float:
        b = eq.rhs(T).reshape(-1)
        return float(b @ b - np.sum((Qm.T @ b) ** 2))

    best = minimize_scalar(residual, bounds=(0.0, bound), method="bounded", options={"xatol": 1e-8})
    T = float(best.x)
    if T > 0.99 * bound:
        raise IdentificationError(f"not identifiable: the actuator lag fit reached its bound {bound:g} s "
                                  f"(give the lag, or check the logs' torques)")
    h = max(1e-6, 1e-3 * T)
    lo = max(T - h, 0.0)
    J = (eq.rhs(T + h) - eq.rhs(lo)) / (T + h - lo)
    return T, J


def _not_identifiable(As: np.ndarray, names: Sequence[str], condition: float, limit: float) -> str:
    _, s, vt = np.linalg.svd(As, full_matrices=False)
    weak = np.argsort(-np.abs(vt[-1]))[:3]
    names = ", ".join(names[i] for i in weak if abs(vt[-1][i]) > 0.2) or names[weak[0]]
    return (f"not identifiable: the logs do not excite every base parameter (condition number {condition:.3g} "
            f"> {limit:.3g}; weakest direction mostly {names}); excite more (larger amplitude, a wider band, "
            f"longer or more logs) or fit fewer parameters (--friction)")
