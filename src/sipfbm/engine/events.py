"""Compiled (numba) event checks on a true or measured state, shared by the simulator and the supervisor.

The codes are :class:`sipfbm.core.stops.StopCode` values (as plain integers inside
compiled code).
"""

from __future__ import annotations

import math

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.kernels import passive_angles
from sipfbm.core.stops import StopCode

_OK = int(StopCode.OK)
_FELL = int(StopCode.FELL)
_NEAR_SINGULAR = int(StopCode.NEAR_SINGULAR)

_jit = _jitcache.njit(nogil=True)


@_jit
def check_events(z, p, branch, fall_limit, singularity_limit, beta):
    """Event code of a state: fell past the tilt limit, or too near a parallel singularity.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State (or measurement), see :mod:`sipfbm.core.state`.
    p : numpy.ndarray
        ``Parameters.as_array()``.
    branch : int
        Assembly branch, +1 or -1.
    fall_limit : float
        Largest ``|phi|``, ``|theta|``, rad.
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|``.
    beta : numpy.ndarray, shape (2,)
        Scratch space for the passive angles.

    Returns
    -------
    int
        ``StopCode.OK``, ``FELL``, ``NEAR_SINGULAR``, or the kernel's ``UNREACHABLE`` / ``SINGULAR``.
    """
    if abs(z[1]) > fall_limit or abs(z[2]) > fall_limit:
        return _FELL
    st = passive_angles(z[0], z[3], p[0], branch, beta)
    if st != _OK:
        return st
    if abs(math.sin(z[3] + beta[1] - z[0] - beta[0])) < singularity_limit:
        return _NEAR_SINGULAR
    return _OK
