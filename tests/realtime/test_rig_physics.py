"""The simulated rig in process: its physics without sockets or clocks, and its dispatch table on a socket pair."""

import json
import math
import select
import socket

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sipfbm
from sipfbm.scenario.disturbances import Knock, force_schedule
from sipfbm.realtime import protocol as P
from sipfbm.core.errors import SettingsError
from sipfbm.realtime.sim import LOOP_END_CLOSED, RigConfig, RigPhysics, RigServer, socket_pair

Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
UPRIGHT = sipfbm.PAPER_EQUILIBRIUM.tolist()
STEP = 2 * math.pi / 4096


def test_the_pendulum_is_held_until_the_first_enable():
    rig = RigPhysics(RigConfig(z0=Z0))
    for _ in range(400):
        rig.step()
    assert rig.tick == 0 and rig.t == 0.0 and rig.z.tolist() == Z0  # held by hand: no time, no motion
    assert rig.enable() is True and rig.enable() is False  # only the first enable starts the physics
    for _ in range(400):  # 0.1 s, no torque: a 3 deg tilt falls further
        rig.step()
    assert rig.tick == 400 and rig.t == pytest.approx(0.1)
    assert rig.z[1] > math.radians(3.0) and rig.status == "ok"


def test_torque_is_ignored_while_disabled_and_zeroed_by_disable():
    rig = RigPhysics(RigConfig(z0=UPRIGHT))
    assert rig.command(0.3, -0.2) is False and rig.tau.tolist() == [0.0, 0.0]  # not enabled yet
    rig.enable()
    assert rig.command(0.3, -0.2) is True and rig.tau.tolist() == [0.3, -0.2]
    rig.disable()
    assert rig.tau.tolist() == [0.0, 0.0] and rig.command(0.5, 0.5) is False and rig.tau.tolist() == [0.0, 0.0]
    held = RigPhysics(RigConfig(z0=UPRIGHT))  # a disabled rig after its start stays upright: no torque acts
    held.enable()
    held.disable()
    for _ in range(100):
        held.step()
    np.testing.assert_allclose(held.z, UPRIGHT, atol=1e-12)


def test_a_held_torque_moves_the_arms():
    rig = RigPhysics(RigConfig(z0=UPRIGHT))
    rig.enable()
    rig.command(0.05, 0.0)
    for _ in range(40):
        rig.step()
    assert rig.z[4] > 0 and rig.z[0] > 0  # q1 accelerates in the torque's direction


