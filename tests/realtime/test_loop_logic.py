"""The real-time loop's logic against a fake clock and an in-process plant: deterministic, whatever the load.

The fake clock advances only when the loop sleeps or a test says so (a plant
that takes time to answer, a slow controller, a stall), so every figure here is
exact: which cycle trips, how many deadlines are skipped, the elapsed time, the
effective rate, the log's rows.
"""

import dataclasses
import errno
import gc
import io
import json
import math
import os
import pathlib
import re
import signal

import numpy as np
import pytest

import sipfbm
from sipfbm.core import state as S
from sipfbm.analysis.readers import read_log
from sipfbm.core.columns import LOG_COLUMNS, sidecar_path
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.plant import PlantError, PlantTimeout
from sipfbm.realtime.runner import MAX_MISSED_SHARE, RunResult, run_loop
from sipfbm.realtime.supervisor import Limits, Supervisor

from .fakes import UPRIGHT, FakeClock, FakePlant

MS = 1_000_000  # ns
PARAMS = sipfbm.Parameters()
ZERO = lambda t, y: np.zeros(2)  # noqa: E731 - a controller that asks for nothing


def supervisor(**limits):
    return Supervisor(Limits(**limits), params=PARAMS)


def run(plant, controller=ZERO, sup=None, **kw):
    kw.setdefault("duration_s", 0.1)
    kw.setdefault("spin_s", 0.0)
    return run_loop(plant, controller, sup or supervisor(), clock=plant.clock, **kw)


def ends_safely(plant):
    """The plant's last calls are disable then close, and its drives hold no torque."""
    return plant.kinds()[-2:] == ["disable", "close"] and not np.any(plant.tau) and not plant.enabled


def silent_after(n_answers):
    """A plant script: answer ``n_answers`` reads, then let every read time out (the timeout passes on the clock)."""

    def script(plant, n, timeout_s):
        if n > n_answers:
            plant.clock.advance(timeout_s)
            raise PlantTimeout("silent")

    return script


# ------------------------------------------------------------ an undisturbed run
def test_an_undisturbed_run_keeps_every_deadline_and_reports_it():
    clock = FakeClock()
    plant = FakePlant(clock)
    t_start = clock.t
    result = run(plant, lambda t, y: [0.1, -0.1], duration_s=0.1)
    assert result.stop_reason == "completed" and result.balanced
    assert result.cycles == 100 and result.duration_s == pytest.approx(0.1)
    assert result.elapsed_s == pytest.approx(0.1, abs=1e-12)  # the last command held for its whole period
    assert result.deadlines_missed == result.deadlines_skipped == result.overruns == result.packets_lost == 0
    assert result.effective_rate_hz == pytest.approx(1000.0)
    assert result.timing_warning() is None
    np.testing.assert_array_equal(result.late_us, np.zeros(100))
    np.testing.assert_array_equal(result.period_us, np.full(99, 1000.0))
    assert result.stopped_at_ns == t_start + 100 * MS
    assert plant.kinds() == ["open", "enable"] + ["read", "write"] * 100 + ["disable", "close"]
    assert ends_safely(plant)


def test_the_summary_keeps_its_keys_and_adds_the_honest_figures():
    result = run(FakePlant(FakeClock()), duration_s=0.05)
    summary = result.summary()
    old = ("balanced", "max_tilt_deg", "final_tilt_deg", "stop_reason", "cycles", "duration_s", "period_p50_us",
           "period_p99_us", "period_error_p99_us", "worst_late_us", "late_p99_us", "overruns", "compute_p50_us",
           "compute_p99_us", "packets_lost", "torque_clipped_cycles", "scheduler", "log")
    new = ("elapsed_s", "deadlines_missed", "deadlines_skipped", "effective_rate_hz", "timing_warning", "log_error",
           "hint")
    assert set(summary) == set(old + new)
    assert (summary["elapsed_s"], summary["deadlines_missed"], summary["effective_rate_hz"]) == (
        result.elapsed_s, 0, pytest.approx(1000.0))
    assert summary["timing_warning"] is None and summary["log_error"] is None and summary["hint"] is None


