"""A fake clock and an in-process plant on it, for the loop's deterministic tests."""

import numpy as np

from sipfbm.core import state as S
from sipfbm.realtime.plant import Reading

#: The upright pendulum at the paper's operating point: q1, phi, theta, q2, rad.
UPRIGHT = S.PAPER_EQUILIBRIUM[:4].copy()


class FakeClock:
    """A clock that moves only when the loop sleeps or a test advances it.

    ``step_ns`` is added at every reading (0: time stands still between sleeps);
    ``oversleep_ns`` is added to the next sleep only (a stall), ``jitter_ns`` to
    every sleep (a slow wake-up).
    """

    def __init__(self, start_ns=7 * 10**12, step_ns=0, jitter_ns=0):
        self.t = start_ns
        self.step_ns = step_ns
        self.jitter_ns = jitter_ns
        self.oversleep_ns = 0
        self.sleeps = []

    def now_ns(self):
        self.t += self.step_ns
        return self.t

    def sleep(self, seconds):
        assert seconds >= 0
        self.sleeps.append(seconds)
        self.t += round(seconds * 1e9) + self.jitter_ns + self.oversleep_ns
        self.oversleep_ns = 0

    def advance(self, seconds):
        self.t += round(seconds * 1e9)


class FakePlant:
    """An in-process plant on the fake clock, holding the pendulum at ``angles``; it records every call.

    ``on_read(plant, n, timeout_s)`` runs at each read (n from 1) before the
    answer: it may advance the clock, change the angles, or raise.
    """

    def __init__(self, clock, angles=UPRIGHT, on_read=None):
        self.clock = clock
        self.angles = np.array(angles, dtype=float)
        self.on_read = on_read
        self.calls = []
        self.reads = 0
        self.tau = np.zeros(2)  # the torque the drives hold
        self.enabled = False
        self.t_enable = clock.t
        self.write_error = None  # raise this at the next write

    def open(self):
        self.calls.append(("open",))

    def enable(self):
        self.calls.append(("enable",))
        self.enabled = True
        self.t_enable = self.clock.t

    def read(self, timeout_s):
        self.reads += 1
        self.calls.append(("read",))
        if self.on_read is not None:
            self.on_read(self, self.reads, timeout_s)
        return Reading(self.clock.t - self.t_enable, self.angles.copy(), self.reads)

    def write(self, tau):
        self.calls.append(("write", np.array(tau, dtype=float)))
        if self.write_error is not None:
            raise self.write_error
        if self.enabled:
            self.tau = np.array(tau, dtype=float)

    def disable(self):
        self.calls.append(("disable",))
        self.tau = np.zeros(2)
        self.enabled = False

    def close(self):
        self.calls.append(("close",))

    def kinds(self):
        return [c[0] for c in self.calls]

    def writes(self):
        return np.array([c[1] for c in self.calls if c[0] == "write"]).reshape(-1, 2)