@pytest.mark.parametrize("t, duration", [(0.30013, 1e-4), (0.3, 0.02), (0.30001, 0.0123)])
def test_the_ticks_receive_a_knocks_exact_impulse(t, duration):
    knock = Knock(t, duration, (20.0, -5.0))
    rig = RigPhysics(RigConfig(z0=UPRIGHT, knocks=[knock.to_dict()]))
    ticks = np.arange(int(0.4 / rig.tick_s))
    F = np.array([rig.force(int(i))[0].copy() for i in ticks])
    np.testing.assert_allclose(F.sum(axis=0) * rig.tick_s, knock.impulse(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(F, force_schedule([knock], ticks * rig.tick_s, rig.tick_s), atol=1e-12)  # one rule
    assert rig.arm == 2 * sipfbm.Parameters().lcp  # the default arm: the tip


def test_a_knock_pushes_the_pendulum_when_it_comes_and_not_before():
    knocked = RigPhysics(RigConfig(z0=UPRIGHT, counts_per_rev=None, knocks=[{"t": 0.01, "duration": 1e-3,
                                                                           "force": [5.0, 0.0]}]))
    quiet = RigPhysics(RigConfig(z0=UPRIGHT, counts_per_rev=None))
    for rig in (knocked, quiet):
        rig.enable()
        for _ in range(40):  # 10 ms: up to the knock
            rig.step()
    np.testing.assert_array_equal(knocked.z, quiet.z)
    for rig in (knocked, quiet):
        for _ in range(40):
            rig.step()
    assert np.abs(knocked.z[1:3]).max() > 1e-4 and np.abs(quiet.z[1:3]).max() < 1e-12


def test_knocks_come_from_their_dict_form_and_act_at_one_arm():
    k = {"t": 0.1, "duration": 0.01, "force": [1.0, 0.0], "arm": 0.2}
    assert RigPhysics(RigConfig(knocks=[k])).arm == 0.2
    with pytest.raises(sipfbm.SettingsError, match="same point"):  # today's simulate refuses this too
        RigPhysics(RigConfig(knocks=[k, dict(k, t=0.5, arm=None)]))
    with pytest.raises(sipfbm.SettingsError, match="unknown knock key 'when'"):
        RigPhysics(RigConfig(knocks=[dict(k, when=1.0)]))


def test_the_encoders_quantize_and_exact_angles_are_exact():
    z = [0.1234, 0.0101, -0.0203, 1.5]
    rig = RigPhysics(RigConfig(z0=z + [0.0] * 4))
    counts = np.asarray(rig.angles()) / STEP
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(np.asarray(rig.angles()) - z) <= STEP / 2)
    assert RigPhysics(RigConfig(z0=z + [0.0] * 4, counts_per_rev=None)).angles() == tuple(z)


def test_tilt_injection_sets_the_tilt():
    rig = RigPhysics(RigConfig(z0=UPRIGHT, counts_per_rev=None))
    rig.set_tilt(0.5, -0.25)
    assert rig.angles()[1:3] == (0.5, -0.25)


def test_the_rig_of_a_scenario_lives_as_long_as_the_run():
    from sipfbm.scenario import spec as sc

    experiment = sc.load("paper-experiment")
    cfg = RigConfig.for_scenario(experiment, duration_s=3000.0, loss=0.05, seed=4)
    assert cfg.max_runtime_s > 3000.0  # the default of 600 s would end an hour-long run
    np.testing.assert_allclose(cfg.z0, experiment.z0)
    assert [Knock.from_dict(k) for k in cfg.knocks] == list(experiment.knocks)  # arm included
    assert cfg.params["mp"] == experiment.params.mp and (cfg.loss, cfg.seed) == (0.05, 4)
    assert cfg.counts_per_rev == list(experiment.sensors.counts_per_rev)
    json.dumps(cfg.knocks)  # JSON-ready for the rig's process


# ------------------------------------------------------------ the dispatch table, on a socket pair
TOKEN = bytes(range(16))


def make_server(parent_pipe=None, parent_pid=None, **config):
    """A rig server on one end of a new socket pair, and the loop's end (1 s timeout): ``(server, client)``."""
    cfg = RigConfig(z0=Z0, **config)
    client, rig_end = socket_pair()
    client.settimeout(1.0)
    server = RigServer(cfg, RigPhysics(cfg), sock=rig_end, token=TOKEN, parent_pipe=parent_pipe,
                       parent_pid=parent_pid)
    return server, client


def close(server, client):
    client.close()
    server.sock.close()


@pytest.fixture
def rig_and_client():
    server, client = make_server()
    yield server, client
    close(server, client)


def deliver(server, client, payload):
    """Send ``payload`` and let the server handle it; the server's answer to continue (False: quit)."""
    client.send(payload)
    select.select([server.sock], [], [], 1.0)
    return server.receive()


def req(kind, *fields, token=TOKEN):
    return P.request(kind, token, *fields)


def test_every_request_kind_has_a_handler(rig_and_client):
    server, _ = rig_and_client
    assert set(server.handlers) == set(P.REQUESTS) == {P.READ, P.WRITE, P.ENABLE, P.DISABLE, P.STATS, P.TILT, P.QUIT}


def test_the_server_dispatches_reads_writes_enable_disable_stats_and_quit(rig_and_client):
    server, client = rig_and_client
    assert deliver(server, client, P.read_request(TOKEN, 7))
    seq, t_ns, angles = P.parse_measurement(client.recv(256))
    assert seq == 7 and angles == server.physics.angles()
    assert deliver(server, client, P.write_request(TOKEN, 7, 0.4, 0.0))  # before enable: ignored, counted
    assert server.physics.tau.tolist() == [0.0, 0.0] and server.stats["torques_after_disable"] == 1
    assert deliver(server, client, req(P.ENABLE)) and server.physics.started
    assert deliver(server, client, P.write_request(TOKEN, 8, 0.4, -0.1))
    assert server.physics.tau.tolist() == [0.4, -0.1] and server.stats["last_tau"] == [0.4, -0.1]
    assert deliver(server, client, req(P.DISABLE)) and server.physics.tau.tolist() == [0.0, 0.0]
    assert deliver(server, client, P.tilt_request(TOKEN, 0.2, 0.0)) and server.physics.z[1] == 0.2
    assert deliver(server, client, req(P.STATS))
    reply = client.recv(65536)
    stats = json.loads(reply[1:])
    assert reply[:1] == P.JSON and stats["enabled"] is False and stats["commands"] == 2 and stats["reads"] == 1
    assert stats["malformed"] == stats["foreign"] == 0 and stats["fault"] is None
    assert deliver(server, client, req(P.QUIT)) is False


def test_a_reading_is_stamped_with_the_time_of_the_state_it_reports(rig_and_client):
    # The rig's physics advances in ticks; a reading reports the state after the last tick, so its time is
    # that tick's (not the arrival of the request, up to a tick later: identification would pair the angles
    # with the wrong times).
    server, client = rig_and_client
    assert deliver(server, client, req(P.ENABLE))
    for _ in range(7):
        server.physics.step()
    assert deliver(server, client, P.read_request(TOKEN, 1))
    _, t_ns, angles = P.parse_measurement(client.recv(256))
    assert t_ns == 7 * server.tick_ns and angles == server.physics.angles()


# ------------------------------------------------------------ datagrams from anywhere (finding 16)
@pytest.mark.parametrize("payload", [b"", b"R", b"W12", b"T1", b"?", b"E", b"Q", b"S", b"R" + TOKEN,
                                     b"W" + TOKEN + b"\0" * 19, b"T" + TOKEN + b"\0" * 17, b"E" + TOKEN + b"x",
                                     P.write_request(TOKEN, 1, math.nan, 0.0), P.write_request(TOKEN, 1, 0.0, math.inf),
                                     b"\xff" * 300])
def test_a_malformed_datagram_is_dropped_and_counted(rig_and_client, payload):
    server, client = rig_and_client
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
    assert deliver(server, client, payload)  # the rig goes on (a Q without the token does not end it)
    assert server.stats["malformed"] + server.stats["foreign"] == 1
    assert server.physics.tau.tolist() == [0.1, 0.2] and server.physics.enabled and server.stats["commands"] == 1


@pytest.mark.parametrize("kind, fields", [(P.WRITE, (1, 0.9, -0.9)), (P.DISABLE, ()), (P.QUIT, ()),
                                          (P.TILT, (0.5, 0.0)), (P.ENABLE, ()), (P.READ, (3,)), (P.STATS, ())])
def test_a_well_formed_request_without_the_token_is_foreign(rig_and_client, kind, fields):
    server, client = rig_and_client
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
    z = server.physics.z
    assert deliver(server, client, P.request(kind, bytes(16), *fields))
    assert server.stats["foreign"] == 1 and server.stats["malformed"] == 0
    assert server.physics.tau.tolist() == [0.1, 0.2] and server.physics.enabled
    np.testing.assert_array_equal(server.physics.z, z)
    client.settimeout(0.05)
    with pytest.raises(socket.timeout):  # no answer either
        client.recv(256)


def test_the_rigs_socket_has_no_address_that_another_socket_could_send_to(rig_and_client):
    """The rig's end of the pair is unnamed: no address to send to, and a send to its empty name is refused."""
    server, client = rig_and_client
    assert server.sock.getsockname() == "" and client.getpeername() == ""
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as other, pytest.raises(OSError):
        other.sendto(req(P.DISABLE), server.sock.getsockname())
    assert deliver(server, client, req(P.STATS))  # the loop's end still reaches it
    assert json.loads(client.recv(65536)[1:])["foreign"] == 0


@pytest.mark.parametrize("family, kind", [(socket.AF_INET, socket.SOCK_DGRAM), (socket.AF_INET, socket.SOCK_STREAM),
                                          (socket.AF_UNIX, socket.SOCK_DGRAM)])
def test_the_rig_serves_no_socket_but_a_socket_pairs_end(family, kind):
    cfg = RigConfig(z0=Z0)
    with socket.socket(family, kind) as sock, pytest.raises(SettingsError, match="^the rig serves one end of a "
                                                                                 "socket pair"):
        RigServer(cfg, RigPhysics(cfg), sock=sock, token=TOKEN)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80))
