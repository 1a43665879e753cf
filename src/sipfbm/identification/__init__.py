"""Identification: the base parameters of a rig from its logged runs (least squares on the regressor).

Modules: :mod:`~sipfbm.identification.regressor` (standard parameters, the regressor, base parameters),
:mod:`~sipfbm.identification.logs` (the ``Log`` record, its checks, the uniform grid, ``read_logs``),
:mod:`~sipfbm.identification.filters` (the zero-phase filters), :mod:`~sipfbm.identification.signals`
(zero-order hold, actuator lag, derivatives, applied torques), :mod:`~sipfbm.identification.fit`
(``identify``), :mod:`~sipfbm.identification.statistics` (standard errors),
:mod:`~sipfbm.identification.result` (the ``Identification`` result), :mod:`~sipfbm.identification.errors`.
"""

from sipfbm.identification.errors import IdentificationError
from sipfbm.identification.filters import MIN_CUTOFF_HZ
from sipfbm.identification.fit import FRICTION, LAG_BOUND, MAX_CONDITION, OFFSET_ANGLES, OFFSET_BOUND, identify
from sipfbm.identification.logs import (MAX_GAP_STEPS, MIN_SAMPLES, UNIFORM_SHARE, Log, check_log, on_uniform_grid,
                                        read_logs, samples_needed, uniform_pieces)
from sipfbm.identification.regressor import (DEFAULT_EPS, BaseParameters, base_parameters, regressor, standard_names,
                                             standard_parameters)
from sipfbm.identification.result import NEGLIGIBLE_SHARE, Identification
from sipfbm.identification.signals import (applied_torque, derivatives, lag_moments, zoh_kernels, zoh_torque,
                                           zoh_weights)
from sipfbm.identification.statistics import hac_stderr

__all__ = ["Identification", "IdentificationError", "Log", "base_parameters", "identify", "read_logs",
           "BaseParameters", "standard_names", "standard_parameters", "regressor", "check_log", "on_uniform_grid",
           "uniform_pieces", "samples_needed", "zoh_kernels", "zoh_weights", "lag_moments", "zoh_torque",
           "derivatives", "applied_torque", "hac_stderr", "DEFAULT_EPS", "MIN_SAMPLES", "MAX_CONDITION",
           "MIN_CUTOFF_HZ", "UNIFORM_SHARE", "MAX_GAP_STEPS", "NEGLIGIBLE_SHARE", "FRICTION", "LAG_BOUND",
           "OFFSET_ANGLES", "OFFSET_BOUND"]
