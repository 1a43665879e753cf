"""Slow controllers beside the 1 kHz loop (sipfbm.realtime.multirate).

The handoff is tested by interleaving a reader and a writer at chosen points
(deterministic), then by a writer that tears its own records on purpose in a
thread and in a forked process (a broken seqlock lets a reader see one at
once). The fast law's staleness and failure logic runs on the readings' time:
against the fake clock (tests/realtime/fakes.py) with the inline worker, every
count is exact. What needs the real machine (a worker process beside the
simulated rig, the CLI with the NMPC) is decided over ``in_one_of`` attempts.
"""

import json
import math
import multiprocessing
import subprocess
import sys
import threading
import types

import numpy as np
import pytest

import sipfbm
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.realtime import multirate
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.multirate import MultiRate, SeqlockBuffer, slow_period
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.supervisor import Limits, Supervisor

from .fakes import FakeClock, FakePlant
from .test_runtime import PATIENT, Z0, in_one_of

PARAMS = sipfbm.Parameters()


class Slow:
    """A slow controller: declares a 10 ms period (as NMPCOptions does), records its calls, answers ``answer(n)``."""

    def __init__(self, answer=lambda n, t, y: np.array([0.05, -0.05]), period=0.01):
        self.options = types.SimpleNamespace(period=period, tau_limit=1.0)
        self.answer = answer
        self.calls = []
        self.resets = 0

    def reset(self):
        self.resets += 1
        self.calls.clear()

    def __call__(self, t, y):
        self.calls.append((t, np.array(y)))
        return self.answer(len(self.calls), t, y)


def raising(n, t, y):
    raise RuntimeError(f"solve {n} diverged")


def lqr_law(host, y):
    return np.clip(-host.K @ (np.asarray(y) - host.z_eq), -host.tau_limit, host.tau_limit)


# ------------------------------------------------------------ the handoff
class Interleaved(SeqlockBuffer):
    """A buffer whose copies run ``during_store`` / ``during_load`` half-way through (a reader or writer
    interleaved at the worst point)."""

    during_store = during_load = None

    def _store(self, row, values):
        half = len(values) // 2
        row[1:1 + half] = values[:half]
        if self.during_store is not None:
            self.during_store()
        row[1 + half:] = values[half:]

    def _load(self, row, out):
        half = self.width // 2
        out[:half] = row[1:1 + half]
        if self.during_load is not None:
            hook, self.during_load = self.during_load, None  # once
            hook()
        out[half:] = row[1 + half:]


def test_nothing_is_read_before_the_first_record():
    buf = SeqlockBuffer(3)
    out = np.full(3, 7.0)
    assert not buf.read(out)
    np.testing.assert_array_equal(out, [7.0, 7.0, 7.0])


def test_a_read_half_way_through_a_write_gets_the_previous_record_whole():
    buf = Interleaved(6)
    buf.write(np.full(6, 1.0))
    seen = []

    def read_now():
        out = np.zeros(6)
        assert buf.read(out)
        seen.append(out.copy())

    buf.during_store = read_now
    buf.write(np.full(6, 2.0))  # the reader runs with record 2 half-written
    buf.write(np.full(6, 3.0))  # and with record 3 half-written over record 1's slot
    np.testing.assert_array_equal(seen, [np.full(6, 1.0), np.full(6, 2.0)])
    out = np.zeros(6)
    assert buf.read(out)
    np.testing.assert_array_equal(out, np.full(6, 3.0))


def test_a_read_overtaken_by_two_writes_retries_and_returns_the_newest_record_whole():
    buf = Interleaved(6)
    buf.write(np.full(6, 1.0))
    # during the reader's copy of record 1, the writer publishes 2 (the other slot) and 3 (over record 1's slot)
    buf.during_load = lambda: (buf.write(np.full(6, 2.0)), buf.write(np.full(6, 3.0)))
    out = np.zeros(6)
    assert buf.read(out)
    np.testing.assert_array_equal(out, np.full(6, 3.0))
    assert buf.retries == 1


class Tearing(SeqlockBuffer):
    """Writes a record one element at a time, in Python: another thread or process can run between elements."""

    def _store(self, row, values):
        for i, v in enumerate(values):
            row[1 + i] = v