def test_any_bytes_leave_the_rig_standing(data):
    server, client = make_server()
    try:
        assert deliver(server, client, data)
        assert server.stats["malformed"] + server.stats["foreign"] == (0 if _is_request(data) else 1)
    finally:
        close(server, client)


def _is_request(data):
    try:
        P.parse_request(data, TOKEN)
    except P.DatagramError:
        return False
    return True


# ------------------------------------------------------------ the rig's own safety (findings 14, 18)
def test_the_rigs_watchdog_zeroes_and_disables_for_good(rig_and_client):
    server, client = rig_and_client
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
    t = server.last_command
    assert server.check(t + 5_000_000) is None and server.physics.enabled  # 5 ms: at the limit, not past it
    assert server.check(t + 5_000_001) is None  # past it: stopped, and still serving
    assert not server.physics.enabled and server.physics.tau.tolist() == [0.0, 0.0]
    assert server.fault.startswith("watchdog: no command for 5.0 ms") and server.stats["fault_at_ns"] > 0
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 2, 0.3, 0.3))
    assert not server.physics.enabled and server.physics.tau.tolist() == [0.0, 0.0]  # for good
    assert deliver(server, client, P.read_request(TOKEN, 3))
    assert client.recv(256) == P.FAULT + server.fault.encode()


