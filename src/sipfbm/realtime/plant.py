"""The plant I/O interface: what the real-time loop needs from a rig.

A plant reads the four encoder angles (q1, q2 on the motors; phi, theta on the
universal joint), writes the two motor torques, and enables or disables the
drives. Every reading carries the time it was taken.

The angles come in the order of the independent coordinates of
:mod:`sipfbm.core.state` (q1, phi, theta, q2), in rad; torques are [tau1, tau2] in
N m on the joints of q1 and q2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from sipfbm.core.errors import SipfbmError


class PlantError(SipfbmError, RuntimeError):
    """The plant failed: it stopped answering, or its I/O failed."""


class PlantTimeout(PlantError):
    """No reading arrived within the timeout."""


@dataclass(frozen=True)
class Reading:
    """One reading of the encoders.

    Attributes
    ----------
    t_ns : int
        When the plant took the reading, ns (the plant's clock; for the
        simulated rig, ns since its start).
    angles : numpy.ndarray, shape (4,)
        q1, phi, theta, q2, rad (quantized by the encoders).
    seq : int
        Sequence number of the request it answers (0 when not applicable).
    """

    t_ns: int
    angles: np.ndarray
    seq: int = 0


@runtime_checkable
class Plant(Protocol):
    """What the loop runner calls, once per cycle: ``read``, then ``write``."""

    def open(self) -> None:
        """Connect to the rig (drives stay disabled)."""

    def read(self, timeout_s: float) -> Reading:
        """Read the encoders; raise :class:`PlantTimeout` if nothing arrives in time.

        Parameters
        ----------
        timeout_s : float
            How long to wait for the reading, s.

        Returns
        -------
        Reading
        """

    def write(self, tau: np.ndarray) -> None:
        """Command the torques, only after the supervisor has checked them.

        Parameters
        ----------
        tau : numpy.ndarray, shape (2,)
            ``[tau1, tau2]``, N m.
        """

    def enable(self) -> None:
        """Enable the drives."""

    def disable(self) -> None:
        """Zero the outputs and disable the drives (must be safe to call at any time, twice)."""

    def close(self) -> None:
        """Release the connection (after :meth:`disable`)."""