def test_deadlines_stay_absolute_when_every_wake_up_is_late():
    """Each sleep returns 0.3 ms late and each controller call takes 0.4 ms: every cycle still starts
    0.3 ms after its own deadline (no drift), and no deadline is missed."""
    clock = FakeClock(jitter_ns=300_000)
    plant = FakePlant(clock)

    def slow(t, y):
        clock.advance(0.4e-3)
        return np.zeros(2)

    result = run(plant, slow, duration_s=0.2)
    assert result.cycles == 200 and result.deadlines_missed == 0 and result.overruns == 0
    np.testing.assert_array_equal(result.late_us, [0.0] + [300.0] * 199)  # the first deadline is the start
    np.testing.assert_array_equal(result.period_us, [1300.0] + [1000.0] * 198)
    np.testing.assert_allclose(result.compute_us, 400.0)


# ------------------------------------------------------------ overruns, skipped deadlines, the run report
def test_a_cycle_of_five_periods_gives_a_fifth_of_the_rate_and_a_warning():
    clock = FakeClock()
    plant = FakePlant(clock)

    def five_periods(t, y):
        clock.advance(5e-3)
        return np.zeros(2)

    result = run(plant, five_periods, duration_s=0.2)
    assert result.stop_reason == "completed"
    assert result.cycles == 40 and result.duration_s == pytest.approx(0.04)  # what the old report said
    assert result.elapsed_s == pytest.approx(0.2, abs=1e-12)  # what happened
    assert result.effective_rate_hz == pytest.approx(200.0)
    assert result.overruns == 40 and result.deadlines_skipped == 160 and result.deadlines_missed == 160
    warning = result.timing_warning()
    assert warning is not None and "80.0 % of the deadlines missed (160 of 200" in warning
    assert "200 Hz effective against 1000 Hz nominal" in warning
    np.testing.assert_array_equal(result.period_us, np.full(39, 5000.0))  # every cycle on a deadline: late 0
    np.testing.assert_array_equal(result.late_us, np.zeros(40))


def test_an_overrun_skips_the_missed_deadlines_instead_of_catching_up(tmp_path):
    """Cycle 30 wakes 3.5 periods late: it runs, the deadlines 31-33 are skipped, cycle 34 is on time."""
    clock = FakeClock()

    def stall(plant, n, timeout_s):
        if n == 30:  # during cycle 29: the sleep before cycle 30 oversleeps
            clock.oversleep_ns = 3_500_000

    plant = FakePlant(clock, on_read=stall)
    result = run(plant, duration_s=0.1, log=LogWriter(log := tmp_path / "r.csv"))
    assert result.stop_reason == "completed"
    assert result.overruns == 1 and result.deadlines_skipped == 3 and result.deadlines_missed == 3
    assert result.cycles == 97 and result.cycles + result.deadlines_missed == 100
    assert result.late_us[30] == 3500.0 and result.late_us[31] == 0.0
    t_loop = np.genfromtxt(log, delimiter=",", names=True)["t_loop"]
    np.testing.assert_allclose(t_loop[29:32], [0.029, 0.0335, 0.034])
    assert result.timing_warning() is not None  # 3 % missed


def test_a_cycle_that_starts_more_than_max_late_periods_late_trips():
    clock = FakeClock()

    def stall(plant, n, timeout_s):
        if n == 30:
            clock.oversleep_ns = 25 * MS

    plant = FakePlant(clock, on_read=stall)
    result = run(plant, lambda t, y: [0.2, 0.0], supervisor(max_late_periods=20), duration_s=0.1)
    assert result.stop_reason == "watchdog: cycle 30 started 25.00 ms late (more than 20 periods)"
    assert result.cycles == 30 and plant.reads == 30  # no read, no write in the late cycle
    assert ends_safely(plant)


def test_a_cycle_that_overruns_by_more_than_max_late_periods_trips():
    clock = FakeClock()
    calls = []

    def hangs_once(t, y):
        calls.append(t)
        if len(calls) == 11:  # the warm-up call, then cycles 0-8, then cycle 9
            clock.advance(25e-3)
        return np.array([0.2, 0.0])

    plant = FakePlant(clock)
    result = run(plant, hangs_once, supervisor(max_late_periods=20), duration_s=0.1)
    assert result.stop_reason == "watchdog: cycle 9 overran its deadline by 24.00 ms (more than 20 periods)"
    assert len(plant.writes()) == 10 and ends_safely(plant)  # the overrunning cycle wrote, then the loop stopped


