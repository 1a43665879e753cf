"""Identification: the base parameters of a rig from its logged runs (least squares on the regressor)."""

from sipfbm.identification.fit import (Identification, IdentificationError, Log, base_parameters, identify,
                                       read_logs)

__all__ = ["Identification", "IdentificationError", "Log", "base_parameters", "identify", "read_logs"]
