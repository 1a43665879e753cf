"""The zero-phase filters of identification: the cut-off check, the Butterworth low-pass, the equation filter."""

from __future__ import annotations

import numpy as np

from sipfbm.core.errors import StateError
from sipfbm.identification.errors import IdentificationError

#: Samples kept per period of the equation filter's cut-off (the decimation after it).
_DECIMATION = 8
#: Lowest cut-off frequency of identification's filters, Hz (a filter slower than 100 s has no use on a log).
MIN_CUTOFF_HZ = 0.01


def _check_cutoff(name: str, cutoff_hz: float, dt: float) -> None:
    """Refuse a cut-off frequency that is not a finite number in [MIN_CUTOFF_HZ, Nyquist) Hz (NaN included)."""
    if not (isinstance(cutoff_hz, (int, float)) and MIN_CUTOFF_HZ <= cutoff_hz < 0.5 / dt):
        raise IdentificationError(f"{name} must be in [{MIN_CUTOFF_HZ:g}, {0.5 / dt:g}) Hz (up to the Nyquist rate), "
                                  f"got {cutoff_hz!r}")


def _filtered(x: np.ndarray, dt: float, cutoff_hz: float | None) -> np.ndarray:
    if cutoff_hz is None:
        return x
    from scipy.signal import butter, filtfilt

    _check_cutoff("cutoff_hz", cutoff_hz, dt)
    b, a = butter(4, cutoff_hz * 2 * dt)
    return filtfilt(b, a, x, axis=0)


def _equation_trim(cutoff_hz: float, dt: float) -> tuple[int, int]:
    """The equation filter's trim at each end (three periods of the cut-off) and its decimation step, samples."""
    return int(3.0 / (cutoff_hz * dt)), max(1, int(1.0 / (_DECIMATION * cutoff_hz * dt)))


def _equation_filter(x: np.ndarray, cutoff_hz: float | None, dt: float) -> np.ndarray:
    """A zero-phase low-pass on the samples of one side of the equations, then decimation.

    Applied alike to every column of Y and to the torques: ``Y theta = tau`` holds sample by
    sample, so it holds exactly after any linear filter applied to both sides. This filters the
    noise of the accelerations out of Y without the bias of filtering the angles that much before
    the (nonlinear) regressor. Decimated to ``_DECIMATION`` samples per period of the cut-off.
    """
    if cutoff_hz is None:
        return x
    _check_cutoff("equation_cutoff_hz", cutoff_hz, dt)
    cut, step = _equation_trim(cutoff_hz, dt)
    if len(x) <= 2 * cut + 10 * step:
        raise StateError(f"a log of {len(x)} samples is too short for equation_cutoff_hz = {cutoff_hz:g} Hz "
                         f"(it trims {cut} samples at each end)")
    return _filtered(x, dt, cutoff_hz)[cut:-cut:step]
