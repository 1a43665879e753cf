"""The live view's hand-over: the loop's sample ring (realtime/ring.py) and the loop's tap.

Deterministic: no wall clock. The ring's reads are checked row by row (each row's time is its sequence
number, so a stale or torn row shows); the writer "racing" the reader is simulated by writing inside the
reader's copy; the loop runs on the fake clock with a reader stuck inside a read.
"""

import threading
import tracemalloc

import numpy as np
import pytest

import sipfbm
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.realtime.ring import SampleRing
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.supervisor import Limits, Supervisor

from .fakes import FakeClock, FakePlant

PARAMS = sipfbm.Parameters()


def put(ring, k):
    """Write sample number ``k``: t = k, y = k + (0..7)/10, tau = (-k, k)."""
    ring.write(float(k), k + np.arange(S.N_STATE) / 10, np.array([-k, k], float))


def assert_rows_are_their_own(samples):
    seq = np.arange(samples.first, samples.end)
    np.testing.assert_array_equal(samples.t, seq)
    np.testing.assert_array_equal(samples.y, seq[:, None] + np.arange(S.N_STATE) / 10)
    np.testing.assert_array_equal(samples.tau, np.stack([-seq, seq], 1))


def test_rows_come_back_in_order_across_the_wrap():
    ring = SampleRing(8)
    cursor, seen = 0, []
    for k in range(30):
        put(ring, k)
        if k % 3 == 2:
            got = ring.read(cursor)
            assert_rows_are_their_own(got)
            assert got.first == cursor and got.lost == 0
            seen += got.t.tolist()
            cursor = got.end
    assert seen == list(range(30)) and ring.seq == 30


def test_a_reader_too_slow_loses_the_oldest_rows_and_is_told_how_many():
    ring = SampleRing(8)
    for k in range(21):
        put(ring, k)
    got = ring.read(3)
    assert_rows_are_their_own(got)
    # rows 3 to 12 are gone; 13's slot is the one the writer fills next (it may be half-written): a ring of
    # capacity 8 hands out at most 7 rows
    assert (got.first, got.end, got.lost) == (14, 21, 11)
    assert len(ring.read(got.end)) == 0 and ring.read(got.end).lost == 0
    part = SampleRing(8)
    for k in range(5):
        put(part, k)
    assert part.read(1, limit=2).t.tolist() == [1.0, 2.0]


class RacingRing(SampleRing):
    """A ring whose writer writes ``during`` more samples while a reader copies (the worst moment)."""

    __slots__ = ("during",)

    def _copy(self, start, end):
        t0, y0, tau0 = super()._copy(start, end)  # half of a reader's work ...
        for _ in range(self.during):
            put(self, self.seq)  # ... the loop moves on ...
        t1, y1, tau1 = super()._copy(start, end)  # ... and the other half: rows mixed from two moments
        half = len(t0) // 2
        return np.r_[t0[:half], t1[half:]], np.r_[y0[:half], y1[half:]], np.r_[tau0[:half], tau1[half:]]


@pytest.mark.parametrize("during", [0, 1, 2, 7, 8, 9, 20])
def test_rows_the_writer_reached_during_a_read_are_dropped_and_no_other(during):
    ring = RacingRing(8)
    ring.during = 0
    for k in range(12):
        put(ring, k)
    ring.during = during
    got = ring.read(4)  # rows 4 to 11 wanted
    assert_rows_are_their_own(got)  # no row is stale or torn
    overwritten = min(8, max(0, 12 + during - 8 - 4))  # rows 4.. whose slots got a newer row
    # the row after the last written one is taken as possibly half-written, so one more may be dropped
    assert got.lost in (overwritten, overwritten + 1) and got.end == 12
    assert got.first == 4 + got.lost


def test_writing_allocates_nothing_that_lasts():
    ring = SampleRing(64)
    y, tau = np.zeros(S.N_STATE), np.zeros(2)
    for k in range(1000):
        ring.write(k * 1e-3, y, tau)
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        for k in range(100_000):
            ring.write(k * 1e-3, y, tau)
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename") if "ring.py" in s.traceback[0].filename)
    assert grown < 1024, f"{grown} bytes kept by 100,000 writes"


@pytest.mark.parametrize("capacity", [1, 0, -5, 2.5, True, "8", 10**8])
def test_a_ring_that_cannot_hold_two_samples_is_refused(capacity):
    with pytest.raises(SettingsError, match="capacity"):
        SampleRing(capacity)


# ------------------------------------------------------------ the loop's tap
def _run(plant, ring=None, controller=lambda t, y: [0.1, -0.2], **kw):
    sup = Supervisor(Limits(), params=PARAMS)
    return run_loop(plant, controller, sup, duration_s=kw.pop("duration_s", 0.05), spin_s=0.0, clock=plant.clock,
                    tap=ring, **kw)


def test_the_tap_gets_every_cycle_as_sent():
    plant = FakePlant(FakeClock())
    ring = SampleRing(128)
    result = _run(plant, ring)
    got = ring.read(0)
    assert result.cycles == 50 and ring.seq == 50 and got.lost == 0
    np.testing.assert_array_equal(got.tau, plant.writes())  # what was written to the plant, in order
    np.testing.assert_allclose(got.t, np.arange(50) * 1e-3, atol=1e-12)  # the readings' times, s
    np.testing.assert_array_equal(got.y[:, :4], np.tile(plant.angles, (50, 1)))


def test_the_tripping_cycle_is_in_the_tap_with_zero_torque():
    plant = FakePlant(FakeClock())
    ring = SampleRing(128)
    result = _run(plant, ring, controller=lambda t, y: [0.1, 0.0] if t < 0.02 else [float('nan'), 0.0])
    assert result.stop_reason != "completed"
    got = ring.read(0)
    assert ring.seq == result.cycles + 1
    np.testing.assert_array_equal(got.tau[-1], [0.0, 0.0])
    np.testing.assert_array_equal(got.tau, plant.writes())


def test_the_loop_does_not_wait_for_a_reader_stuck_inside_a_read():
    """A reader that stops in the middle of its copy (a slow server) changes nothing in the run."""
    entered, release = threading.Event(), threading.Event()

    class StuckRing(SampleRing):
        __slots__ = ()

        def _copy(self, start, end):
            entered.set()
            release.wait(60)  # not a clock: the test lets it go when the run is over
            return super()._copy(start, end)

    ring = StuckRing(16)
    for k in range(10):
        put(ring, k)
    reader_got = []
    reader = threading.Thread(target=lambda: reader_got.append(ring.read(0)), daemon=True)
    reader.start()
    assert entered.wait(60)  # the reader is inside its copy of rows 0-9
    result = _run(FakePlant(FakeClock()), ring, duration_s=0.2)
    untapped = _run(FakePlant(FakeClock()), duration_s=0.2)
    assert reader.is_alive()  # still stuck: the run did not wait for it
    assert result.cycles == 200 and ring.seq == 210
    assert result.summary() == untapped.summary()  # the same figures as a run without a tap
    np.testing.assert_array_equal(result.late_us, untapped.late_us)
    release.set()
    reader.join(60)
    got = reader_got[0]
    assert len(got) == 0 and got.lost == 10  # every row it was copying was overwritten: none handed out stale