def test_the_watchdog_sleeps_while_the_drives_are_disabled(rig_and_client):
    server, client = rig_and_client
    assert server.check(server.last_command + 10**9) is None and server.fault is None  # never enabled
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, req(P.DISABLE))
    assert server.check(server.last_command + 10**9) is None and server.fault is None


def test_a_failed_model_stops_the_rig_and_reads_say_why(rig_and_client):
    server, client = rig_and_client
    assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
    assert deliver(server, client, P.tilt_request(TOKEN, math.nan, 0.0))  # fault injection: any float
    server.physics.step()
    assert server.physics.status.startswith("its model failed: the state became non-finite at t = ")
    assert server.check(server.last_command) is None and not server.physics.enabled
    assert deliver(server, client, P.read_request(TOKEN, 2))
    assert client.recv(256) == P.FAULT + server.physics.status.encode()


def test_a_rig_whose_start_overflows_reports_its_model_failure():
    """Finding 18: start velocities of 1e300 overflow the first step; the rig says so instead of freezing."""
    z0 = list(Z0)
    z0[4] = z0[7] = 1e300
    rig = RigPhysics(RigConfig(z0=z0))
    rig.enable()
    rig.step()
    assert "its model failed" in rig.status and "kernel status" in rig.status


def test_the_end_of_the_parents_pipe_stops_the_rig_and_ends_it():
    import os

    r, w = os.pipe()
    server, client = make_server(parent_pipe=r)
    try:
        assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
        os.close(w)  # the parent is gone
        assert server.serve() == "its parent process is gone"
        assert not server.physics.enabled and server.physics.tau.tolist() == [0.0, 0.0]
    finally:
        os.close(r)
        close(server, client)


@pytest.mark.parametrize("unread", [False, True])
def test_the_end_of_the_loops_socket_stops_the_rig_and_ends_it(unread):
    """The loop's end closed (``unread``: with answers it never read, which resets the rig's end first): the rig
    handles what the loop sent before, then stops and ends."""
    server, client = make_server(orphan_grace_s=0.0)
    try:
        assert deliver(server, client, req(P.ENABLE)) and deliver(server, client, P.write_request(TOKEN, 1, 0.1, 0.2))
        if unread:
            assert deliver(server, client, P.read_request(TOKEN, 2))  # its answer stays in the loop's queue
        client.send(P.write_request(TOKEN, 3, 0.3, 0.3))
        client.close()
        assert server.serve() == LOOP_END_CLOSED
        assert server.stats["commands"] == 2 and server.stats["last_tau"] == [0.0, 0.0]
        assert not server.physics.enabled and server.physics.tau.tolist() == [0.0, 0.0]
        assert server.fault == LOOP_END_CLOSED and not server.connected
    finally:
        server.sock.close()


def test_a_rig_orphaned_with_a_grace_stops_watching_its_closed_socket():
    """After the loop's end is closed, the rig lingers ``orphan_grace_s`` without spinning on the closed socket."""
    server, client = make_server(orphan_grace_s=0.3)
    try:
        assert deliver(server, client, req(P.ENABLE))
        client.close()
        assert server.receive() and not server.connected and server._watched() == []
        assert server.check(server.orphan_since) is None  # lingering
        assert server.check(server.orphan_since + 3 * 10**8) == LOOP_END_CLOSED  # then it ends
    finally:
        server.sock.close()


def test_a_new_parent_pid_stops_the_rig():
    import os

    server, client = make_server(orphan_grace_s=10.0, parent_pid=os.getppid() + 1)  # not our parent
    try:
        server.physics.enable()
        now = server.last_command
        assert server.check(now) is None and server.fault == "its parent process is gone"  # stopped, lingering
        assert server.check(now + 11 * 10**9) == "its parent process is gone"  # then it ends
    finally:
        close(server, client)


def test_sigterm_stops_the_rig_safely(rig_and_client):
    server, _ = rig_and_client
    server.physics.enable()
    server.physics.command(0.1, 0.1)
    server.signalled = "stopped by SIGTERM"
    assert server.check(server.last_command) == "stopped by SIGTERM" and not server.physics.enabled
