"""The real-time loop on loopback, in real time: the simulated rig in its own process, the CLI.

The loop's logic (watchdog, overruns, signals, supervisor order, the log) is
tested deterministically against a fake clock in test_loop_logic.py. What is
left here needs the real plant or the real clock: balancing the rig, a killed
rig process, the rig's own record of what it received, the CLI.

A shared machine can stall this process for tens of ms, and a loaded one skips
deadlines. So each test checks in every attempt what holds whatever the timing
(the drives end disabled with zero torque, the rig never saw an unchecked
torque, the log matches the report), and decides whatever timing disturbs (the
stop reason, cycle counts, detection delays, agreement with an offline run)
by :func:`in_one_of`: it must hold in one of ``ATTEMPTS`` attempts. Where a
bound depends on how well the loop kept time, the run's own report decides
which applies: the idle bound, or (more than ``DISTURBED`` of the deadlines
missed) the bound measured on the loaded machine.
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

import sipfbm
from sipfbm.analysis.readers import read_log
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.sim import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor
from sipfbm.scenario.sensors import Sensors

Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
PARAMS = sipfbm.Parameters()
PAPER = sipfbm.LQRController(sipfbm.PAPER_K)
# This shared VM stalls for tens of ms now and then, which the default watchdog
# (20 ms) rightly turns into a stop. Tests whose subject is not the watchdog use a
# generous one, so that they test what they name.
PATIENT = Limits(read_timeout=0.2, max_late_periods=200)
# The rig's own watchdog (default 5 ms) is as patient there, as `sipfbm run` makes it (its --watchdog-ms).
ATTEMPTS = 3
#: A run that missed more than this share of its deadlines was disturbed by the machine's load: bounds on
#: what timing disturbs are then the loaded ones (measured with two CPU-bound processes on two cores,
#: where the loop missed 29-59 % of its deadlines and still balanced), not the idle ones.
DISTURBED = 0.05


def in_one_of(attempt):
    """Run ``attempt(i)`` until one returns no misses (at most ``ATTEMPTS`` times); fail with every miss if none held.

    ``attempt`` asserts what must hold in every attempt and returns a list of
    the timing-dependent bounds it missed.
    """
    misses = []
    for i in range(ATTEMPTS):
        miss = attempt(i)
        if not miss:
            if misses:  # shown in pytest's warnings summary: how close to the edge the machine ran
                warnings.warn(f"held at attempt {i + 1} of {ATTEMPTS}; missed before: {misses}", stacklevel=2)
            return
        misses.append(miss)
    pytest.fail(f"no attempt in {ATTEMPTS} held: {misses}")


def patient():
    return Supervisor(PATIENT, params=PARAMS)


class Recording:
    """A plant wrapper that records every call, in order."""

    def __init__(self, plant):
        self.plant = plant
        self.calls = []
        self.enabled = threading.Event()  # set when the loop enables the drives (the run has begun)

    def open(self):
        self.calls.append(("open",))
        self.plant.open()

    def read(self, timeout_s):
        return self.plant.read(timeout_s)

    def write(self, tau):
        self.calls.append(("write", np.array(tau, dtype=float)))
        self.plant.write(tau)

    def enable(self):
        self.calls.append(("enable",))
        self.plant.enable()
        self.enabled.set()

    def disable(self):
        self.calls.append(("disable",))
        self.plant.disable()

    def close(self):
        self.calls.append(("close",))
        self.plant.close()

    def kinds(self):
        return [c[0] for c in self.calls]

    def writes(self):
        return np.array([c[1] for c in self.calls if c[0] == "write"]).reshape(-1, 2)


def stats_at_close(sim: SimPlant) -> dict:
    """The rig's statistics as they stand when the loop closes the plant (filled in then)."""
    stats = {}
    real_close = sim.close

    def close_after_stats():
        stats.update(sim.stats())
        real_close()

    sim.close = close_after_stats
    return stats


def after_enable(plant: Recording, delay_s: float, action) -> threading.Thread:
    """Run ``action()`` in a thread ``delay_s`` after the loop enables the plant."""

    def run():
        plant.enabled.wait()
        time.sleep(delay_s)
        action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def rig_ended_safely(plant: Recording, stats: dict) -> bool:
    """The loop's last calls were disable and close, and the rig's drives are off with zero torque held."""
    return (plant.kinds()[-2:] == ["disable", "close"] and stats["enabled"] is False
            and stats["last_tau"] == [0.0, 0.0])


