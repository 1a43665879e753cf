"""The loop and the simulated rig under a hostile or careless user (issue 9, findings 12-18), in real processes.

A killed loop (SIGKILL), a terminal's Ctrl-C to the whole process group, Ctrl-C hammered, other processes
flooding whatever UDP port they find (there is none: the loop and the rig talk over a socket pair), junk on
the loop's own channel, a rig whose model fails, a disk that fills up. What is checked in every attempt is what
must hold whatever the machine's load (the rig ends at zero torque and disabled, nothing foreign is
applied, the report is printed); bounds on times are decided by :func:`in_one_of` as in test_runtime.py.
Each test stops by itself: bounded counts of signals and datagrams, and timeouts on every wait.
"""

import json
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import sipfbm
from sipfbm.core.outputs import dumps
from sipfbm.analysis.readers import read_log
from sipfbm.realtime import protocol as P
from sipfbm.realtime.plant import PlantError
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.sim import RigConfig, SimPlant

from .test_runtime import DISTURBED, PARAMS, PAPER, PATIENT, Z0, Recording, after_enable, in_one_of, patient, \
    stats_at_close

CHILD = Path(__file__).with_name("loop_child.py")
FLOODER = Path(__file__).with_name("flood_child.py")
PATIENT_RIG = dict(z0=Z0, watchdog_s=PATIENT.read_timeout)


def readline_within(stream, timeout_s):
    """The next line of a child's pipe, or fail after ``timeout_s`` (never hang the suite)."""
    ready, _, _ = select.select([stream], [], [], timeout_s)
    assert ready, f"no line from the child within {timeout_s} s"
    return stream.readline()


def ask_stats(sock, token, timeout_s=0.5):
    """The rig's statistics, asked from this process on ``sock``: a copy of the loop's end of the socket pair,
    passed by the loop (a monitor with the token; only while no one else reads that end)."""
    sock.setblocking(True)
    sock.settimeout(timeout_s)
    sock.send(P.request(P.STATS, token))
    while True:
        data = sock.recv(65536)
        if data[:1] == P.JSON:
            return json.loads(data[1:])


def process_gone(pid):
    """True when ``pid`` has exited (gone, or a zombie no one has reaped yet)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def start_child(duration_s=10.0, grace_s=0.0, monitor=None, **popen):
    """The loop process, and what it said when it enabled the drives; with ``monitor`` (one end of a socket pair
    of this process), the loop sends a copy of its end of the rig's socket pair on its other end."""
    args = [sys.executable, str(CHILD), str(duration_s), str(grace_s)]
    if monitor is not None:
        args.append(str(monitor.fileno()))
        popen["pass_fds"] = (monitor.fileno(),)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)
    line = readline_within(proc.stdout, 120)
    assert line, proc.stderr.read()
    return proc, json.loads(line)["enabled"]


# ------------------------------------------------------------ 14: the loop killed
def test_a_sigkilled_loop_leaves_the_rig_at_zero_torque_disabled_and_the_rig_exits():
    """The rig sees its parent's end when the kernel closes the killed process's files (the end of the rig's
    stdin), which comes after it has torn down the process's memory: measured 5.8-12.5 ms after the kill here
    (the rig itself gone 11-44 ms after it, with no grace). The bound, 50 ms, is the issue's; the rig's exit
    is bounded by its grace (1 s here, so that its statistics can be seen) plus 2 s. The test holds a copy of
    the loop's end of the socket pair (to ask for the statistics), so the rig sees the end of its stdin, not
    of its socket (test_the_end_of_the_loops_socket_ends_the_rigs_process is the other way)."""

    def attempt(i):
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        proc, rig = start_child(grace_s=1.0, monitor=theirs)
        theirs.close()
        token = bytes.fromhex(rig["token"])
        _, fds, _, _ = socket.recv_fds(mine, 64, 1)
        loop_end = socket.socket(fileno=fds[0])
        try:
            before = json.loads(readline_within(proc.stdout, 60))["balancing"]
            assert before["enabled"] and before["fault"] is None and before["commands"] > 0
            t_kill = time.monotonic_ns()
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
            deadline = time.monotonic() + 0.8
            while True:
                after = ask_stats(loop_end, token)
                if not after["enabled"] or time.monotonic() > deadline:
                    break
                time.sleep(0.005)
            assert after["fault"] == "its parent process is gone" and not after["enabled"]
            assert after["tau"] == [0.0, 0.0] and after["last_tau"] == [0.0, 0.0]
            delay_ms = (after["fault_at_ns"] - t_kill) / 1e6
            deadline = time.monotonic() + 3.0
            while not process_gone(rig["rig_pid"]) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert process_gone(rig["rig_pid"]), "the orphaned rig is still running"
        finally:
            loop_end.close()
            mine.close()
            if proc.poll() is None:
                proc.kill()
            proc.communicate(timeout=10)
        return [] if 0 <= delay_ms < 50 else [("stopped after the kill, ms", delay_ms)]

    in_one_of(attempt)


