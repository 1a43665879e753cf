"""State estimation: estimators of the eight states from the measured angles, and controllers fed by them.

An estimator has ``reset()`` and ``update(t, y_measured, tau_applied) -> z_hat`` (:class:`Estimator`);
:class:`Estimated` makes any controller a controller of the estimate. The estimators read the measured
angles ``y[:4]`` only (quantized and noisy, as :class:`sipfbm.Sensors` makes them) and estimate the rates
afresh; whatever rates the sensors give in ``y[4:]`` are ignored:

* :class:`VelocityFilter` (``"filter"``): the sensor model's filtered backward difference, the baseline;
* :class:`SteadyStateKalman` (``"kalman"``): the steady-state Kalman filter on the model linearized upright;
* :class:`ExtendedKalman` (``"ekf"``): the EKF on the nonlinear model (the simulator's RK4 step).

:func:`estimator_for` builds one by name; :func:`with_estimator` wraps a controller with one (or not, for None). See docs/estimation.md.
"""

from __future__ import annotations

from sipfbm.estimation.base import VARIANCE_FLOOR, Estimator, measurement_variance
from sipfbm.estimation.ekf import ExtendedKalman, SampleStep
from sipfbm.estimation.filters import (
    DEFAULT_TORQUE_STD,
    SteadyStateKalman,
    VelocityFilter,
    kalman_gain,
    noise_covariances,
)
from sipfbm.estimation.wrapper import ESTIMATORS, Estimated, estimator_for, with_estimator

__all__ = [
    "DEFAULT_TORQUE_STD",
    "ESTIMATORS",
    "Estimated",
    "Estimator",
    "ExtendedKalman",
    "SampleStep",
    "SteadyStateKalman",
    "VARIANCE_FLOOR",
    "VelocityFilter",
    "estimator_for",
    "kalman_gain",
    "measurement_variance",
    "noise_covariances",
    "with_estimator",
]