# ------------------------------------------------------------ balancing
def test_end_to_end_run_balances_and_its_log_matches_an_offline_simulation(tmp_path):
    """3 s from a 3 deg tilt on the simulated rig; the log follows the offline run of the same loop.

    The offline run has the same gains, encoders and velocity filter but ideal
    timing; the rig adds sampling jitter and the command latency. Measured over
    six runs on an idle machine: phi, theta within 0.32 deg (RMS 0.11 deg); q1, q2,
    which drift slowly on the encoder quantization, within 0.73 deg (RMS 0.32 deg).
    Bounds: about twice that. With two CPU-bound processes beside it (the loop
    missing 29-59 % of its deadlines), over 11 runs: phi, theta within 0.93 deg
    (RMS 0.24 deg), q1, q2 within 2.43 deg (RMS 0.63 deg); the loaded bounds are
    about 1.3 times that.
    """
    offline = sipfbm.simulate(sipfbm.SIPFBM(), PAPER, np.array(Z0), 3.2, 1e-3,
                              sensors=Sensors(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=20.0))
    idle = {"q1": (1.5, 0.6), "phi": (0.6, 0.25), "theta": (0.6, 0.25), "q2": (1.5, 0.6)}  # (max, RMS), deg
    loaded = {"q1": (3.0, 0.8), "phi": (1.2, 0.35), "theta": (1.2, 0.35), "q2": (3.0, 0.8)}

    def attempt(i):
        log = tmp_path / f"run{i}.csv"
        result = run_loop(SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout)), PAPER, patient(), duration_s=3.0, log=LogWriter(log))
        traj = read_log(log, params=PARAMS)
        assert np.all(np.isfinite(traj.z[:, :4]))
        if result.stop_reason != "completed":
            return [("stop", result.stop_reason)]
        assert len(traj.t) == result.cycles and result.cycles + result.deadlines_missed == 3000
        assert result.elapsed_s >= 3.0
        miss = []
        if not result.balanced or traj.tilt[-1] >= math.radians(0.5):  # an 86 ms stall at 2.8 s left 3 deg once
            miss.append(("final tilt", float(np.degrees(traj.tilt[-1])), float(result.late_us.max())))
        bounds = idle if result.missed_share < DISTURBED else loaded
        for j, name in enumerate(sipfbm.core.state.Q_NAMES):
            diff = np.degrees(traj.z[:, j] - np.interp(traj.t, offline.t, offline.z[:, j]))
            if np.abs(diff).max() >= bounds[name][0] or np.sqrt(np.mean(diff**2)) >= bounds[name][1]:
                miss.append((name, float(np.abs(diff).max()), float(np.sqrt(np.mean(diff**2)))))
        return miss

    in_one_of(attempt)


def test_packet_loss_is_counted_and_the_pendulum_still_balances():
    def attempt(i):
        sim = SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout, loss=0.05, seed=3 + i))
        stats = stats_at_close(sim)
        result = run_loop(sim, PAPER, patient(), duration_s=3.0)
        assert result.packets_lost >= stats["dropped_out"] > 0  # every answer the rig dropped was a lost read
        assert result.deadlines_missed >= result.packets_lost
        reads = result.cycles + result.packets_lost
        miss = [] if result.stop_reason == "completed" and result.balanced else [("stop", result.stop_reason)]
        if not result.packets_lost / reads > 0.06:  # about 10 %: a request or its answer lost (load adds more)
            miss.append(("lost", result.packets_lost, reads))
        return miss

    in_one_of(attempt)


def test_a_spinning_loop_with_locked_memory_balances_the_rig_and_reports_the_lock():
    """The loop never sleeps (spin >= period); what it says of the memory lock is what the kernel shows."""

    def attempt(i):
        seen = []

        def controller(t, y):
            if len(seen) < 2:  # the warm-up call (before the lock), then the first cycle (inside it)
                with open("/proc/self/status") as f:
                    seen.append(next(int(line.split()[1]) for line in f if line.startswith("VmLck:")))
            return PAPER(t, y)

        result = run_loop(SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout)), controller, patient(), duration_s=1.0, spin_s=2e-3,
                          lock_memory=True)
        if result.scheduler.endswith(", memory locked"):
            assert seen[1] > 0
        else:
            assert seen[1] == 0 and "memory not locked (mlockall" in result.scheduler
        return [] if result.stop_reason == "completed" and result.balanced else [("stop", result.stop_reason)]

    in_one_of(attempt)


