"""The optional dependencies of :mod:`sipfbm.viz`, imported only when needed.

``pip install 'sipfbm[viz]'`` brings them: ``mujoco`` (offscreen rendering),
``imageio-ffmpeg`` (MP4; the wheel carries its own ffmpeg) and ``Pillow`` (GIF,
the overlay). The HTML viewer needs none of them.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from sipfbm.core.errors import SipfbmError

#: What to install, said in every missing-dependency message.
INSTALL_HINT = "pip install 'sipfbm[viz]'"
#: Import name -> distribution name of each optional dependency.
PACKAGES = {"mujoco": "mujoco", "imageio_ffmpeg": "imageio-ffmpeg", "PIL": "Pillow"}


class VizError(SipfbmError):
    """A picture or video cannot be made here: a missing package or renderer (the message says which).

    Parameters
    ----------
    message : str
        One line: what is missing and how to get it.
    missing : str or None
        The missing distribution, if that is the reason.

    Attributes
    ----------
    missing : str or None
        The distribution that is missing (``"mujoco"``, ``"imageio-ffmpeg"``, ``"Pillow"``), if that is why.
    """

    def __init__(self, message: str, missing: str | None = None) -> None:
        super().__init__(message)
        self.missing = missing


def require(name: str, purpose: str) -> ModuleType:
    """Import the optional module ``name``, or raise :class:`VizError` saying what to install.

    Parameters
    ----------
    name : str
        Import name, a key of :data:`PACKAGES` (or a submodule of one, ``"PIL.Image"``).
    purpose : str
        What it is needed for, e.g. ``"MP4 output"`` (said in the message).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    VizError
        ``<purpose> needs <package>, which is not installed: pip install 'sipfbm[viz]'``.
    """
    try:
        return importlib.import_module(name)
    except ImportError:
        dist = PACKAGES.get(name.split(".")[0], name.split(".")[0])
        raise VizError(f"{purpose} needs {dist}, which is not installed: {INSTALL_HINT}", dist) from None
