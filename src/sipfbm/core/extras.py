"""Optional dependencies: imported when a feature needs them, else one error saying which extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from sipfbm.core.errors import SipfbmError


class MissingExtraError(SipfbmError, ImportError):
    """A feature needs a package of an extra that is not installed; the message says what to install.

    Parameters
    ----------
    message : str
        One line: what needs what, and the ``pip install`` that brings it.
    missing : str or None
        The missing distribution.

    Attributes
    ----------
    missing : str or None
        The missing distribution (``"casadi"``, ``"mujoco"``, ...).
    """

    def __init__(self, message: str, missing: str | None = None) -> None:
        super().__init__(message)
        self.missing = missing


def install_hint(extra: str) -> str:
    """The command that installs ``extra``.

    Parameters
    ----------
    extra : str
        The extra's name (``"optimal"``, ``"viz"``, ``"rl"``, ``"distributed"``, ``"symbolic"``).

    Returns
    -------
    str
        ``pip install 'sipfbm[<extra>]'``.
    """
    return f"pip install 'sipfbm[{extra}]'"


def missing_message(purpose: str, dist: str, extra: str) -> str:
    """The one message of a missing extra.

    Parameters
    ----------
    purpose : str
        What needs the package.
    dist : str
        The missing distribution.
    extra : str
        The extra that brings it.

    Returns
    -------
    str
        ``<purpose> needs <dist>, which is not installed: pip install 'sipfbm[<extra>]'``.
    """
    return f"{purpose} needs {dist}, which is not installed: {install_hint(extra)}"


def require(name: str, *, extra: str, purpose: str, dist: str | None = None) -> ModuleType:
    """Import the optional module ``name``, or raise :class:`MissingExtraError` naming the extra.

    Parameters
    ----------
    name : str
        Import name (``"casadi"``, ``"PIL.Image"``).
    extra : str
        The extra that brings it.
    purpose : str
        What it is needed for (said in the message).
    dist : str, optional
        The distribution's name as the user knows it (default the import name's first part).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingExtraError
        ``<purpose> needs <dist>, which is not installed: pip install 'sipfbm[<extra>]'``.
    """
    try:
        return importlib.import_module(name)
    except ImportError:
        dist = dist or name.split(".")[0]
        raise MissingExtraError(missing_message(purpose, dist, extra), dist) from None