def test_the_rig_applies_a_knock_shorter_than_its_tick(tmp_path):
    """A 0.1 ms knock (the rig's tick is 0.25 ms) placed between two ticks still pushes the pendulum,
    by about what the offline simulation of the same knock says."""
    knock = sipfbm.Knock(0.3001, 1e-4, (20.0, 0.0))
    z0 = sipfbm.PAPER_EQUILIBRIUM.tolist()
    offline = sipfbm.simulate(sipfbm.SIPFBM(), PAPER, np.array(z0), 0.8, 1e-3, knocks=[knock])
    expected = float(np.degrees(offline.tilt.max()))
    assert expected > 0.3

    def attempt(i):
        log = tmp_path / f"r{i}.csv"
        result = run_loop(SimPlant(RigConfig(z0=z0, watchdog_s=PATIENT.read_timeout, counts_per_rev=None, knocks=[knock.to_dict()])), PAPER,
                          patient(), duration_s=0.8, log=LogWriter(log))
        traj = read_log(log, params=PARAMS)
        assert traj.tilt[traj.t < 0.3].max() == 0.0  # upright and untouched before the knock
        if result.stop_reason != "completed":
            return [("stop", result.stop_reason)]
        peak = float(np.degrees(traj.tilt.max()))
        return [] if 0.5 * expected < peak < 2.0 * expected else [("peak", peak, expected)]

    in_one_of(attempt)


# ------------------------------------------------------------ faults on the real plant
def test_a_killed_rig_is_detected_at_the_next_read_and_the_log_survives(tmp_path):
    def attempt(i):
        log = tmp_path / f"run{i}.csv"
        plant = Recording(SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout)))
        killed = {}

        def kill():
            killed["t"] = time.perf_counter_ns()
            plant.plant.kill()

        after_enable(plant, 1.0, kill)
        # A killed rig's end of the socket pair closes, which the next read sees: detected by the plant, not by
        # the watchdog's timeout (a silent plant is the watchdog's test, with the fake clock).
        result = run_loop(plant, PAPER, patient(), duration_s=3.0, log=LogWriter(log))
        assert plant.kinds()[-2:] == ["disable", "close"]  # drives disabled (the disable zeroes the outputs first)
        rows = read_log(log, params=PARAMS)
        assert len(rows.t) == result.cycles and np.all(np.isfinite(rows.z[:, :4]))  # every cycle's row, flushed
        if not result.stop_reason.startswith("plant failed"):
            return [("stop", result.stop_reason)]
        # Seen at the first read after the rig's end of the socket pair closes ("plant failed", not the
        # watchdog's 200 ms). The kernel closes a killed process's descriptors only after it has torn down
        # its memory: 8-16 ms measured here from the kill (7-11 ms with the former UDP port), on an idle
        # machine too, so the bound leaves room for that, not for the loop.
        delay_ms = (result.stopped_at_ns - killed["t"]) / 1e6
        bound = 25.0 if result.missed_share < DISTURBED else 50.0
        miss = [] if 0 <= delay_ms < bound else [("delay ms", delay_ms, result.timing_warning())]
        if not 0.95 < result.elapsed_s < 1.3:  # about a second of run before the kill
            miss.append(("elapsed", result.elapsed_s))
        return miss

    in_one_of(attempt)


def test_a_forced_tilt_trips_the_supervisor_and_the_rig_ends_disabled(tmp_path):
    def attempt(i):
        sim = SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout))
        plant = Recording(sim)
        after_enable(plant, 0.5, lambda: sim.inject_tilt(math.radians(35.0), 0.0))
        stats = stats_at_close(sim)
        log = tmp_path / f"r{i}.csv"
        result = run_loop(plant, PAPER, patient(), duration_s=3.0, log=LogWriter(log))
        assert rig_ended_safely(plant, stats)
        np.testing.assert_array_equal(plant.writes()[-1], [0.0, 0.0])
        if not ("tilt" in result.stop_reason and "past the limit" in result.stop_reason):
            return [("stop", result.stop_reason)]
        rows = np.genfromtxt(log, delimiter=",", names=True)  # the tripping cycle is the log's last row
        assert rows["tripped"][-1] == 1 and rows["tau1"][-1] == 0.0 and rows["tau2"][-1] == 0.0
        assert abs(rows["phi"][-1]) > PATIENT.tilt_limit
        return []

    in_one_of(attempt)


def test_a_limit_violating_torque_never_reaches_the_rig():
    sim = SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout, report_limit=0.2))
    plant = Recording(sim)
    greedy = sipfbm.LQRController(50 * sipfbm.PAPER_K)  # asks for far more than the limit
    stats = stats_at_close(sim)
    result = run_loop(plant, greedy, Supervisor(Limits(tau_limit=0.2, read_timeout=0.2, max_late_periods=200),
                                                params=PARAMS), duration_s=0.5)
    sent = plant.writes()
    assert sent.size and np.abs(sent).max() <= 0.2 + 1e-15 and result.clipped > 0
    assert stats["over_limit"] == 0 and 0 < stats["max_abs_tau"] <= 0.2 + 1e-15  # the rig's own record
    assert rig_ended_safely(plant, stats)


