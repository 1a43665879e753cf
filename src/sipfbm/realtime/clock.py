"""The loop's clock: where "now" comes from and how the loop gives the CPU away.

The runner reads time only through a :class:`Clock`, so that its logic (the
watchdog, overruns, skipped deadlines, the run report) can be tested against a
fake clock that advances only when told to, whatever the load of the machine.
The real loop uses :data:`SYSTEM_CLOCK`: :func:`time.perf_counter_ns` (monotonic,
the finest the OS gives) and :func:`time.sleep`.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """What the loop needs from a clock: a monotonic time in ns, and a sleep."""

    def now_ns(self) -> int:
        """The current time, ns (monotonic; the origin is arbitrary)."""

    def sleep(self, seconds: float) -> None:
        """Give the CPU away for about ``seconds`` s (may return late, never much early).

        Parameters
        ----------
        seconds : float
            How long to sleep, s (non-negative).
        """


class SystemClock:
    """The machine's clock: :func:`time.perf_counter_ns` and :func:`time.sleep`."""

    __slots__ = ()

    def now_ns(self) -> int:
        """:func:`time.perf_counter_ns`, ns."""
        return time.perf_counter_ns()

    def sleep(self, seconds: float) -> None:
        """:func:`time.sleep`.

        Parameters
        ----------
        seconds : float
            How long to sleep, s.
        """
        time.sleep(seconds)

    def __repr__(self) -> str:
        return "SystemClock()"


#: The clock of a real run.
SYSTEM_CLOCK = SystemClock()
