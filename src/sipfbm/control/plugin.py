"""A user's controller (``package.module:factory``) kept from taking a command down with it.

Whatever a plug-in does -- raise, call ``sys.exit``, recurse without end, run out of
memory, print, or never return -- the command reports it in one line naming the
controller, what happened and where in the user's own file, and stops as it would on any
controller failure (a simulation ends, the real-time loop zeroes its outputs and disables
the drives). The full traceback is the exception's ``__cause__`` (the CLI prints it when
``SIPFBM_DEBUG=1``).

* :func:`guarded` runs one call of the plug-in (its import, its factory, ``reset``, a
  control step) under these rules: its prints go to standard error (standard output is the
  command's, e.g. its ``--json``), and in the main thread a call that lasts longer than
  ``limit_s`` is interrupted (``SIGALRM``; a call in another thread runs without a limit).
* :class:`PluginController` wraps a plug-in's controller so that every ``reset`` and call
  goes through :func:`guarded`; other attributes are the controller's own.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
from contextlib import contextmanager, redirect_stdout
from typing import Any, Callable, Iterator

from sipfbm.core.errors import SettingsError

#: A plug-in call that lasts longer than this is interrupted (main thread only), s.
CALL_LIMIT_S = 10.0
#: Import and factory calls may take longer (a solver is built), s.
BUILD_LIMIT_S = 300.0


class ControllerError(SettingsError):
    """A controller name that is not built in, a ``module:factory`` that fails, or a result that is no controller.

    Parameters
    ----------
    message : str
        One line naming what is wrong.
    settings : tuple of str
        The settings at fault (as :class:`sipfbm.core.errors.SettingsError`).
    """


class _TooLong(BaseException):
    """Raised into a plug-in call that outlived its limit (a BaseException: the plug-in's ``except Exception``
    does not swallow it)."""


def where(exc: BaseException) -> str:
    """``" (at FILE:LINE)"`` of the deepest frame of ``exc``'s traceback outside sipfbm and the installed
    libraries (the user's own code), else of the deepest frame; empty without a traceback.

    Parameters
    ----------
    exc : BaseException
    """
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return ""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    libraries = tuple({os.path.dirname(os.__file__), sys.prefix, sys.base_prefix, package})
    own = [f for f in frames if not os.path.abspath(f.filename).startswith(libraries)]
    frame = (own or frames)[-1]
    return f" (at {frame.filename}:{frame.lineno})"


@contextmanager
def _time_limit(limit_s: float | None) -> Iterator[None]:
    """Interrupt the block after ``limit_s`` s with :class:`_TooLong` (main thread, no other timer set)."""
    if limit_s is None or threading.current_thread() is not threading.main_thread() \
            or signal.getitimer(signal.ITIMER_REAL)[0] > 0.0:
        yield
        return

    def expire(signum, frame):
        raise _TooLong

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def guarded(spec: str, what: str, fn: Callable, *args: Any, limit_s: float | None = CALL_LIMIT_S,
            failed: str = " failed") -> Any:
    """``fn(*args)``, a call into the plug-in ``spec``, with any way it fails turned into a ControllerError.

    Parameters
    ----------
    spec : str
        The plug-in, ``package.module:factory`` (named in the message).
    what : str
        The call, for the message (``"the factory"``, ``"reset()"``, ``"the call at t = 0.5 s"``;
        "failed: ..." follows it).
    fn : callable
    *args : tuple
        Its arguments.
    limit_s : float or None
        Longest the call may last (main thread only), s; None: no limit.
    failed : str
        What follows ``what`` in the message before the error (``" failed"``; ``""`` after
        ``"cannot import 'm'"``).

    Returns
    -------
    What ``fn`` returned.

    Raises
    ------
    ControllerError
        ``controller 'm:f': reset() failed: ZeroDivisionError: division by zero (at /home/u/m.py:12)``;
        also for ``sys.exit``, recursion, memory and the time limit. sipfbm's own errors (SettingsError,
        StateError, ...) raised by the plug-in pass unchanged. Ctrl-C (KeyboardInterrupt) passes too.
    """
    from sipfbm.core.errors import SipfbmError

    try:
        with redirect_stdout(sys.stderr), _time_limit(limit_s):
            return fn(*args)
    except (SipfbmError, KeyboardInterrupt):
        raise
    except _TooLong:
        raise ControllerError(f"controller {spec!r}: {what} did not return within {limit_s:g} s; stopped",
                              ("controller",)) from None
    except SystemExit as exc:
        raise ControllerError(f"controller {spec!r}: {what}{failed}: it called sys.exit({exc.code!r}){where(exc)}",
                              ("controller",)) from exc
    except MemoryError as exc:
        raise ControllerError(f"controller {spec!r}: {what}{failed}: MemoryError (out of memory){where(exc)}",
                              ("controller",)) from exc
    except BaseException as exc:  # noqa: BLE001 - a user's code may fail in any way: one line naming it
        detail = " ".join(str(exc).split())[:200]
        raise ControllerError(f"controller {spec!r}: {what}{failed}: {type(exc).__name__}"
                              f"{': ' + detail if detail else ''}{where(exc)}", ("controller",)) from exc


class PluginController:
    """A plug-in's controller whose ``reset`` and calls go through :func:`guarded`.

    Parameters
    ----------
    inner : object
        The controller the factory returned (``reset()`` and ``__call__(t, y)``).
    spec : str
        ``package.module:factory``.
    limit_s : float, optional
        Longest one call may last (main thread), s; default :data:`CALL_LIMIT_S` when the wrapper is made.

    Attributes
    ----------
    controller : object
        ``inner`` (a summary or a wrapper looks through to it).
    """

    def __init__(self, inner: Any, spec: str, limit_s: float | None = None) -> None:
        self.controller, self.spec = inner, spec
        self.limit_s = CALL_LIMIT_S if limit_s is None else limit_s

    def reset(self) -> None:
        """The plug-in's ``reset()``, guarded."""
        guarded(self.spec, "reset()", self.controller.reset, limit_s=self.limit_s)

    def __call__(self, t: float, y):
        """The plug-in's torque ``(2,)``, N m, at time ``t`` (s) for the measured state ``y`` (8,), guarded."""
        return guarded(self.spec, f"the call at t = {t:.6g} s", self.controller, t, y, limit_s=self.limit_s)

    def __getattr__(self, name: str) -> Any:
        if name == "controller":  # not yet set (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.controller, name)

    def __repr__(self) -> str:
        return f"PluginController({self.spec!r})"