def test_sigterm_stops_the_rig_with_zero_torque_last():
    def attempt(i):
        sim = SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout))
        plant = Recording(sim)
        stats = stats_at_close(sim)
        timer = after_enable(plant, 0.5, lambda: os.kill(os.getpid(), signal.SIGTERM))
        result = run_loop(plant, PAPER, patient(), duration_s=3.0)
        timer.join()
        assert rig_ended_safely(plant, stats)  # whatever stopped it, zero was the rig's last command
        if result.stop_reason != "stopped by SIGTERM":
            return [("stop", result.stop_reason)]
        assert np.any(plant.writes())  # it was balancing when the signal came
        return []

    in_one_of(attempt)


@pytest.mark.parametrize("call", [lambda p: p.read(1e-3), lambda p: p.write(np.zeros(2)), lambda p: p.enable(),
                                  lambda p: p.stats(), lambda p: p.inject_tilt(0.1, 0.0)])
def test_a_simulated_rig_used_before_open_says_so(call):
    from sipfbm.realtime.plant import PlantError

    plant = SimPlant(RigConfig(z0=Z0, watchdog_s=PATIENT.read_timeout))
    with pytest.raises(PlantError, match="not open: call open"):
        call(plant)
    plant.disable()  # harmless on a closed plant, like close()
    plant.close()


# ------------------------------------------------------------ the CLI
def test_cli_run_sigterm_exits_1_with_the_reason_and_the_report(tmp_path):
    def attempt(i):
        log = tmp_path / f"run{i}.csv"
        proc = subprocess.Popen([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "5", "--log", str(log),
                                 "--json", "--watchdog-ms", "200"],  # patient: see PATIENT
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60  # start-up (imports, maybe a JIT compile, the rig), then some balancing
        while (time.monotonic() < deadline and proc.poll() is None
               and (not log.exists() or log.read_text().count("\n") < 300)):
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 1, err
        summary = json.loads(out)
        for key in ("balanced", "max_tilt_deg", "period_p50_us", "period_p99_us", "worst_late_us", "overruns",
                    "packets_lost", "stop_reason", "elapsed_s", "deadlines_missed", "effective_rate_hz"):
            assert key in summary
        assert log.read_text().count("\n") - 1 == summary["cycles"]
        return [] if summary["stop_reason"] == "stopped by SIGTERM" else [("stop", summary["stop_reason"])]

    in_one_of(attempt)


def test_cli_run_json_summary_accounts_for_every_deadline(tmp_path):
    from sipfbm.cli.commands import main

    def attempt(i):
        proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "1", "--log",
                               str(tmp_path / f"r{i}.csv"), "--json", "--scenario", "paper-simulation",
                               "--watchdog-ms", "200"],
                              capture_output=True, text=True, timeout=60)
        summary = json.loads(proc.stdout)
        assert proc.returncode == (0 if summary["stop_reason"] == "completed" else 1), proc.stderr
        if summary["stop_reason"] != "completed":
            return [("stop", summary["stop_reason"])]
        assert summary["cycles"] + summary["deadlines_missed"] == 1000 and summary["elapsed_s"] >= 1.0
        assert summary["effective_rate_hz"] == pytest.approx(summary["cycles"] / summary["elapsed_s"])
        return []

    in_one_of(attempt)
    assert main(["run", "--loss", "2"]) == 2


def test_cli_run_with_almost_every_packet_lost_stops_on_the_watchdog(tmp_path, capsys):
    from sipfbm.cli.commands import main

    code = main(["run", "--loss", "0.99", "--duration", "2", "--log", str(tmp_path / "r.csv"), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 1 and summary["stop_reason"].startswith("watchdog: no reading from the plant")
    assert not summary["balanced"] and summary["deadlines_missed"] >= summary["packets_lost"] > 0


def test_cli_refuses_a_spin_that_rt_throttling_would_punish(monkeypatch, tmp_path, capsys):
    from sipfbm.cli.commands import main
    from sipfbm.realtime import scheduling

    monkeypatch.setattr(scheduling, "rt_throttling", lambda: 0.95)
    log = tmp_path / "r.csv"
    assert main(["run", "--spin-us", "1000", "--log", str(log)]) == 2  # the CLI's default is SCHED_FIFO 50
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--spin-us" in err and "throttling" in err
    assert not log.exists()
    assert main(["run", "--spin-us", "-5", "--log", str(log)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'--spin-us'" in err and "x>=0" in err  # refused by the option's range
    assert not log.exists()


@pytest.mark.parametrize("bad", [dict(tau_limit=0.0), dict(tilt_limit=-1.0), dict(max_late_periods=0)])
def test_bad_limits_are_named(bad):
    with pytest.raises(sipfbm.SettingsError, match=list(bad)[0]):
        Limits(**bad)