def test_read_timeouts_are_missed_deadlines():
    clock = FakeClock()

    def every_tenth(plant, n, timeout_s):
        if n % 10 == 0:
            clock.advance(timeout_s)
            raise PlantTimeout("lost")

    result = run(FakePlant(clock, on_read=every_tenth), duration_s=0.1)
    assert result.stop_reason == "completed"
    assert result.packets_lost == 10 and result.deadlines_missed == 10 and result.deadlines_skipped == 0
    assert result.cycles == 90 and result.effective_rate_hz == pytest.approx(900.0)
    assert "10.0 % of the deadlines missed (10 of 100: 0 skipped after overruns, 10 lost" in result.timing_warning()


def test_a_run_missing_one_percent_or_less_gets_no_warning():
    clock = FakeClock()

    def once(plant, n, timeout_s):
        if n == 50:
            clock.advance(timeout_s)
            raise PlantTimeout("lost")

    result = run(FakePlant(clock, on_read=once), duration_s=0.1)
    assert result.deadlines_missed == 1 and result.missed_share == pytest.approx(0.01)
    assert result.timing_warning() is None and MAX_MISSED_SHARE == 0.01
    assert result.timing_warning(max_missed_share=0.005) is not None


def test_timing_warning_of_a_hand_made_result():
    result = RunResult(stop_reason="completed", cycles=1830, duration_s=1.83, packets_lost=70, max_tilt_deg=1.0,
                       final_tilt_deg=0.5, balanced=True, period_us=np.zeros(0), late_us=np.zeros(0),
                       compute_us=np.zeros(0), elapsed_s=3.0, deadlines_missed=1170, deadlines_skipped=1100)
    assert result.timing_warning() == (
        "timing: 39.0 % of the deadlines missed (1170 of 3000: 1100 skipped after overruns, 70 lost to read "
        "timeouts); 1830 commands in 3.000 s, 610 Hz effective against 1000 Hz nominal")


# ------------------------------------------------------------ the watchdog and a dead plant
def test_the_watchdog_stops_a_silent_plant_after_its_timeout():
    """Silent after 50 answers: each lost cycle waits 0.8 ms (the loop's read timeout) on the clock;
    the 8th lost cycle finds 8.8 ms without a reading, past the 8 ms watchdog."""
    clock = FakeClock()
    plant = FakePlant(clock, on_read=silent_after(50))
    result = run(plant, lambda t, y: [0.1, -0.1], supervisor(read_timeout=8e-3, max_late_periods=200),
                 duration_s=1.0)
    assert result.stop_reason == "watchdog: no reading from the plant for 8.8 ms"
    assert "--rt-priority 0" in result.hint() and result.summary()["hint"] == result.hint()  # what to try
    assert result.cycles == 50 and result.packets_lost == 8 and result.deadlines_missed == 8
    last_answer = plant.t_enable + 49 * MS  # the 50th read returned at its deadline
    assert 8 * MS < result.stopped_at_ns - last_answer <= 8 * MS + MS  # the timeout plus at most a period
    assert ends_safely(plant) and plant.writes()[-1].tolist() == [0.1, -0.1]


def test_a_plant_that_fails_mid_run_is_seen_at_the_next_read():
    def killed(plant, n, timeout_s):
        if n == 40:
            raise PlantError("the simulated rig is not answering: [Errno 111] Connection refused")

    plant = FakePlant(FakeClock(), on_read=killed)
    result = run(plant, lambda t, y: [0.1, 0.1], duration_s=0.1)
    assert result.stop_reason == "plant failed: the simulated rig is not answering: [Errno 111] Connection refused"
    assert result.cycles == 39 and plant.kinds()[-3:] == ["read", "disable", "close"]
    assert ends_safely(plant) and result.elapsed_s == pytest.approx(0.039)


def test_a_plant_whose_write_fails_is_disabled():
    plant = FakePlant(FakeClock(), on_read=lambda p, n, timeout_s: setattr(
        p, "write_error", PlantError("drive fault") if n == 5 else None))
    result = run(plant, duration_s=0.1)
    assert result.stop_reason == "plant failed: drive fault" and result.cycles == 4
    assert ends_safely(plant)


def test_a_plant_that_cannot_open_is_still_disabled_and_closed():
    class Broken(FakePlant):
        def open(self):
            self.calls.append(("open",))
            raise PlantError("the simulated rig did not start: ['ModuleNotFoundError']")

    plant = Broken(FakeClock())
    result = run(plant, duration_s=0.1)
    assert result.stop_reason.startswith("plant failed: the simulated rig did not start")
    assert plant.kinds() == ["open", "disable", "close"] and result.cycles == 0 and result.elapsed_s == 0.0


