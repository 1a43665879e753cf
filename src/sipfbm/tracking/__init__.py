"""Tracking: base references, the feedforward along them, a scenario's ``[reference]`` table."""

from sipfbm.tracking.config import (DERIVED_KEYS, KINDS, ReferenceSpec, build_controller, spec_from_description,
                                    spec_from_table, to_table)

__all__ = ["DERIVED_KEYS", "KINDS", "ReferenceSpec", "build_controller", "spec_from_description", "spec_from_table",
           "to_table"]
