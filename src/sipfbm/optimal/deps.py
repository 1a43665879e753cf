"""CasADi, the optional dependency of :mod:`sipfbm.optimal`, imported only when needed."""

from __future__ import annotations

import importlib
from types import ModuleType

from ..errors import SipfbmError

#: What to install, said in the missing-dependency message.
INSTALL_HINT = "pip install 'sipfbm[optimal]'"


class OptionalDependencyError(SipfbmError):
    """CasADi (with IPOPT) is not installed; the message says how to get it."""


def require_casadi(purpose: str = "optimal control") -> ModuleType:
    """Import CasADi, or raise :class:`OptionalDependencyError` naming the extra to install.

    Parameters
    ----------
    purpose : str
        What it is needed for (said in the message).

    Returns
    -------
    module
        ``casadi``.

    Raises
    ------
    OptionalDependencyError
        ``<purpose> needs CasADi, which is not installed: pip install 'sipfbm[optimal]'``.
    """
    try:
        return importlib.import_module("casadi")
    except ImportError:
        raise OptionalDependencyError(f"{purpose} needs CasADi, which is not installed: {INSTALL_HINT}") from None