# ------------------------------------------------------------ signals
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_loop_with_its_reason_and_zero_torque_last(sig):
    before = signal.getsignal(sig)

    def deliver(plant, n, timeout_s):
        if n == 20:
            os.kill(os.getpid(), sig)

    plant = FakePlant(FakeClock(), on_read=deliver)
    result = run(plant, lambda t, y: [0.1, -0.1], duration_s=0.1)
    assert result.stop_reason == f"stopped by {sig.name}"
    assert result.cycles == 20 and plant.reads == 20  # the cycle under way finished; no new one began
    assert plant.writes()[-1].tolist() == [0.1, -0.1] and ends_safely(plant)  # balancing, then zero and disabled
    assert signal.getsignal(sig) is before  # the old handler is back


# ------------------------------------------------------------ the supervisor, before every write
def test_the_supervisor_checks_every_command_before_it_is_written():
    clock = FakeClock()
    plant = FakePlant(clock)
    sup = supervisor(tau_limit=0.2)
    real_check = sup.check

    def check(t, y, tau):
        plant.calls.append(("check",))
        return real_check(t, y, tau)

    sup.check = check
    result = run(plant, lambda t, y: [5.0, -5.0], sup, duration_s=0.05)  # far beyond the limit
    assert result.stop_reason == "completed" and result.clipped == 50
    assert plant.kinds() == ["open", "enable"] + ["read", "check", "write"] * 50 + ["disable", "close"]
    np.testing.assert_array_equal(plant.writes(), np.tile([0.2, -0.2], (50, 1)))


def test_a_nan_torque_never_reaches_the_plant():
    calls = []

    def goes_nan(t, y):
        calls.append(t)
        return [math.nan, 0.0] if len(calls) == 11 else [0.1, 0.0]  # the warm-up call, cycles 0-8, cycle 9

    plant = FakePlant(FakeClock())
    result = run(plant, goes_nan, duration_s=0.1)
    assert result.stop_reason.startswith("controller returned an invalid torque [nan, 0.0]")
    sent = plant.writes()
    assert np.all(np.isfinite(sent)) and sent[-1].tolist() == [0.0, 0.0] and len(sent) == 10
    assert ends_safely(plant)


def test_out_of_workspace_readings_trip_before_any_command():
    plant = FakePlant(FakeClock(), angles=[math.pi, 0.0, 0.0, 0.0])  # elbows more than 2L apart
    result = run(plant, lambda t, y: [0.5, 0.5], duration_s=0.1)
    assert "workspace" in result.stop_reason and result.cycles == 0
    assert plant.writes().tolist() == [[0.0, 0.0]] and ends_safely(plant)


def test_a_controller_that_raises_stops_the_run_safely(tmp_path):
    calls = []

    def failing(t, y):
        calls.append(t)
        if len(calls) > 100:
            raise RuntimeError("encoder cable pulled")
        return np.array([0.05, 0.0])

    plant = FakePlant(FakeClock())
    log = tmp_path / "run.csv"
    result = run(plant, failing, duration_s=1.0, log=LogWriter(log))
    assert result.stop_reason == "controller raised RuntimeError: encoder cable pulled"
    assert result.cycles == 99 and len(plant.writes()) == 99  # nothing written in the failing cycle
    assert ends_safely(plant)
    traj = read_log(log, params=PARAMS)
    assert len(traj.t) == len(calls) - 2 == 99  # no row for the warm-up call before the run, nor the failing one
    assert traj.status == "stopped" and "encoder cable pulled" in traj.message and traj.t_event == traj.t[-1]


def test_an_exception_that_escapes_still_disables_the_plant_and_closes_the_log(tmp_path):
    calls = []

    def interrupted(t, y):
        calls.append(t)
        if len(calls) == 31:
            raise KeyboardInterrupt  # not an Exception: the loop does not catch it
        return np.zeros(2)

    plant = FakePlant(FakeClock())
    writer = LogWriter(log := tmp_path / "run.csv")
    handler = signal.getsignal(signal.SIGTERM)
    gc_enabled = gc.isenabled()
    with pytest.raises(KeyboardInterrupt):
        run(plant, interrupted, duration_s=0.1, log=writer)
    assert ends_safely(plant)
    assert len(log.read_text().splitlines()) == 1 + 29  # header and every cycle's row, flushed at close
    with pytest.raises(ValueError):  # the log is closed
        writer.row([0.0])
    assert signal.getsignal(signal.SIGTERM) is handler and gc.isenabled() == gc_enabled


