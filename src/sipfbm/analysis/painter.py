"""Drawing a run's figures to PNG, here or in a helper process started before the run.

Importing matplotlib and drawing the four figures of a run cost about as much as
the rest of ``sipfbm simulate`` together. A :class:`Painter` started before the
run forks a child that imports matplotlib while the parent computes; when the
run is done, the child draws its figures (half of them in a grandchild, so both
cores draw) and sends back the PNG bytes. The parent writes them itself, with
the rest of the run's files (:class:`sipfbm.core.outputs.Staged`), so what reaches
the disk and when is unchanged: the painter only moves CPU work.

The painter is an optimisation and never a condition: where ``fork`` is not
available (not POSIX), where it fails, or where the child dies or answers with
anything but PNG bytes, :meth:`Painter.draw` draws in this process
(:func:`png_figures`), and the figures are the same bytes (tested).

The child never outlives its parent: the kernel kills it (and its grandchild)
when the parent ends, SIGKILL included (:func:`sipfbm.core.children.die_with_parent`);
it is a daemon process, terminated at the parent's exit, ended at once when the
``with`` block of its :class:`Painter` ends on an exception (Ctrl-C), and it waits
on its pipe from the parent, which a parent that exits or dies closes. Signals are
the parent's to handle: the child ignores SIGINT (the terminal's Ctrl-C reaches the
whole process group) and dies on SIGTERM.
"""

from __future__ import annotations

import io
import multiprocessing
import os
import pickle
from typing import Any

from sipfbm.core.children import forked_child, signals_held

__all__ = ["ANSWER_TIMEOUT", "Painter", "png_figures"]

#: How long :meth:`Painter.draw` waits for the child's figures before drawing them itself, s
#: (drawing takes well under a second; this is only a bound on a child that hangs).
ANSWER_TIMEOUT = 60.0


def png_figures(run: Any, title: str | None = None, keys: tuple[str, ...] | None = None) -> dict[str, bytes]:
    """The figures of a run (:func:`sipfbm.analysis.plots.figures`) as PNG bytes.

    Parameters
    ----------
    run : Trajectory
        Any :class:`sipfbm.analysis.plots.PlottableRun`.
    title : str, optional
        Put in front of each figure's title.
    keys : tuple of str, optional
        Only these figures (keys of :func:`sipfbm.analysis.plots.figure_keys`); default all.

    Returns
    -------
    dict of str to bytes
        PNG bytes by figure key, in :func:`sipfbm.analysis.plots.figure_keys` order.
    """
    from sipfbm.analysis import plots

    out = {}
    for key, fig in plots.figures(run, title=title, keys=keys).items():
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=plots.DPI)
        out[key] = buffer.getvalue()
    return out