def _check_snapshots(buf, seconds=30.0):
    """Read until the writer has been caught mid-record 50 times (or ``seconds`` pass): every record read must
    be uniform (one write's values). Returns the records read and the torn ones."""
    import time

    out, torn, got = np.zeros(buf.width), [], 0
    end = time.monotonic() + seconds
    while (buf.retries < 50 or got < 1000) and time.monotonic() < end:
        if buf.read(out):
            got += 1
            if not np.all(out == out[0]):
                torn.append(out.copy())
    return got, torn


def test_a_reader_thread_never_sees_a_torn_record():
    buf = Tearing(64)
    stop = threading.Event()

    def writer():
        n = 0
        while not stop.is_set():
            n += 1
            buf.write(np.full(64, float(n)))

    previous = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can: inside the writes
    thread = threading.Thread(target=writer)
    thread.start()
    try:
        got, torn = _check_snapshots(buf)
    finally:
        stop.set()
        thread.join()
        sys.setswitchinterval(previous)
    assert not torn, torn[:3]
    assert buf.retries >= 50 and got >= 1000, "the writer was never caught mid-record: the test did not test"


def _tear_forever(buf):  # in the child
    n = 0
    while True:
        n += 1
        buf.write(np.full(buf.width, float(n)))


def test_a_reader_never_sees_a_torn_record_from_a_writer_process():
    storage = multirate._shared_storage(SeqlockBuffer.size(64), True)
    buf = Tearing(64, storage)
    child = multiprocessing.get_context("fork").Process(target=_tear_forever, args=(buf,), daemon=True)
    child.start()
    try:
        got, torn = _check_snapshots(buf)
    finally:
        child.kill()
        child.join()
    assert not torn, torn[:3]
    assert buf.retries >= 50 and got >= 1000, "the writer was never caught mid-record: the test did not test"


def test_a_buffer_refuses_storage_too_small():
    with pytest.raises(SettingsError):
        SeqlockBuffer(8, np.zeros(5))
    with pytest.raises(SettingsError):
        SeqlockBuffer(0)


# ------------------------------------------------------------ which controllers are slow
def test_slow_controllers_are_found_by_their_declared_period():
    assert slow_period(Slow(), 1e-3) == 0.01
    assert slow_period(Slow(period=1e-3), 1e-3) is None  # every sample: runs in the cycle
    assert slow_period(types.SimpleNamespace(control_period=0.005), 1e-3) == 0.005
    assert slow_period(sipfbm.LQRController(sipfbm.PAPER_K), 1e-3) is None
    assert slow_period(types.SimpleNamespace(control_period=True), 1e-3) is None
    assert slow_period(types.SimpleNamespace(control_period=float("nan")), 1e-3) is None
    with pytest.raises(SettingsError, match="period"):
        MultiRate(sipfbm.LQRController(sipfbm.PAPER_K), PARAMS, 1e-3)
    with pytest.raises(SettingsError, match="worker"):
        MultiRate(Slow(), PARAMS, 1e-3, worker="fiber")
    for bad in (0.0, float("nan"), 5.0):
        with pytest.raises(SettingsError, match="stale_s"):
            MultiRate(Slow(), PARAMS, 1e-3, stale_s=bad)


def test_the_fast_law_uses_the_packages_discrete_lqr_at_the_loop_period():
    host = MultiRate(Slow(), PARAMS, 1e-3, worker="inline")
    design = sipfbm.dlqr(*sipfbm.SIPFBM(PARAMS).linearize(), 1e-3)
    np.testing.assert_array_equal(host.K, design.K)


# ------------------------------------------------------------ the fast law
def tilted(phi_deg=1.0):
    y = S.PAPER_EQUILIBRIUM.copy()
    y[S.PHI] = math.radians(phi_deg)
    return y