# ------------------------------------------------------------ the log
def test_the_tripping_cycle_is_logged_with_tripped_1_and_zero_torque(tmp_path):
    def push(plant, n, timeout_s):
        if n == 30:
            plant.angles[S.PHI] = math.radians(35.0)

    plant = FakePlant(FakeClock(), on_read=push)
    log = tmp_path / "r.csv"
    result = run(plant, lambda t, y: [0.1, 0.0], duration_s=0.1, log=LogWriter(log))
    assert "tilt 35.00 deg past the limit" in result.stop_reason
    rows = np.genfromtxt(log, delimiter=",", names=True)
    assert len(rows) == 30 and rows["tripped"][-1] == 1 and np.all(rows["tripped"][:-1] == 0)
    assert rows["tau1"][-1] == 0.0 and rows["tau2"][-1] == 0.0 and rows["tau1_cmd"][-1] == 0.1
    assert rows["phi"][-1] == pytest.approx(math.radians(35.0))
    assert result.max_tilt_deg == pytest.approx(35.0)  # the summary counts the reading that tripped
    assert ends_safely(plant)
    assert json.loads(sidecar_path(log).read_text())["summary"]["stop_reason"] == result.stop_reason


def test_log_rows_carry_the_loop_timing(tmp_path):
    clock = FakeClock(jitter_ns=50_000)
    log = tmp_path / "r.csv"
    result = run(FakePlant(clock), duration_s=0.02, log=LogWriter(log))
    header = log.read_text().splitlines()[0].split(",")
    assert tuple(header) == LOG_COLUMNS
    rows = np.genfromtxt(log, delimiter=",", names=True)
    assert len(rows) == result.cycles == 20
    np.testing.assert_allclose(rows["t_loop"], np.arange(20) * 1e-3 + np.array([0.0] + [50e-6] * 19))
    np.testing.assert_allclose(rows["late_us"], [0.0] + [50.0] * 19)
    np.testing.assert_allclose(rows["period_us"], [0.0, 1050.0] + [1000.0] * 18)
    np.testing.assert_allclose(rows["t"], rows["t_loop"])  # the fake plant's clock starts at enable
    assert np.all(rows["lost"] == 0) and np.all(rows["tripped"] == 0)


def test_the_log_description_carries_the_knocks_and_the_summary(tmp_path):
    log = tmp_path / "run.csv"
    knocks = [{"t": 0.1, "duration": 0.05, "force": [0.2, 0.0]}]
    writer = LogWriter(log, {"plant": "fake", "knocks": knocks})
    assert json.loads(sidecar_path(log).read_text()) == {"run": {"plant": "fake", "knocks": knocks}}  # at once
    result = run(FakePlant(FakeClock()), duration_s=0.3, log=writer)
    described = json.loads(sidecar_path(log).read_text())
    assert described["summary"] == json.loads(json.dumps(result.summary()))
    traj = read_log(log, params=PARAMS)
    assert traj.meta["knocks"] == [dict(knocks[0], arm=None)]  # read back through Knock.from_dict
    assert traj.status == "completed" and traj.t_event is None


def test_the_log_and_plot_command_work_on_a_run(tmp_path):
    from sipfbm.cli.commands import main

    log = tmp_path / "run.csv"
    described = {"params": dataclasses.asdict(PARAMS)}  # as RunConfig describes a run
    run(FakePlant(FakeClock(), angles=[0.01, 0.02, -0.01, math.pi / 2]), duration_s=0.05,
        log=LogWriter(log, described))
    assert main(["plot", str(log), "--out", str(tmp_path / "fig")]) == 0
    assert len(list((tmp_path / "fig").glob("*.png"))) == 4


# ------------------------------------------------------------ sleeping and spinning
def test_a_loop_that_spins_the_whole_period_never_sleeps():
    clock = FakeClock(step_ns=1000)  # each reading of the clock takes 1 us: the spin ends
    result = run(FakePlant(clock), spin_s=1e-3, duration_s=0.02)
    assert result.stop_reason == "completed" and result.cycles == 20 and clock.sleeps == []
    run(FakePlant(clock), spin_s=3e-4, duration_s=0.02)  # the default sleeps to 0.3 ms before each deadline
    assert len(clock.sleeps) == 20 and all(0.6e-3 < s < 0.7e-3 for s in clock.sleeps[1:])


