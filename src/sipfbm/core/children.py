"""Child processes that die with this one, however it ends (SIGKILL included).

Every process the package starts (ffmpeg for an MP4, the figure painter and its
grandchild, the OpenGL probe, the C compiler of CasADi's code, the workers of
``sipfbm compile``) asks the kernel, first thing, to be killed when its parent
ends: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux. A parent that is killed
(SIGKILL, the OOM killer) cannot clean up, so only the kernel can end its
children; on every other way out the parent reaps them itself (the callers end
and wait for them in ``finally`` and ``__exit__``).

The setting is made in the child, so there is a moment, between the fork and
the ``prctl``, in which the parent may die unnoticed; :func:`die_with_parent`
closes it by checking, after the ``prctl``, that its parent is still the one
that started it (an orphan has been adopted by another process by then).

Two properties of ``PR_SET_PDEATHSIG`` to keep in mind: the signal comes when
the *thread* that started the child ends (start children from a thread that
lives as long as they should: here, always the main thread or a pool's thread
that waits for them), and it is cleared in the child of a ``fork``, so a
grandchild must ask again (the painter's does). Where there is no ``prctl``
(not Linux), nothing is asked and the children end as they did before: when
their pipes to the parent close.

Two kinds of child end otherwise, by design: the simulated rig
(:mod:`sipfbm.realtime.sim.server`) watches its parent itself, because it must first
stop safely and answer for a grace period (a real rig's behaviour), and Dask's
local workers are ended by their nanny when its pipe from the parent closes
(within about 0.2 s of a SIGKILL, measured).
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
from collections.abc import Iterator
from typing import Callable

__all__ = ["die_with_parent", "forked_child", "preexec", "signals_held"]

#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``.
_PR_SET_PDEATHSIG = 1
#: The signals that end a command (:func:`sipfbm.realtime.scheduling.abort_on_signals`): a forked
#: child must not run the parent's handlers of these.
_COMMAND_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})


@functools.lru_cache(maxsize=1)
def libc():
    """The C library (``ctypes.CDLL``, errno kept), loaded once: for ``prctl`` here and ``mlockall`` in the loop.

    Raises
    ------
    OSError
        No C library can be loaded.
    """
    import ctypes
    import ctypes.util

    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


@functools.lru_cache(maxsize=1)
def _prctl():
    """libc's ``prctl``, or None (not Linux, or no libc); looked up once, before any fork."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return libc().prctl
    except (OSError, AttributeError):
        return None


def die_with_parent(parent_pid: int, sig: int = signal.SIGKILL) -> bool:
    """In a child: be sent ``sig`` when the parent ends; end at once if it has ended already.

    Call it first thing in a forked child (or as a ``preexec_fn``, see
    :func:`preexec`). Safe after a fork of a threaded parent: it takes no lock
    and loads nothing (``prctl`` was looked up before the fork, see :func:`preexec`).

    Parameters
    ----------
    parent_pid : int
        The parent's process id, taken before the fork (``os.getpid()`` there).
    sig : int
        The signal the child gets when its parent ends (default SIGKILL).

    Returns
    -------
    bool
        Whether the kernel was asked (False where there is no ``prctl``: not Linux).
    """
    prctl = _prctl()
    if prctl is None or prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return False
    if os.getppid() != parent_pid:  # the parent died before the prctl: nobody will send the signal
        os.kill(os.getpid(), sig)
        os._exit(128 + int(sig))
    return True


def preexec() -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that makes the child die with this process.

    Returns
    -------
    callable or None
        ``die_with_parent`` bound to this process's id; None where there is no
        ``prctl`` (then ``Popen`` keeps its fast path without a ``preexec_fn``).

    Examples
    --------
    >>> import subprocess
    >>> subprocess.run(["true"], preexec_fn=preexec()).returncode
    0
    """
    if _prctl() is None:  # looked up here, in the parent: the child only calls it
        return None
    return functools.partial(die_with_parent, os.getpid())


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back (blocked) in this thread while a child is forked; deliver them after.

    A forked child starts with copies of the parent's Python signal handlers
    (the CLI's raise ``KeyboardInterrupt``: a traceback from a process that
    has nothing to stop); it inherits the block too, so a signal waits until
    :func:`forked_child` has put the child's own handlers in place.
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _COMMAND_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def forked_child(parent_pid: int) -> None:
    """First thing in a forked child (started in :func:`signals_held`): die with the parent, leave it the signals.

    The child is killed when its parent ends (:func:`die_with_parent`);
    SIGINT is ignored (the terminal's Ctrl-C reaches the whole process group,
    and stopping is the parent's decision); SIGTERM ends it at once (how the
    parent ends it); then the signals held since the fork are let through.

    Parameters
    ----------
    parent_pid : int
        The parent's process id, taken before the fork.
    """
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _COMMAND_SIGNALS)