def test_a_fresh_update_is_corrected_around_its_prediction_and_a_stale_one_falls_back_to_lqr():
    slow = Slow()
    host = MultiRate(slow, PARAMS, 1e-3, worker="inline", tau_limit=1.0)
    y_k = tilted(1.0)
    host(0.0, y_k)  # hands y_k over; the inline worker solves at once
    assert len(slow.calls) == 1 and host.summary()["updates"] == 1
    y = tilted(1.5)
    j = 29  # 29 ms after y_k: still fresh (the bound is 3 periods, 30 ms)
    Ad, Bd = host.design.A, host.design.B
    e = y_k - host.z_eq
    for _ in range(j):
        e = Ad @ e + Bd @ np.array([0.05, -0.05])
    expected = np.clip(np.array([0.05, -0.05]) - host.K @ (y - host.z_eq - e), -1.0, 1.0)
    np.testing.assert_allclose(host.law(j * 1e-3, y), expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(host.law(0.031, y), lqr_law(host, y), rtol=0, atol=0)  # 31 ms: stale
    s = host.summary()
    assert (s["applied_cycles"], s["stale_cycles"], s["fallback_cycles"], s["updates_used"]) == (2, 1, 1, 1)
    assert s["max_age_ms"] == pytest.approx(29.0)


def run(plant, controller, **kw):
    kw.setdefault("duration_s", 0.1)
    return run_loop(plant, controller, Supervisor(Limits(), params=PARAMS), clock=plant.clock, spin_s=0.0, **kw)


def test_stale_updates_fall_back_to_lqr_in_the_loop_and_are_counted_in_the_summary(tmp_path):
    """Updates every 10 ms, stale after 5 ms: of each period's 10 cycles, ages 6-9 ms run the LQR law."""
    slow = Slow()
    host = MultiRate(slow, PARAMS, 1e-3, worker="inline", stale_s=0.0055, tau_limit=1.0)
    plant = FakePlant(FakeClock(), angles=tilted(2.0)[:4])
    result = run(plant, host, log=LogWriter(tmp_path / "r.csv"))
    assert result.stop_reason == "completed" and result.cycles == 100
    s = json.loads(json.dumps(result.summary()))["slow_controller"]
    assert (s["requests"], s["updates"], s["failures"], s["updates_used"]) == (10, 10, 0, 10)
    assert (s["applied_cycles"], s["stale_cycles"], s["fallback_cycles"]) == (60, 40, 40)
    assert s["worker"] == "inline" and slow.resets == 1  # reset once before the run
    data = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    ages, cmd = np.round(data[:, 0] * 1e3) % 10, data[:, 11:13]
    law = lqr_law(host, tilted(2.0))
    stale = ages > 5.5
    assert stale.sum() == 40
    np.testing.assert_allclose(cmd[stale], np.tile(law, (40, 1)), atol=1e-8)  # the log's 9 digits
    assert np.all(np.abs(cmd[~stale] - law).max(axis=1) > 1e-3)  # the fresh ones: u* corrected, not LQR


def test_a_raising_slow_controller_is_counted_and_the_loop_runs_on_lqr():
    slow = Slow(raising)
    host = MultiRate(slow, PARAMS, 1e-3, worker="inline", tau_limit=1.0)
    plant = FakePlant(FakeClock(), angles=tilted(2.0)[:4])
    result = run(plant, host)
    assert result.stop_reason == "completed" and result.cycles == 100
    s = result.summary()["slow_controller"]
    assert (s["requests"], s["failures"], s["updates"], s["applied_cycles"], s["fallback_cycles"]) == (
        10, 10, 0, 0, 100)
    assert s["last_failure"] == "t = 0.090 s: RuntimeError: solve 10 diverged"
    law = lqr_law(host, tilted(2.0))
    assert np.any(law != 0)
    np.testing.assert_allclose(plant.writes(), np.tile(law, (100, 1)), atol=1e-12)


def test_a_slow_controller_given_to_run_loop_is_hosted_beside_it(monkeypatch):
    monkeypatch.setattr(multirate, "DEFAULT_WORKER", "inline")
    slow = Slow()
    result = run(FakePlant(FakeClock()), slow)
    s = result.summary()["slow_controller"]
    assert s["worker"] == "inline" and s["updates"] == 10 and len(slow.calls) == 10
    assert [round(t, 9) for t, _ in slow.calls] == [round(0.01 * k, 9) for k in range(10)]
    assert "slow controller worker: inline" in result.scheduler
    assert "slow_controller" not in run(FakePlant(FakeClock()), lambda t, y: np.zeros(2)).summary()


def test_a_host_designed_for_another_period_is_refused():
    host = MultiRate(Slow(), PARAMS, 2e-3, worker="inline")
    with pytest.raises(SettingsError, match="period"):
        run(FakePlant(FakeClock()), host)


# ------------------------------------------------------------ on the real machine
@pytest.mark.parametrize("worker", ["process", "thread"])
def test_a_raising_controller_in_a_worker_is_counted_and_the_rig_balances_on_lqr(tmp_path, worker):
    from sipfbm.realtime.sim import RigConfig, SimPlant

    def attempt(i):
        host = MultiRate(Slow(raising), PARAMS, 1e-3, worker=worker, tau_limit=1.0)
        log = tmp_path / f"r{i}.csv"
        result = run_loop(SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout)), host,
                          Supervisor(PATIENT, params=PARAMS), duration_s=1.5, log=LogWriter(log))
        s = result.summary()["slow_controller"]
        assert s["worker"] == worker and s["worker_stopped"] is True
        assert s["updates"] == 0 and s["applied_cycles"] == 0 and s["fallback_cycles"] == result.cycles
        data = np.loadtxt(log, delimiter=",", skiprows=1)
        y, cmd = data[:, 1:9], data[:, 11:13]
        np.testing.assert_allclose(cmd, np.clip(-(y - host.z_eq) @ host.K.T, -1, 1), atol=1e-6)  # 9-digit log
        if result.stop_reason != "completed" or not result.balanced:
            return [("stop", result.stop_reason, result.final_tilt_deg)]
        return [] if s["failures"] > 0 else [("failures", s)]

    in_one_of(attempt)