def test_a_broken_run_description_is_named(tmp_path):
    log = tmp_path / "run.csv"
    run(FakePlant(FakeClock()), duration_s=0.01, log=LogWriter(log))
    sidecar_path(log).write_text("{not json")
    with pytest.raises(sipfbm.SipfbmError, match="run.csv.json is not a sipfbm run description"):
        read_log(log, params=PARAMS)


# ------------------------------------------------------------ refused before the plant is touched
@pytest.mark.parametrize("duration, period, words", [
    (1.0, 1e-9, "period must be in [0.0001, 1] s"), (1.0, math.nan, "period must be in"),
    (1e5, 1e-3, "duration must be in (0, 3600] s"), (-1.0, 1e-3, "duration must be in"),
    (0.5, 0.8, "longer than the run"),
])
def test_impossible_timing_is_refused_before_the_plant_is_touched(duration, period, words):
    plant = FakePlant(FakeClock())
    with pytest.raises(sipfbm.SettingsError, match=re.escape(words)):
        run(plant, duration_s=duration, period_s=period)
    assert plant.calls == []


def test_spinning_the_whole_period_under_a_throttled_fifo_is_refused_before_the_plant_is_touched(monkeypatch):
    from sipfbm.realtime import scheduling

    monkeypatch.setattr(scheduling, "rt_throttling", lambda: 0.95)
    plant = FakePlant(FakeClock(step_ns=1000))
    with pytest.raises(sipfbm.SettingsError, match="RT throttling would stop the loop for 50 ms") as err:
        run(plant, duration_s=0.1, spin_s=1e-3, rt_priority=50)
    assert err.value.settings == ("spin_s", "period_s", "rt_priority") and plant.calls == []
    assert run(plant, duration_s=0.01, spin_s=1e-3, rt_priority=None).stop_reason == "completed"  # allowed
    monkeypatch.setattr(scheduling, "rt_throttling", lambda: None)  # throttling off: allowed
    scheduling.check_spin(1e-3, 1e-3, 50)
    with pytest.raises(sipfbm.SettingsError, match="non-negative"):
        scheduling.check_spin(-1e-6, 1e-3, None)


# ------------------------------------------------------------ a plant's bad reading (finding 17)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_reading_is_the_plants_failure_checked_before_the_controller(tmp_path, bad):
    from sipfbm.core.outputs import dumps

    calls = []

    def controller(t, y):
        calls.append(t)
        return np.array([0.05, 0.0])

    def glitch(plant, n, timeout_s):
        if n == 10:
            plant.angles[S.THETA] = bad

    plant = FakePlant(FakeClock(), on_read=glitch)
    log = tmp_path / "r.csv"
    result = run(plant, controller, duration_s=0.1, log=LogWriter(log))
    assert result.stop_reason.startswith("plant failed: a reading that is not finite: angles [")
    assert "(request 10)" in result.stop_reason
    assert len(calls) == 1 + 9 and result.cycles == 9  # the warm-up, then 9 cycles; never on the bad reading
    assert ends_safely(plant) and len(plant.writes()) == 9
    assert math.isfinite(result.max_tilt_deg) and math.isfinite(result.final_tilt_deg)
    text = dumps(result.summary())
    assert "NaN" not in text and "Infinity" not in text
    side = json.loads(sidecar_path(log).read_text())
    assert side["summary"]["stop_reason"] == result.stop_reason and len(read_log(log, params=PARAMS).t) == 9


# ------------------------------------------------------------ a disk that fills up (finding 12)
class FullDisk(io.RawIOBase):
    """A file that takes ``room`` bytes, part of the write that fills it, then raises ENOSPC."""

    def __init__(self, fh, room):
        self.fh, self.room = fh, room

    def writable(self):
        return True

    def write(self, b):
        if self.room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = min(len(b), self.room)
        self.fh.write(bytes(b[:n]))
        self.fh.flush()
        self.room -= n
        return n

    def close(self):
        self.fh.close()
        super().close()