def _draw_halves(run: Any, title: str | None) -> dict[str, bytes]:
    """:func:`png_figures`, the second half of the figures drawn in a forked grandchild.

    (A daemonic :mod:`multiprocessing` child may not start processes of its own:
    the grandchild is a bare ``os.fork`` that writes its pickled answer to a pipe
    and leaves with ``os._exit``.)
    """
    from sipfbm.analysis import plots

    keys = tuple(plots.figure_keys(run))
    first, second = keys[: (len(keys) + 1) // 2], keys[(len(keys) + 1) // 2:]
    read_end, write_end = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the grandchild
        status = 1
        try:
            forked_child(parent)
            os.close(read_end)
            with os.fdopen(write_end, "wb") as fh:
                pickle.dump(png_figures(run, title, second), fh)
            status = 0
        finally:
            os._exit(status)
    os.close(write_end)
    drawn = png_figures(run, title, first)
    with os.fdopen(read_end, "rb") as fh:
        try:
            other = pickle.load(fh)
        except Exception:  # noqa: BLE001  (the grandchild failed: draw its half here)
            other = None
    os.waitpid(pid, 0)
    if not _is_png_dict(other, second):
        other = png_figures(run, title, second)
    return {key: (drawn | other)[key] for key in keys}


def _serve(conn, parent_end, parent_pid: int) -> None:
    """The child: import matplotlib at once, then draw the one run it is sent.

    ``parent_end`` is the parent's end of the pipe, which a forked child holds
    too: closed here, so that the parent's closing it is an end of file here.
    ``parent_pid`` is the parent's process id: the child dies with it.
    """
    forked_child(parent_pid)
    parent_end.close()
    import matplotlib.figure  # noqa: F401  (the point: imported while the parent computes)
    import matplotlib.backends.backend_agg  # noqa: F401

    try:
        job = conn.recv()
    except (EOFError, OSError):  # the parent went away without a run
        return
    try:
        answer: Any = _draw_halves(*job)
    except Exception as exc:  # noqa: BLE001  (reported to the parent, which then draws itself)
        answer = f"{type(exc).__name__}: {exc}"
    try:
        conn.send(answer)
    except OSError:  # the parent is gone (or stopped waiting): nobody to answer
        pass
    finally:
        conn.close()


def _is_png_dict(value: Any, keys) -> bool:
    return (isinstance(value, dict) and set(value) == set(keys)
            and all(isinstance(v, bytes) and v.startswith(b"\x89PNG") for v in value.values()))


class Painter:
    """Draws one run's figures, in a child process started now (where it can be).

    Parameters
    ----------
    enabled : bool
        Start the child; False draws in this process (also the case where
        ``os.fork`` does not exist).

    Examples
    --------
    >>> painter = Painter()          # doctest: +SKIP
    >>> traj = simulate(...)         # matplotlib is imported meanwhile
    >>> pngs = painter.draw(traj)    # {key: PNG bytes}
    """

    def __init__(self, enabled: bool = True) -> None:
        self._conn = self._child = None
        #: Whether the last :meth:`draw` got its figures from the child (else they were drawn here).
        self.answered = False
        if not (enabled and hasattr(os, "fork")):
            return
        try:
            ctx = multiprocessing.get_context("fork")
            self._conn, child_end = ctx.Pipe()
            self._child = ctx.Process(target=_serve, args=(child_end, self._conn, os.getpid()), daemon=True,
                                      name="sipfbm-painter")
            with signals_held():  # until the child has its own handlers (forked_child)
                self._child.start()
            child_end.close()
        except (OSError, ValueError):
            self.close()

    @property
    def forked(self) -> bool:
        """Whether a child was started (and not yet closed)."""
        return self._child is not None

    def draw(self, run: Any, title: str | None = None) -> dict[str, bytes]:
        """The run's figures as PNG bytes (:func:`png_figures`), from the child if it answers.

        Parameters
        ----------
        run : Trajectory
        title : str, optional

        Returns
        -------
        dict of str to bytes
        """
        from sipfbm.analysis import plots

        keys = tuple(plots.figure_keys(run))
        result = None
        if self._child is not None:
            try:
                self._conn.send((run, title))
                if self._conn.poll(ANSWER_TIMEOUT):
                    result = self._conn.recv()
            except Exception:  # noqa: BLE001  (a run that cannot be pickled, a child gone: draw here)
                result = None
        self.close()
        self.answered = _is_png_dict(result, keys)
        return result if self.answered else png_figures(run, title)

    def close(self, *, at_once: bool = False) -> None:
        """End the child (if any) and reap it; idempotent.

        Parameters
        ----------
        at_once : bool
            Terminate the child now rather than let it finish what it draws
            (the caller is giving up, e.g. on Ctrl-C).
        """
        if self._conn is not None:
            self._conn.close()
        if self._child is not None:
            self._child.join(timeout=0.0 if at_once else 5.0)
            if self._child.is_alive():
                self._child.terminate()
                self._child.join()
        self._conn = self._child = None

    def __enter__(self) -> "Painter":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        self.close(at_once=kind is not None)
