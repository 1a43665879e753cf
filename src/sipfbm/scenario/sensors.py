"""What the controller sees: encoder quantization, noise, and velocity estimation.

The rig of the paper reads four incremental encoders (q1, q2 on the motors;
phi, theta on the universal joint) and no tachometers, so the rates are
estimated from the quantized angles by a filtered backward difference
(a first-order low-pass on ``(y_k - y_{k-1}) / dt``). The per-sample model is
:func:`sipfbm.engine.sensing.measure` (compiled, shared by every simulation path and the
real-time loop); the filter's gain is :func:`filter_gain`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError

#: Default encoder resolution, counts per revolution on each of q1, phi, theta, q2:
#: 1024-line encoders read in quadrature. The paper gives no resolution; this is an
#: assumption, configurable per axis.
DEFAULT_COUNTS = (4096.0, 4096.0, 4096.0, 4096.0)


def filter_gain(cutoff_hz: float, dt: float) -> float:
    """Gain of the first-order low-pass on the difference: ``1 - exp(-2 pi f_c dt)``.

    Parameters
    ----------
    cutoff_hz : float
        Corner frequency f_c, Hz.
    dt : float
        Time between the two samples, s.

    Returns
    -------
    float
        In (0, 1).
    """
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def _four(values, name: str, ok, what: str) -> tuple[float, float, float, float]:
    try:
        out = tuple(values)
    except TypeError:
        out = ()
    if len(out) != 4 or not all(is_real(v) and ok(v) for v in out):
        raise SettingsError(f"{name} must be {what}, got {values!r}", (name,))
    return tuple(float(v) for v in out)


@dataclass(frozen=True)
class Sensors:
    """Sensor model of a sampled run.

    Attributes
    ----------
    counts_per_rev : tuple of 4 floats or None
        Encoder resolution on q1, phi, theta, q2, counts per revolution; the
        measured angle is the nearest multiple of ``2 pi / counts``. None: exact angles.
    noise_std : tuple of 4 floats
        Standard deviation of white Gaussian noise added to each angle before
        quantization, rad.
    velocity : {"true", "filtered"}
        "true": the controller gets the true rates; "filtered": rates estimated
        from the measured angles by a filtered difference.
    cutoff_hz : float
        Corner frequency of the first-order filter on the difference, Hz.
    seed : int
        Seed of the noise generator (runs are reproducible).
    """

    counts_per_rev: tuple[float, float, float, float] | None = None
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    velocity: str = "true"
    cutoff_hz: float = 50.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.counts_per_rev is not None:
            counts = _four(self.counts_per_rev, "counts_per_rev", lambda c: c >= 1,
                           "4 numbers of at least 1 (an encoder has at least one count per turn)")
            object.__setattr__(self, "counts_per_rev", counts)
        object.__setattr__(self, "noise_std", _four(self.noise_std, "noise_std", lambda s: s >= 0,
                                                    "4 non-negative numbers (rad)"))
        if not (isinstance(self.velocity, str) and self.velocity in ("true", "filtered")):
            raise SettingsError(f"velocity must be 'true' or 'filtered', got {self.velocity!r}", ("velocity",))
        if not (is_real(self.cutoff_hz) and self.cutoff_hz > 0):
            raise SettingsError(f"cutoff_hz must be a positive frequency (Hz), got {self.cutoff_hz!r}",
                                ("cutoff_hz",))
        if not (isinstance(self.seed, numbers.Integral) and not isinstance(self.seed, bool)
                and 0 <= self.seed < 2**63):
            raise SettingsError(f"seed must be an integer in [0, 2**63), got {self.seed!r}", ("seed",))

    @property
    def steps(self) -> np.ndarray:
        """Quantization step of each angle, rad (0 where exact), shape (4,)."""
        if self.counts_per_rev is None:
            return np.zeros(4)
        return 2.0 * math.pi / np.asarray(self.counts_per_rev)

    def alpha(self, dt: float) -> float:
        """Gain of the discrete first-order filter at period ``dt`` (s): :func:`filter_gain`.

        Parameters
        ----------
        dt : float
            Sampling period, s.

        Returns
        -------
        float
            In (0, 1).
        """
        return filter_gain(self.cutoff_hz, dt)

    def noise(self, n_samples: int) -> np.ndarray:
        """The angle noise of a run, shape (n_samples, 4), rad (zeros when noise_std is 0).

        Parameters
        ----------
        n_samples : int
            Number of samples of the run.

        Returns
        -------
        numpy.ndarray, shape (n_samples, 4)
            Gaussian noise on ``q1, phi, theta, q2``, rad, drawn with ``seed``
            (the same run gives the same noise).
        """
        std = np.asarray(self.noise_std)
        if not np.any(std):
            return np.zeros((n_samples, 4))
        return np.random.default_rng(self.seed).standard_normal((n_samples, 4)) * std

    @property
    def ideal(self) -> bool:
        """True when the controller sees the true state."""
        return self.counts_per_rev is None and not any(self.noise_std) and self.velocity == "true"