def full_disk_for(monkeypatch, path, room):
    """Open ``path`` (the CSV) as a disk with ``room`` bytes left; every other file as usual."""
    real_open = pathlib.Path.open

    def opener(self, mode="r", *args, **kw):
        if self == path and mode == "w":
            return io.TextIOWrapper(io.BufferedWriter(FullDisk(real_open(self, "wb"), room)), newline="",
                                    encoding="utf-8")
        return real_open(self, mode, *args, **kw)

    monkeypatch.setattr(pathlib.Path, "open", opener)


def test_a_full_disk_stops_the_run_safely_and_the_summary_says_why(tmp_path, monkeypatch):
    log = tmp_path / "r.csv"
    full_disk_for(monkeypatch, log, room=10_000)  # a few hundred rows of the fake plant
    plant = FakePlant(FakeClock())
    result = run(plant, lambda t, y: [0.1, -0.1], duration_s=1.0, log=LogWriter(log))
    assert result.stop_reason == f"log: No space left on device ({log})"
    assert 0 < result.cycles < 1000 and ends_safely(plant)
    assert plant.writes()[-1].tolist() == [0.1, -0.1]  # the cycle whose row failed had sent its command
    assert result.log_error is None  # the failure is the stop reason; the rows after it are known lost
    summary = json.loads(sidecar_path(log).read_text())["summary"]
    assert summary["stop_reason"] == result.stop_reason and summary["cycles"] == result.cycles
    assert not (tmp_path / "r.csv.json.tmp").exists()
    traj = read_log(log, params=PARAMS)  # the complete rows, the cut one dropped
    assert 0 < len(traj.t) <= result.cycles and traj.meta.get("rows_dropped", 0) <= 1


def test_a_summary_that_cannot_be_written_is_reported_not_raised(tmp_path, monkeypatch):
    log = tmp_path / "r.csv"
    writer = LogWriter(log, {"plant": "fake"})

    def no_space(summary):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer, "finish", no_space)
    result = run(FakePlant(FakeClock()), duration_s=0.05, log=writer)
    assert result.stop_reason == "completed"
    assert result.log_error == "the summary was not written: No space left on device"
    assert json.loads(sidecar_path(log).read_text()) == {"run": {"plant": "fake"}}  # the description, intact
    assert not (tmp_path / "r.csv.json.tmp").exists()  # the reserved space given back


def test_last_rows_that_cannot_be_flushed_are_reported(tmp_path, monkeypatch):
    log = tmp_path / "r.csv"
    full_disk_for(monkeypatch, log, room=len(",".join(LOG_COLUMNS)) + 2)  # the header (and its CRLF) only
    result = run(FakePlant(FakeClock()), duration_s=0.05, log=LogWriter(log))  # 50 rows: never flushed in the run
    assert result.stop_reason == "completed" and result.cycles == 50
    assert result.log_error == f"the last rows were not written: No space left on device ({log})"
    assert json.loads(sidecar_path(log).read_text())["summary"]["log_error"] == result.log_error


def test_the_summary_reaches_the_description_on_a_full_disk(tmp_path, monkeypatch):
    """The space for the summary was taken when the log was opened: writing it needs no new block."""
    log = tmp_path / "r.csv"
    writer = LogWriter(log, {"plant": "fake"})
    reserve = tmp_path / "r.csv.json.tmp"
    assert reserve.stat().st_size >= 16384
    real_open = open

    def full(path, mode="r", *args, **kw):  # from now on only space already taken can be written
        if "w" in mode or "a" in mode or "x" in mode:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_open(path, mode, *args, **kw)

    monkeypatch.setattr("builtins.open", full)
    writer.finish({"stop_reason": "log: No space left on device"})
    monkeypatch.undo()
    assert json.loads(sidecar_path(log).read_text())["summary"] == {"stop_reason": "log: No space left on device"}
    assert not reserve.exists()
    writer.close()


# ------------------------------------------------------------ signals before and during the shutdown (13, 15)
def test_a_stop_before_the_start_opens_nothing():
    from sipfbm.realtime.scheduling import StopFlag

    stop = StopFlag()
    stop.request("stopped by SIGINT")
    plant = FakePlant(FakeClock())
    result = run(plant, duration_s=0.1, stop=stop)
    assert result.stop_reason == "stopped by SIGINT" and result.cycles == 0 and plant.kinds() == []


