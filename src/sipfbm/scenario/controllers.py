"""The controllers by name: built-in names and a user's ``module:factory``, one registry for every command.

``sipfbm simulate --controller``, ``sipfbm run --controller``, a scenario's ``controller = "..."`` and
``sipfbm benchmark`` all resolve a controller here (:func:`build`).

A factory is called as ``factory(params, dt)`` with the rig the controller is
designed for (:class:`sipfbm.Parameters`, Table 1 by default: the benchmark's
plants are mismatched versions of it, the design is not) and the sample
period ``dt`` (s); it returns a controller: an object with ``reset()`` and
``__call__(t, y) -> tau`` (:class:`sipfbm.control.Controller`). An
:class:`~sipfbm.control.LQRController` runs on the compiled lockstep path;
anything else is called from Python at every sample.

Another module adds a built-in with one line::

    CONTROLLERS["mine"] = my_factory
"""

from __future__ import annotations

import importlib
import os
import sys
from contextlib import contextmanager, redirect_stdout
from typing import Callable, Iterator

from sipfbm.control.controllers import LQRController
from sipfbm.control.design import GAINS, design_controller
from sipfbm.control.plugin import BUILD_LIMIT_S, ControllerError, PluginController, guarded
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters

Factory = Callable[[Parameters, float], object]


def _paper(params: Parameters, dt: float) -> LQRController:
    return design_controller("paper", params, dt)


def _lqr(params: Parameters, dt: float) -> LQRController:
    return design_controller("lqr", params, dt)


def _dlqr(params: Parameters, dt: float) -> LQRController:
    return design_controller("dlqr", params, dt)


def _zero(params: Parameters, dt: float) -> LQRController:
    return design_controller("zero", params, dt)


def _ppo(params: Parameters, dt: float):
    from sipfbm.control.policy import ppo_balance  # the shipped learned policy (NumPy only)

    return ppo_balance(params, dt)


@contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Standard output (the descriptor and ``sys.stdout``) sent to standard error for the block, so that
    a library's banner stays off a command's JSON output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with redirect_stdout(sys.stderr):  # and CasADi's own output, which goes through Python's sys.stdout
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _nmpc(params: Parameters, dt: float):
    from sipfbm.optimal.nmpc import benchmark_factory  # needs CasADi: imported only when asked for

    return benchmark_factory(params, dt)


#: Built-in controllers: name -> factory(params, dt). ``paper``: the printed K; ``lqr``: the continuous
#: LQR of the paper's Q, G designed on ``params`` (applied with a zero-order hold at ``dt``); ``dlqr``:
#: the discrete LQR on the ZOH model at ``dt``; ``zero``: no torque; ``ppo``: the shipped learned policy
#: (:func:`sipfbm.control.policy.ppo_balance`); ``nmpc``: the real-time-iteration NMPC (needs CasADi).
CONTROLLERS: dict[str, Factory] = {"paper": _paper, "lqr": _lqr, "dlqr": _dlqr, "zero": _zero, "ppo": _ppo,
                                   "nmpc": _nmpc}


def factory_of(spec: str) -> Factory:
    """The factory of a built-in name or of ``module:factory`` (imported).

    Parameters
    ----------
    spec : str
        A key of :data:`CONTROLLERS` or ``"package.module:callable"``.

    Returns
    -------
    callable ``(params, dt) -> controller``

    Raises
    ------
    ControllerError
        Unknown name, a module that fails to import, or no such callable in it.
    """
    if not isinstance(spec, str) or not spec:
        raise ControllerError(f"a controller is a name or module:factory, got {spec!r}", ("controller",))
    if ":" not in spec:
        if spec not in CONTROLLERS:
            raise ControllerError(f"unknown controller {spec!r} (built in: {', '.join(CONTROLLERS)}; "
                                  "or give module:factory)", ("controller",))
        return CONTROLLERS[spec]
    module, _, name = spec.partition(":")
    with _stdout_to_stderr():  # a module that prints when imported keeps off the command's output
        mod = guarded(spec, f"cannot import {module!r}", importlib.import_module, module, limit_s=BUILD_LIMIT_S,
                      failed="")
    factory = getattr(mod, name, None)
    if not callable(factory):
        raise ControllerError(f"controller {spec!r}: {module!r} has no callable {name!r}", ("controller",))
    return factory


