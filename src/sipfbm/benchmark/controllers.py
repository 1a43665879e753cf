"""The controllers a benchmark can score: the registry of :mod:`sipfbm.control.registry`, under its old name.

``sipfbm benchmark``, ``sipfbm simulate --controller`` and ``sipfbm run --controller``
resolve names through the same registry; this module keeps the benchmark's
imports (``from sipfbm.benchmark.controllers import build``) working. A factory is
called as ``factory(params, dt)`` and returns an object with ``reset()`` and
``__call__(t, y) -> tau``; an :class:`~sipfbm.control.LQRController` runs on the
compiled lockstep path, anything else is called from Python at every sample.

Another module adds a built-in with one line (the dict is the registry's own)::

    CONTROLLERS["mine"] = my_factory
"""

from __future__ import annotations

from sipfbm.control.registry import CONTROLLERS, ControllerError, Factory, build, factory_of, is_linear

__all__ = ["CONTROLLERS", "ControllerError", "Factory", "build", "factory_of", "is_linear"]
