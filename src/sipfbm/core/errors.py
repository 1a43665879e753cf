"""Exception types of sipfbm.

Every error the library raises on bad input is one of these; each message names
the offending quantity and its value.
"""

from __future__ import annotations


class SipfbmError(Exception):
    """Base class of every error raised by sipfbm on bad input or bad state."""


class ParameterError(SipfbmError, ValueError):
    """A physical parameter (or a parameter file) is invalid."""


class KinematicsError(SipfbmError, ValueError):
    """Base class of the five-bar kinematics errors."""


class UnreachableError(KinematicsError):
    """A pose or joint configuration cannot be assembled by the five-bar."""


class SingularityError(KinematicsError):
    """A configuration is (numerically) singular for the requested computation."""


class StateError(SipfbmError, ValueError):
    """A state or input array has the wrong shape or non-finite entries."""


class SettingsError(SipfbmError, ValueError):
    """A setting of a computation is invalid: a period, a weight matrix, a branch, an export option.

    ``settings`` names the arguments at fault (empty when the message alone says it), so that a
    caller with other names for them (the CLI's options) can say which.

    Parameters
    ----------
    message : str
        One line naming the setting and its value.
    settings : tuple of str
        The library's names of the settings at fault (kept as ``self.settings``).
    """

    def __init__(self, message: str, settings: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.settings = settings