def build(spec: str, params: Parameters, dt: float):
    """The controller of ``spec`` designed for ``params`` at the period ``dt`` (s), checked.

    Parameters
    ----------
    spec : str
        See :func:`factory_of`.
    params : Parameters
        The rig the controller is designed for.
    dt : float
        Sample period, s.

    Returns
    -------
    object
        A controller (``reset()`` and ``__call__(t, y)``).

    Raises
    ------
    ControllerError
        As :func:`factory_of`, or the factory fails in any way (:func:`sipfbm.control.plugin.guarded`) or
        returns something that is not a controller. A ``module:factory``'s controller is returned
        wrapped in :class:`~sipfbm.control.plugin.PluginController` (its failures are one line too),
        unless it is an :class:`LQRController` (evaluated by the compiled loops).
    """
    factory = factory_of(spec)
    if ":" not in spec:
        return _checked(spec, factory(params, dt))
    with _stdout_to_stderr():
        controller = _checked(spec, guarded(spec, "the factory", factory, params, dt, limit_s=BUILD_LIMIT_S))
    # an LQRController is evaluated by the compiled loops (no plug-in code runs); anything else is guarded
    return controller if is_linear(controller) else PluginController(controller, spec)


def _checked(spec: str, controller):
    if not (callable(controller) and callable(getattr(controller, "reset", None))):
        raise ControllerError(f"controller {spec!r}: the factory returned {type(controller).__name__}, not a "
                              "controller (needs reset() and __call__(t, y) -> tau)", ("controller",))
    return controller


def is_linear(controller) -> bool:
    """True for an :class:`LQRController` whose call is its own: the compiled paths may evaluate it.

    Parameters
    ----------
    controller : object

    Returns
    -------
    bool
    """
    return (isinstance(controller, LQRController) and type(controller).__call__ is LQRController.__call__
            and type(controller).law is LQRController.law)


def choose(gains: str | None = None, controller: str | None = None, default: str | None = None, *,
           plan=None) -> str | None:
    """The one controller spec of a command that takes ``--gains``, ``--controller`` and ``--plan``.

    ``--gains NAME`` is the older spelling of ``--controller NAME`` for the LQR family; naming both is
    refused (even when they agree), so that a command line never carries two answers; a plan runs with
    its own TVLQR, so it is refused with either.

    Parameters
    ----------
    gains : str, optional
        One of :data:`sipfbm.control.design.GAINS`.
    controller : str, optional
        A built-in name or ``module:factory`` (:func:`factory_of`).
    default : str, optional
        The spec when neither is given (e.g. the scenario's).
    plan : object, optional
        A plan (file or object) given too: then neither ``gains`` nor ``controller`` may be.

    Returns
    -------
    str or None

    Raises
    ------
    ControllerError
        Both given (naming ``gains`` and ``controller``), or a plan with either (naming ``plan`` and it).
    """
    if gains is not None and controller is not None:
        raise ControllerError(f"give the gains or the controller, not both (got gains {gains!r} and controller "
                              f"{controller!r}; gains NAME is the same as controller NAME)", ("gains", "controller"))
    if plan is not None and (gains is not None or controller is not None):
        raise ControllerError("a plan runs with TVLQR along it: give no gains or controller with it",
                              ("plan", "gains" if gains is not None else "controller"))
    return controller if controller is not None else (gains if gains is not None else default)


def is_gains(spec: str | None) -> bool:
    """True for a name of the LQR family (:data:`sipfbm.control.design.GAINS`): designed, not built.

    Parameters
    ----------
    spec : str or None

    Returns
    -------
    bool
    """
    return spec in GAINS


def summary_of(controller) -> dict | None:
    """The controller's own ``summary()`` (e.g. NMPC solve times), JSON-ready, or None if it has none.

    Wrappers that keep the controller they wrap as ``controller`` (e.g. an excitation) are looked through.

    Parameters
    ----------
    controller : object

    Returns
    -------
    dict or None
    """
    for _ in range(4):
        method = getattr(controller, "summary", None)
        if callable(method):
            return dict(method())
        controller = getattr(controller, "controller", None) or getattr(controller, "inner", None)
        if controller is None:
            return None
    return None