#: Attempts of the CLI run with the default watchdog: on this shared VM the paper's LQR alone, run the same way,
#: stopped on the watchdog in 6 of 16 runs under a load of 3.5 (the rig silent for 20 ms at the start, or a
#: 50 ms stall), and the NMPC beside the loop in 2 of 16; five attempts make a run of five such stops unlikely
#: (about 1 in 200 at that load, far less on an idle machine).
CLI_ATTEMPTS = 5


def test_cli_run_with_the_nmpc_completes_and_reports_its_updates(tmp_path):
    """The brief's run: ``sipfbm run --plant sim --controller nmpc``, with the default watchdog (20 ms)."""
    pytest.importorskip("casadi")
    misses = []
    for i in range(CLI_ATTEMPTS):
        proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--plant", "sim", "--controller", "nmpc",
                               "--duration", "2", "--json", "--log", str(tmp_path / f"r{i}.csv")],
                              capture_output=True, text=True, timeout=300)
        summary = json.loads(proc.stdout)
        assert proc.returncode == (0 if summary["stop_reason"] == "completed" else 1), proc.stderr[-2000:]
        s = summary["slow_controller"]
        assert s["worker"] == multirate.DEFAULT_WORKER and s["worker_stopped"] is True
        assert summary["controller_summary"]["solves"] == s["updates"] + s["failures"]  # the worker's solves
        if summary["stop_reason"] == "completed" and s["updates"] > 0 and s["applied_cycles"] > 0:
            return
        misses.append((summary["stop_reason"], summary["cycles"], s["updates"]))
    pytest.fail(f"no run in {CLI_ATTEMPTS} completed with the NMPC's updates: {misses}")


def test_a_slow_controller_whose_reset_fails_stops_the_run_before_its_worker_starts():
    class Broken(Slow):
        def reset(self):
            raise RuntimeError("no warm start")

    slow = Broken()
    plant = FakePlant(FakeClock())
    result = run(plant, MultiRate(slow, PARAMS, 1e-3, worker="process"))
    assert result.stop_reason == "controller raised RuntimeError: no warm start" and result.cycles == 0
    s = result.summary()["slow_controller"]
    assert s["worker_stopped"] is None and s["requests"] == 0 and "slow controller" not in result.scheduler
    assert "open" not in plant.kinds()