def test_the_end_of_the_loops_socket_ends_the_rigs_process():
    """The loop's end of the socket pair closed (its stdin still open, its parent alive): the rig stops and exits."""
    sim = SimPlant(RigConfig(**PATIENT_RIG))
    sim.open()
    try:
        sim.enable()
        sim.write(np.array([0.05, 0.0]))
        sim.sock.close()
        sim.sock = None
        sim.proc.wait(timeout=30)  # generous: only that it ends, on a loaded machine
        assert sim._fate() == ("it exited with status 0: sipfbm rig: the loop's end of its socket pair is closed; "
                               "torque zeroed, drives disabled")
    finally:
        sim.close()


def test_the_rigs_own_watchdog_stops_it_when_the_loop_falls_silent():
    """No command for the rig's watchdog time (default 5 ms): zero torque, disabled, and the loop is told why."""

    def attempt(i):
        sim = SimPlant(RigConfig(z0=Z0))
        sim.open()
        try:
            sim.enable()
            sim.read(0.1)
            sim.write(np.array([0.05, 0.0]))
            t_write = time.monotonic_ns()
            time.sleep(0.1)  # the loop hangs
            stats = sim.stats()
            assert not stats["enabled"] and stats["tau"] == [0.0, 0.0]
            assert stats["fault"].startswith("watchdog: no command for ") and "(its limit 5 ms)" in stats["fault"]
            with pytest.raises(PlantError, match="^the simulated rig stopped: watchdog: no command for"):
                sim.read(0.1)
            sim.enable()
            sim.write(np.array([0.05, 0.0]))
            assert sim.stats()["tau"] == [0.0, 0.0] and not sim.stats()["enabled"]  # for good
        finally:
            sim.disable()
            sim.close()
        delay_ms = (stats["fault_at_ns"] - t_write) / 1e6
        return [] if 5.0 <= delay_ms < 50.0 else [("watchdog fired after, ms", delay_ms)]

    in_one_of(attempt)


# ------------------------------------------------------------ 15: Ctrl-C to the whole process group
def test_ctrl_c_to_the_process_group_stops_the_loop_and_the_loop_stops_the_rig():
    def attempt(i):
        proc, rig = start_child(start_new_session=True)  # a group of its own, as a terminal's foreground job
        time.sleep(0.3)
        os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C: every process of the group
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        end = json.loads(out.splitlines()[-1])
        rig_at_close = end["rig_at_close"]
        # the rig lived through the signal and received the zero command and the disable
        assert rig_at_close["fault"] is None and not rig_at_close["enabled"] and rig_at_close["tau"] == [0.0, 0.0]
        assert rig_at_close["last_tau"] == [0.0, 0.0] and rig_at_close["commands"] > 0
        assert process_gone(rig["rig_pid"])
        return [] if end["result"]["stop_reason"] == "stopped by SIGINT" else [("stop", end["result"])]

    in_one_of(attempt)


