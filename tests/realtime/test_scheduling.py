"""The loop's OS plumbing (realtime/scheduling.py): each resource is taken, described, and given back."""

import gc
import os
import signal
import threading

import pytest

from sipfbm.realtime import scheduling

from .fakes import FakeClock


# ------------------------------------------------------------ RT throttling
def test_rt_throttling_reads_the_kernel_setting(tmp_path):
    runtime, period = tmp_path / "sched_rt_runtime_us", tmp_path / "sched_rt_period_us"
    period.write_text("1000000\n")
    runtime.write_text("950000\n")  # Linux's default: 50 ms of every second are taken away
    assert scheduling.rt_throttling(str(runtime)) == pytest.approx(0.95)
    runtime.write_text("-1\n")  # throttling off
    assert scheduling.rt_throttling(str(runtime)) is None
    assert scheduling.rt_throttling(str(tmp_path / "missing_runtime")) is None


# ------------------------------------------------------------ scheduling policy
class FakeSched:
    """Stands in for os.sched_*: records the policy set, or refuses."""

    def __init__(self, monkeypatch, refuse=None):
        self.policy = (os.SCHED_OTHER, 0)
        self.calls = []
        self.refuse = refuse
        monkeypatch.setattr(os, "sched_getscheduler", lambda pid: self.policy[0])
        monkeypatch.setattr(os, "sched_getparam", lambda pid: os.sched_param(self.policy[1]))
        monkeypatch.setattr(os, "sched_setscheduler", self.set)

    def set(self, pid, policy, param):
        if self.refuse and policy == os.SCHED_FIFO:
            raise self.refuse
        self.calls.append((policy, param.sched_priority))
        self.policy = (policy, param.sched_priority)


def test_fifo_scheduling_switches_and_restores(monkeypatch):
    sched = FakeSched(monkeypatch)
    with scheduling.fifo_scheduling(50) as description:
        assert description == "SCHED_FIFO 50" and sched.policy == (os.SCHED_FIFO, 50)
    assert sched.policy == (os.SCHED_OTHER, 0) and sched.calls == [(os.SCHED_FIFO, 50), (os.SCHED_OTHER, 0)]


def test_fifo_scheduling_restores_after_an_exception(monkeypatch):
    sched = FakeSched(monkeypatch)
    with pytest.raises(RuntimeError):
        with scheduling.fifo_scheduling(50):
            raise RuntimeError("the loop failed")
    assert sched.policy == (os.SCHED_OTHER, 0)


def test_a_refused_fifo_is_described_not_raised(monkeypatch):
    sched = FakeSched(monkeypatch, refuse=PermissionError(1, "Operation not permitted"))
    with scheduling.fifo_scheduling(50) as description:
        assert description == "SCHED_OTHER (SCHED_FIFO 50 refused: [Errno 1] Operation not permitted)"
    assert sched.calls == []  # nothing to restore


@pytest.mark.parametrize("priority", [None, 0])
def test_no_priority_asks_for_nothing(monkeypatch, priority):
    sched = FakeSched(monkeypatch)
    with scheduling.fifo_scheduling(priority) as description:
        assert description == "SCHED_OTHER"
    assert sched.calls == []


# ------------------------------------------------------------ memory
class FakeLibc:
    def __init__(self, result=0):
        self.result = result
        self.calls = []

    def mlockall(self, flags):
        self.calls.append(("mlockall", flags))
        return self.result

    def munlockall(self):
        self.calls.append(("munlockall",))
        return 0


def test_locked_memory_locks_and_unlocks(monkeypatch):
    libc = FakeLibc()
    monkeypatch.setattr(scheduling, "_libc", lambda: libc)
    with scheduling.locked_memory(True) as description:
        assert description == "memory locked" and libc.calls == [("mlockall", 3)]  # MCL_CURRENT | MCL_FUTURE
    assert libc.calls[-1] == ("munlockall",)


def test_a_refused_lock_is_described_and_not_undone(monkeypatch):
    libc = FakeLibc(result=-1)
    monkeypatch.setattr(scheduling, "_libc", lambda: libc)
    with scheduling.locked_memory(True) as description:
        assert description.startswith("memory not locked (mlockall refused: ")
    assert libc.calls == [("mlockall", 3)]


def test_no_lock_asked_touches_nothing(monkeypatch):
    libc = FakeLibc()
    monkeypatch.setattr(scheduling, "_libc", lambda: libc)
    with scheduling.locked_memory(False) as description:
        assert description == ""
    assert libc.calls == []


def test_the_real_lock_matches_what_the_kernel_shows():
    def locked_kb():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmLck:"))

    with scheduling.locked_memory(True) as description:
        inside = locked_kb()
    if description == "memory locked":
        assert inside > 0 and locked_kb() == 0
    else:
        assert inside == 0 and "mlockall" in description


# ------------------------------------------------------------ the collector
@pytest.mark.parametrize("was_enabled", [True, False])
def test_the_collector_is_paused_and_put_back_as_it_was(was_enabled):
    (gc.enable if was_enabled else gc.disable)()
    try:
        with pytest.raises(RuntimeError):
            with scheduling.collector_paused():
                assert not gc.isenabled()
                raise RuntimeError
        assert gc.isenabled() == was_enabled
    finally:
        gc.enable()


# ------------------------------------------------------------ signals
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_set_the_stop_flag_and_the_old_handlers_come_back(sig):
    before = signal.getsignal(sig)
    with scheduling.stop_on_signals() as stop:
        assert stop.reason is None
        os.kill(os.getpid(), sig)
        assert stop.reason == f"stopped by {sig.name}"
        stop.request("something else")  # the first reason wins
        assert stop.reason == f"stopped by {sig.name}"
    assert signal.getsignal(sig) is before


def test_outside_the_main_thread_no_handler_is_installed():
    before = signal.getsignal(signal.SIGTERM)
    seen = {}

    def body():
        with scheduling.stop_on_signals() as stop:
            seen["handler"] = signal.getsignal(signal.SIGTERM)
            stop.request("asked")
            seen["reason"] = stop.reason

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    assert seen == {"handler": before, "reason": "asked"}


# ------------------------------------------------------------ waiting for a deadline
def test_wait_until_sleeps_then_spins_to_the_deadline():
    clock = FakeClock(start_ns=0, step_ns=1000)
    got = scheduling.wait_until(1_000_000, 300_000, clock)
    assert len(clock.sleeps) == 1 and clock.sleeps[0] == pytest.approx(0.699e-3, abs=2e-6)
    assert 1_000_000 <= got < 1_002_000  # the spin stops at the first reading past the deadline


def test_wait_until_does_not_sleep_inside_the_spin_and_returns_at_once_when_late():
    clock = FakeClock(start_ns=0, step_ns=1000)
    scheduling.wait_until(200_000, 300_000, clock)
    assert clock.sleeps == []
    late = FakeClock(start_ns=5_000_000)
    assert scheduling.wait_until(1_000_000, 0, late) == 5_000_000 and late.sleeps == []
