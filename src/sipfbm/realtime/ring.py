"""A ring of the loop's samples: written by the 1 kHz loop, read by anyone, without locks.

The loop (one writer) puts each cycle's time, measured state and sent torque into
preallocated arrays at the slot ``seq % capacity`` and then publishes the new count
``seq``; it never waits for a reader, never takes a lock and allocates nothing that
lasts (no array grows, no object the collector tracks). A reader (e.g. the live
view's server thread, :mod:`sipfbm.viz.live`) remembers the count it has read up to,
copies the rows written since, and reads ``seq`` again: a row whose slot the writer
may have reached meanwhile is dropped as torn. A reader that falls more than
``capacity - 1`` samples behind loses the oldest ones and is told how many (the
oldest slot is the one the writer fills next, so a read hands out at most
``capacity - 1`` rows).

Ordering: the writer's stores to the arrays come before its store to ``seq``, and
the reader's loads of ``seq`` bracket its copy. CPython's global interpreter lock
makes these stores visible in program order to other threads; that is what the
scheme relies on (a free-threaded build would need explicit memory barriers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError


@dataclass(frozen=True)
class Samples:
    """Rows read from a :class:`SampleRing`, oldest first.

    Attributes
    ----------
    first : int
        Sequence number of the first row (the loop's sample count when it was written).
    t : numpy.ndarray, shape (n,)
        Time of each sample, s.
    y : numpy.ndarray, shape (n, 8)
        Measured state in the order of :mod:`sipfbm.core.state`, rad and rad/s.
    tau : numpy.ndarray, shape (n, 2)
        Torque sent, N m.
    lost : int
        Samples between the reader's position and ``first`` that were overwritten
        before they could be read (the reader was too slow), or torn during the copy.
    """

    first: int
    t: np.ndarray
    y: np.ndarray
    tau: np.ndarray
    lost: int

    def __len__(self) -> int:
        return len(self.t)

    @property
    def end(self) -> int:
        """Sequence number after the last row: where the next read starts."""
        return self.first + len(self.t)


class SampleRing:
    """Preallocated ring of ``capacity`` samples (t, y, tau); one writer, any number of readers.

    Parameters
    ----------
    capacity : int
        Samples kept (e.g. 4096: about 4 s at 1 kHz), at least 2.

    Attributes
    ----------
    seq : int
        Samples written so far (the next sample's sequence number).
    """

    __slots__ = ("capacity", "t", "y", "tau", "seq")

    def __init__(self, capacity: int = 4096) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or not 2 <= capacity <= 10**7:
            raise SettingsError(f"the ring's capacity must be an integer from 2 to 1e7, got {capacity!r}",
                                ("capacity",))
        self.capacity = capacity
        self.t = np.zeros(capacity)
        self.y = np.zeros((capacity, S.N_STATE))
        self.tau = np.zeros((capacity, S.N_INPUT))
        self.seq = 0

    def write(self, t: float, y: np.ndarray, tau: np.ndarray) -> None:
        """Store one sample (the loop's side: no lock, no wait, nothing kept allocated).

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state, rad and rad/s.
        tau : numpy.ndarray, shape (2,)
            Torque sent, N m.
        """
        k = self.seq
        slot = k % self.capacity
        self.t[slot] = t
        self.y[slot] = y
        self.tau[slot] = tau
        self.seq = k + 1  # published after the row: a reader never takes a row before it is whole

    def read(self, since: int, limit: int | None = None) -> Samples:
        """Copies of the rows written from sequence number ``since`` on (the reader's side).

        Parameters
        ----------
        since : int
            The first sequence number wanted (a previous read's :attr:`Samples.end`, or 0).
        limit : int, optional
            Read at most this many rows (the oldest of those available).

        Returns
        -------
        Samples
            Whole rows only; ``lost`` counts the rows from ``since`` that were
            overwritten before or during the copy.
        """
        end = self.seq
        start = max(int(since), end - self.capacity)
        if limit is not None:
            end = min(end, start + max(0, int(limit)))
        t, y, tau = self._copy(start, end)
        # The writer may have moved on during the copy; row seq_now is possibly half-written in its slot,
        # which is the slot of row seq_now - capacity: every row up to that one may be torn.
        valid = max(start, self.seq - self.capacity + 1)
        drop = min(valid - start, len(t))
        return Samples(first=start + drop, t=t[drop:], y=y[drop:], tau=tau[drop:],
                       lost=max(0, start + drop - int(since)))

    def _copy(self, start: int, end: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows ``start`` to ``end`` (exclusive) as new arrays, in order across the wrap."""
        idx = np.arange(start, max(start, end)) % self.capacity
        return self.t[idx], self.y[idx], self.tau[idx]
