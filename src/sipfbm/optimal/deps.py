"""CasADi, the optional dependency of :mod:`sipfbm.optimal`, imported only when needed, and its solvers' calls."""

from __future__ import annotations

import contextlib
import io
import os
import sys
import threading
from types import ModuleType
from typing import Any

from sipfbm.core.extras import MissingExtraError, install_hint, require

#: What to install, said in the missing-dependency message.
INSTALL_HINT = install_hint("optimal")

#: CasADi (with IPOPT) is not installed: the one error of every extra, under this package's old name.
OptionalDependencyError = MissingExtraError


def require_casadi(purpose: str = "optimal control") -> ModuleType:
    """Import CasADi, or raise :class:`~sipfbm.core.extras.MissingExtraError` naming the extra to install.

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
    MissingExtraError
        ``<purpose> needs CasADi, which is not installed: pip install 'sipfbm[optimal]'``.
    """
    return require("casadi", extra="optimal", purpose=purpose, dist="CasADi")


@contextlib.contextmanager
def native_output_dropped():
    """Standard output of compiled code (file descriptor 1) discarded for the block.

    qpOASES prints its licence notice whenever a QP solver is made, whatever its ``printLevel``:
    on the descriptor, or through Python's ``sys.stdout`` where CasADi routes its output there;
    both are discarded for the block (``sys.stdout`` is flushed first).
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


#: What CasADi writes on stderr when a Ctrl-C interrupted one of its solvers.
_INTERRUPTED = "KeyboardInterruptException"


def call_solver(solver: Any, **args: Any) -> Any:
    """``solver(**args)`` for a CasADi solver, a Ctrl-C during it raised as ``KeyboardInterrupt``.

    CasADi checks for signals while it solves, and turns the ``KeyboardInterrupt``
    of a Ctrl-C (or the CLI's SIGTERM) into a failed solve: a warning line on
    stderr (``CasADi - ... WARNING("KeyboardInterruptException")``) and a status such as
    ``NonIpopt_Exception_Thrown``, so that the caller would report an infeasible
    problem, or fall back and go on, and the interrupt would be lost. Here, in
    the main thread (the only one a signal interrupts), what CasADi writes on
    ``sys.stderr`` during the solve is held back: a solve it says was
    interrupted raises ``KeyboardInterrupt`` (its warning dropped); any other
    message is written out after the solve.

    Parameters
    ----------
    solver : casadi.Function
        An ``nlpsol`` or ``qpsol``.
    **args : Any
        Its inputs (``x0``, ``p``, ``lbx``, ...).

    Returns
    -------
    dict
        The solver's outputs.

    Raises
    ------
    KeyboardInterrupt
        A signal interrupted the solve.
    """
    if threading.current_thread() is not threading.main_thread():
        return solver(**args)
    held = io.StringIO()
    with contextlib.redirect_stderr(held):
        sol = solver(**args)
    said = held.getvalue()
    if _INTERRUPTED in said:
        raise KeyboardInterrupt
    if said:
        sys.stderr.write(said)
    return sol