@pytest.mark.parametrize("when", ["start-up", "run"])
def test_cli_ctrl_c_to_the_process_group_says_sigint(tmp_path, when):
    def attempt(i):
        log = tmp_path / f"r{when}{i}.csv"
        proc = subprocess.Popen([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "5", "--log", str(log),
                                 "--json", "--watchdog-ms", "200", "--rt-priority", "0"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            assert readline_within(proc.stderr, 120).startswith("running ")  # after the settings, before the rig
            if when == "run":
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline and (not log.exists() or log.read_text().count("\n") < 300):
                    time.sleep(0.02)
            os.killpg(proc.pid, signal.SIGINT)
            out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 1, err
        summary = json.loads(out)
        assert "Traceback" not in err and "aborted" not in err
        if when == "start-up":
            assert summary["cycles"] < 300
        return [] if summary["stop_reason"] == "stopped by SIGINT" else [("stop", summary["stop_reason"])]

    in_one_of(attempt)


# ------------------------------------------------------------ 13: Ctrl-C hammered
def test_cli_sigint_every_2_ms_stops_once_and_reports(tmp_path):
    def attempt(i):
        log = tmp_path / f"r{i}.csv"
        proc = subprocess.Popen([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "5", "--log", str(log),
                                 "--json", "--watchdog-ms", "200", "--rt-priority", "0"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while (time.monotonic() < deadline and proc.poll() is None
               and (not log.exists() or log.read_text().count("\n") < 300)):
            time.sleep(0.02)
        sent = 0
        while sent < 400 and proc.poll() is None:  # the child is not reaped before poll() says so: its pid is ours
            os.kill(proc.pid, signal.SIGINT)
            sent += 1
            time.sleep(0.002)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 1, err
        assert "Traceback" not in err and "Exception ignored" not in err and "aborted" not in err
        summary = json.loads(out)
        side = json.loads((tmp_path / f"r{i}.csv.json").read_text())
        assert side["summary"]["stop_reason"] == summary["stop_reason"]
        assert len(read_log(log, params=PARAMS).t) == summary["cycles"]
        miss = [] if summary["stop_reason"] == "stopped by SIGINT" else [("stop", summary["stop_reason"])]
        if sent < 10:  # the shutdown itself was hammered
            miss.append(("signals sent", sent))
        return miss

    in_one_of(attempt)


# ------------------------------------------------------------ 16: datagrams from other processes
def rig_sockets(pid):
    """A process's sockets: ``{inode: (type, path)}`` of those in /proc/net/unix, and the inodes of the others."""
    from .flood_child import socket_inodes

    inodes = socket_inodes(pid)
    with open("/proc/net/unix") as f:
        rows = [row.split() for row in f.read().splitlines()[1:]]
    unix = {int(row[6]): (int(row[4], 16), row[7] if len(row) > 7 else "") for row in rows if int(row[6]) in inodes}
    return unix, inodes - set(unix)


def test_the_rig_holds_one_unnamed_socket_pair_end_and_no_inet_socket():
    """The rig's only socket is its end of the pair (SOCK_SEQPACKET, no path); none of its descriptors is in any
    table of inet sockets (UDP, TCP, raw; IPv4 and IPv6): nothing listens, there is no port to flood."""
    from .flood_child import INET_TABLES, table

    sim = SimPlant(RigConfig(z0=Z0))
    sim.open()
    try:
        unix, others = rig_sockets(sim.proc.pid)
        inet = set().union(*(table(path) for path in INET_TABLES))
        assert list(unix.values()) == [(socket.SOCK_SEQPACKET, "")] and not others, (unix, others)
        assert not (set(unix) | others) & inet
        assert sim.sock.family == socket.AF_UNIX and sim.sock.getpeername() == ""
        sim.enable()
        sim.read(1.0)  # and it serves on that socket
    finally:
        sim.close()


def test_the_flooder_finds_and_floods_a_udp_port_of_this_process():
    """The check of the test below can fail: a UDP socket bound on 127.0.0.1 here is found and flooded."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bait:
        bait.bind(("127.0.0.1", 0))
        bait.settimeout(60)
        port = bait.getsockname()[1]
        flooder = subprocess.Popen([sys.executable, str(FLOODER), str(os.getpid())], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, text=True)
        try:
            bait.recv(512)  # junk arrived (or socket.timeout)
        finally:
            out, _ = flooder.communicate(timeout=60)  # its stdin closed: it stops and reports
    report = json.loads(out)
    assert report["ports"] == {str(port): [os.getpid()]} and report["sent"] > 0


def test_a_cli_run_on_the_sim_plant_leaves_nothing_to_flood(tmp_path):
    """`sipfbm run --plant sim` for 1 s while another process floods, at full rate, every UDP port of this test's
    process tree (flood_child.py): the run's processes hold none (the rig was on one, and such a flood stopped a
    run within 3 s: "no reading from the plant for 20.0 ms"), so the flood is a no-op and the run completes."""

    def attempt(i):
        flooder = subprocess.Popen([sys.executable, str(FLOODER), str(os.getpid())], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, text=True)
        try:
            run = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--plant", "sim", "--duration", "1",
                                  "--json", "--log", str(tmp_path / f"r{i}.csv"), "--rt-priority", "0",
                                  "--watchdog-ms", "200"],  # patient: see PATIENT
                                 capture_output=True, text=True, timeout=300)
        finally:
            out, _ = flooder.communicate(timeout=60)
        report = json.loads(out)
        rigs = [pid for pid, cmdline in report["pids"].items() if "sipfbm.realtime.sim.server" in cmdline]
        assert rigs and report["scans"] > 1, report  # the flooder looked while the rig ran
        assert {port: pids for port, pids in report["ports"].items() if set(pids) - {os.getpid()}} == {}, report
        assert "Traceback" not in run.stderr, run.stderr
        summary = json.loads(run.stdout)
        return [] if run.returncode == 0 and summary["stop_reason"] == "completed" else \
            [("stop", run.returncode, summary["stop_reason"])]

    in_one_of(attempt)


def flood(sock, n, stop_after_s):
    """``n`` datagrams to the rig on ``sock`` (a copy of the loop's own end: no other socket reaches the rig):
    half random bytes, half well-formed requests with a wrong token (torques of 0.9 N m, disables, quits, tilts
    of 0.5 rad); ten per ms; returns how many went."""
    rng = random.Random(16)
    kinds = P.REQUESTS + (b"?", b"")
    foreign = [(P.WRITE, (1, 0.9, -0.9)), (P.DISABLE, ()), (P.QUIT, ()), (P.TILT, (0.5, 0.5)), (P.ENABLE, ()),
               (P.READ, (1,)), (P.STATS, ())]
    sent = 0
    end = time.monotonic() + stop_after_s
    with socket.socket(fileno=os.dup(sock.fileno())) as s:
        for j in range(n):
            if time.monotonic() > end:
                break
            if j % 2:
                data = rng.choice(kinds) + rng.randbytes(rng.randrange(0, 60))
            else:
                kind, fields = rng.choice(foreign)
                data = P.request(kind, rng.randbytes(P.TOKEN_BYTES), *fields)
            try:
                s.send(data)
                sent += 1
            except BlockingIOError:
                pass  # the rig's queue is full (it shares the loop's end's non-blocking mode): not sent
            if j % 10 == 9:
                time.sleep(0.001)
    return sent


def test_a_flood_of_foreign_datagrams_neither_crashes_nor_moves_the_rig():
    """Junk on the loop's own channel (what a bug in the loop's process could send): no other process can."""

    def attempt(i):
        sim = SimPlant(RigConfig(**PATIENT_RIG))
        plant = Recording(sim)
        stats = stats_at_close(sim)
        sent = []
        after_enable(plant, 0.3, lambda: sent.append(flood(sim.sock, 3000, 3.0)))
        result = run_loop(plant, PAPER, patient(), duration_s=1.5)
        assert sent and stats, result.stop_reason
        dropped = stats["malformed"] + stats["foreign"]
        assert 0 < dropped <= sent[0] and stats["fault"] is None
        assert stats["foreign"] > 0 and stats["malformed"] > 0
        writes = plant.writes()
        # every torque the rig applied was the loop's: nothing larger than what the loop sent
        assert stats["max_abs_tau"] <= np.abs(writes).max() < 0.9 and stats["over_limit"] == 0
        assert stats["commands"] <= len(writes) + 1  # and the zero command of the disable
        miss = [] if result.stop_reason == "completed" and result.balanced else [("stop", result.stop_reason)]
        if dropped < sent[0] // 2:  # a loaded machine's socket buffer may overflow; most must arrive
            miss.append(("dropped of sent", dropped, sent[0]))
        return miss

    in_one_of(attempt)


def test_the_three_datagrams_that_crashed_the_rig_leave_it_standing():
    sim = SimPlant(RigConfig(z0=Z0))
    sim.open()
    try:
        for data in (b"R", b"W12", b"T1"):
            sim.sock.send(data)
        time.sleep(0.05)
        stats = sim.stats()
        assert stats["malformed"] == 3 and stats["fault"] is None and sim.proc.poll() is None
        sim.read(0.1)
    finally:
        sim.close()


def test_the_token_is_not_on_the_rigs_command_line():
    sim = SimPlant(RigConfig(z0=Z0))
    sim.open()
    try:
        with open(f"/proc/{sim.proc.pid}/cmdline", "rb") as f:
            cmdline = f.read()
        assert sim.token.hex().encode() not in cmdline and sim.token not in cmdline
        assert os.getsid(sim.proc.pid) == sim.proc.pid  # a session of its own: away from the terminal's signals
    finally:
        sim.close()


def test_a_rig_that_dies_says_why_in_the_stop_reason():
    def attempt(i):
        sim = SimPlant(RigConfig(**PATIENT_RIG))
        plant = Recording(sim)
        after_enable(plant, 0.3, lambda: os.kill(sim.proc.pid, signal.SIGTERM))
        result = run_loop(plant, PAPER, patient(), duration_s=3.0)
        assert plant.kinds()[-2:] == ["disable", "close"]
        reason = result.stop_reason
        said = "sipfbm rig: stopped by SIGTERM; torque zeroed, drives disabled"
        if reason.startswith("plant failed: the simulated rig stopped: stopped by SIGTERM"):
            return []  # a read answered between its stop and its exit
        if reason.startswith("plant failed: the simulated rig is not answering (its end of the socket pair is "
                             "closed); it exited with status 0: " + said):
            return []
        return [("stop", reason)]

    in_one_of(attempt)


def test_a_rig_that_cannot_start_says_why():
    sim = SimPlant(RigConfig(z0=Z0, knocks=[{"t": "soon", "duration": 0.1, "force": [1.0, 0.0]}]))
    with pytest.raises(PlantError, match=r"^the simulated rig did not start: it exited with status 1: .*t"):
        sim.open()
    sim.close()


# ------------------------------------------------------------ 17, 18: the rig's reading or model fails
def test_a_nan_tilt_is_the_plants_failure_and_the_report_stays_finite(tmp_path):
    def attempt(i):
        sim = SimPlant(RigConfig(**PATIENT_RIG))
        plant = Recording(sim)
        after_enable(plant, 0.3, lambda: sim.inject_tilt(math.nan, 0.0))
        result = run_loop(plant, PAPER, patient(), duration_s=2.0)
        text = dumps(result.summary())
        assert "NaN" not in text and math.isfinite(result.max_tilt_deg)
        assert plant.kinds()[-2:] == ["disable", "close"]
        ok = (result.stop_reason.startswith("plant failed: a reading that is not finite")
              or result.stop_reason.startswith("plant failed: the simulated rig stopped: its model failed: "
                                               "the state became non-finite"))
        return [] if ok else [("stop", result.stop_reason)]

    in_one_of(attempt)


def test_a_rig_whose_model_fails_stops_the_run_as_a_plant_failure():
    z0 = list(Z0)
    z0[4] = z0[7] = 1e300  # rates the scenario files refuse, but the API's RigConfig takes
    sim = SimPlant(RigConfig(z0=z0, watchdog_s=PATIENT.read_timeout))
    result = run_loop(sim, PAPER, patient(), duration_s=1.0)
    assert result.stop_reason.startswith("plant failed: the simulated rig stopped: its model failed: ")
    assert "(kernel status " in result.stop_reason and not result.balanced


def test_cli_run_of_a_scenario_the_rig_cannot_integrate_exits_1(tmp_path):
    scenario = tmp_path / "fast.toml"
    scenario.write_text('description = "rates at the largest a scenario accepts"\nt_final = 1.0\ndt = 0.001\n'
                        'gains = "paper"\nz0_deg = [0.0, 3.0, 0.0, 90.0, 1e12, 0.0, 0.0, 1e12]\n')
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "1", "--json", "--scenario",
                           str(scenario), "--log", str(tmp_path / "r.csv"), "--rt-priority", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    summary = json.loads(proc.stdout)
    # A plant failure either way, depending on which the loop meets first: the rig's model failing, or a
    # reading of exploded (finite) angles that no encoder can give (a CI run met the second).
    reason = summary["stop_reason"]
    assert reason.startswith("plant failed: the simulated rig stopped: its model failed: ") or \
        reason.startswith("plant failed: a reading no encoder can give"), reason


# ------------------------------------------------------------ 12: a disk that fills up, for real
@pytest.fixture
def tiny_filesystem(small_tmpfs):
    """A 100 kB tmpfs that fills up mid-write (conftest.small_tmpfs)."""
    return small_tmpfs("100k")


def test_cli_run_on_a_disk_that_fills_up_stops_safely_and_reports(tiny_filesystem):
    log = tiny_filesystem / "r.csv"
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "5", "--json", "--log", str(log),
                           "--watchdog-ms", "200", "--rt-priority", "0"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["stop_reason"] == f"log: No space left on device ({log})"
    assert 0 < summary["cycles"] < 5000 and "Traceback" not in proc.stderr
    side = json.loads((tiny_filesystem / "r.csv.json").read_text())  # the summary reached it, in its reserved space
    assert side["summary"]["stop_reason"] == summary["stop_reason"] and side["summary"]["cycles"] == summary["cycles"]
    assert sorted(p.name for p in tiny_filesystem.iterdir()) == ["r.csv", "r.csv.json"]
    traj = read_log(log, params=PARAMS)  # every complete row
    assert 0 < len(traj.t) <= summary["cycles"]
