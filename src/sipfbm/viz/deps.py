"""The optional dependencies of :mod:`sipfbm.viz`, imported only when needed.

``pip install 'sipfbm[viz]'`` brings them: ``mujoco`` (offscreen rendering),
``imageio-ffmpeg`` (MP4; the wheel carries its own ffmpeg) and ``Pillow`` (GIF,
the overlay). The HTML viewer needs none of them.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

from sipfbm.core import extras
from sipfbm.core.errors import SipfbmError
from sipfbm.core.extras import MissingExtraError, install_hint, missing_message

#: What to install, said in every missing-dependency message.
INSTALL_HINT = install_hint("viz")
#: Import name -> distribution name of each optional dependency.
PACKAGES = {"mujoco": "mujoco", "imageio_ffmpeg": "imageio-ffmpeg", "PIL": "Pillow"}


class VizError(SipfbmError):
    """A picture or video cannot be made here: a missing package or renderer (the message says which).

    A missing package raises the subclass :class:`MissingVizPackage`.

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


class MissingVizPackage(VizError, MissingExtraError):
    """A package of the ``[viz]`` extra is not installed: a :class:`VizError` and a ``MissingExtraError``.

    Code that catches :class:`VizError` (any reason a picture cannot be made) and code that catches
    :class:`~sipfbm.core.extras.MissingExtraError` (the one error of every extra) both catch it.

    Parameters
    ----------
    message : str
        One line: what needs what, and ``pip install 'sipfbm[viz]'``.
    missing : str or None
        The missing distribution (``"mujoco"``, ``"imageio-ffmpeg"``, ``"Pillow"``).
    """


def require(name: str, purpose: str) -> ModuleType:
    """Import the optional module ``name``, or raise :class:`MissingVizPackage` saying what to install.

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
    MissingVizPackage
        ``<purpose> needs <package>, which is not installed: pip install 'sipfbm[viz]'`` (a :class:`VizError`
        and a :class:`~sipfbm.core.extras.MissingExtraError`).
    """
    dist = PACKAGES.get(name.split(".")[0], name.split(".")[0])
    try:
        return extras.require(name, extra="viz", purpose=purpose, dist=dist)
    except MissingExtraError as exc:
        raise MissingVizPackage(str(exc), exc.missing) from None


def check_installed(name: str, purpose: str) -> None:
    """Raise :class:`MissingVizPackage` if the optional module ``name`` is not installed, without importing it.

    For a module whose import must wait (``mujoco`` reads ``MUJOCO_GL`` when imported).

    Parameters
    ----------
    name : str
        Import name, a key of :data:`PACKAGES`.
    purpose : str
        What it is needed for (said in the message).

    Raises
    ------
    MissingVizPackage
        ``<purpose> needs <package>, which is not installed: pip install 'sipfbm[viz]'``.
    """
    top = name.split(".")[0]
    if sys.modules.get(top) is not None:
        return
    try:
        found = top not in sys.modules and importlib.util.find_spec(top) is not None  # None in sys.modules: hidden
    except (ImportError, ValueError):
        found = False
    if not found:
        dist = PACKAGES.get(top, top)
        raise MissingVizPackage(missing_message(purpose, dist, "viz"), dist)