def test_a_stop_while_the_plant_opens_never_enables_it():
    from sipfbm.realtime.scheduling import StopFlag

    stop = StopFlag()

    class SlowToOpen(FakePlant):
        def open(self):
            super().open()
            stop.request("stopped by SIGINT")  # Ctrl-C while the rig starts

    plant = SlowToOpen(FakeClock())
    result = run(plant, duration_s=0.1, stop=stop)
    assert result.stop_reason == "stopped by SIGINT" and plant.kinds() == ["open", "disable", "close"]


def test_signals_during_the_shutdown_change_nothing(tmp_path):
    """Ctrl-C hammered: the first stops the loop; those during the disable, the close and the summary do nothing."""
    before = signal.getsignal(signal.SIGINT)

    class Hammered(FakePlant):
        def disable(self):
            os.kill(os.getpid(), signal.SIGINT)
            super().disable()
            os.kill(os.getpid(), signal.SIGINT)

        def close(self):
            os.kill(os.getpid(), signal.SIGINT)
            super().close()

    class HammeredLog(LogWriter):
        def close(self):
            os.kill(os.getpid(), signal.SIGINT)
            super().close()

        def finish(self, summary):
            os.kill(os.getpid(), signal.SIGINT)
            super().finish(summary)
            os.kill(os.getpid(), signal.SIGINT)

    def first(plant, n, timeout_s):
        if n == 20:
            os.kill(os.getpid(), signal.SIGINT)

    plant = Hammered(FakeClock(), on_read=first)
    log = tmp_path / "r.csv"
    result = run(plant, lambda t, y: [0.1, 0.0], duration_s=0.1, log=HammeredLog(log))
    assert result.stop_reason == "stopped by SIGINT" and ends_safely(plant)
    assert json.loads(sidecar_path(log).read_text())["summary"]["stop_reason"] == "stopped by SIGINT"
    assert signal.getsignal(signal.SIGINT) is before


def test_a_command_ignores_the_signals_after_one_stopped_it():
    from sipfbm.realtime.scheduling import stop_on_signals

    before = signal.getsignal(signal.SIGINT)
    try:
        with stop_on_signals(ignore_after_a_signal=True) as stop:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        assert stop.reason == "stopped by SIGINT" and stop.signals == 2
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)  # ignored: no KeyboardInterrupt
    finally:
        signal.signal(signal.SIGINT, before)
    with stop_on_signals(ignore_after_a_signal=True):
        pass
    assert signal.getsignal(signal.SIGINT) is before  # no signal: given back


# ------------------------------------------------------------ the CLI's report of a slow loop
def test_cli_run_prints_the_timing_warning_of_a_slow_controller(tmp_path, monkeypatch, capsys):
    """A 5 ms controller in a 1 kHz run: `completed`, and the report's last line says what the rate was."""
    from sipfbm.cli.commands import main
    from sipfbm.realtime import runner
    from sipfbm.realtime.config import RunConfig

    clock = FakeClock()

    def slow(t, y):
        clock.advance(5e-3)
        return np.zeros(2)

    monkeypatch.setattr(runner, "SYSTEM_CLOCK", clock)
    monkeypatch.setattr(RunConfig, "make_plant", lambda self: FakePlant(clock))
    monkeypatch.setattr(RunConfig, "controller", lambda self: slow)
    assert main(["run", "--duration", "0.1", "--log", str(tmp_path / "r.csv"), "--rt-priority", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["stop", "reason", "completed"]
    assert lines[-1].startswith("warning           timing: 80.0 % of the deadlines missed (80 of 100: "
                                "80 skipped after overruns, 0 lost to read timeouts); 20 commands in 0.100 s, "
                                "200 Hz effective against 1000 Hz nominal")
    assert main(["run", "--duration", "0.1", "--log", str(tmp_path / "j.csv"), "--rt-priority", "0", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["timing_warning"] == lines[-1].removeprefix("warning           ")


def test_a_reading_no_encoder_can_give_is_a_plant_failure_before_the_controller():
    from sipfbm.realtime.runner import MAX_READING_RAD

    calls = []
    plant = FakePlant(FakeClock(), angles=[0.0, 2 * MAX_READING_RAD, 0.0, math.pi / 2])
    result = run(plant, duration_s=0.05, controller=lambda t, y: calls.append(t) or [0.0, 0.0])
    assert result.stop_reason.startswith("plant failed: a reading no encoder can give")
    assert calls == [0.0]  # only the warm-up call before the drives were enabled; no cycle reached the controller
    assert ends_safely(plant)
