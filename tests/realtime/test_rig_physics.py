"""The simulated rig in process: its physics without sockets or clocks, and its dispatch table on a socket."""

import json
import math
import select
import socket

import numpy as np
import pytest

import sipfbm
from sipfbm.disturbances import Knock, force_schedule
from sipfbm.realtime import protocol as P
from sipfbm.realtime.simrig import RigConfig, RigPhysics, RigServer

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
    from sipfbm import scenario as sc

    experiment = sc.load("paper-experiment")
    cfg = RigConfig.for_scenario(experiment, duration_s=3000.0, loss=0.05, seed=4)
    assert cfg.max_runtime_s > 3000.0  # the default of 600 s would end an hour-long run
    np.testing.assert_allclose(cfg.z0, experiment.z0)
    assert [Knock.from_dict(k) for k in cfg.knocks] == list(experiment.knocks)  # arm included
    assert cfg.params["mp"] == experiment.params.mp and (cfg.loss, cfg.seed) == (0.05, 4)
    assert cfg.counts_per_rev == list(experiment.sensors.counts_per_rev)
    json.dumps(cfg.knocks)  # JSON-ready for the rig's process


# ------------------------------------------------------------ the dispatch table, on a loopback socket
@pytest.fixture
def rig_and_client():
    server = RigServer(RigConfig(z0=Z0), RigPhysics(RigConfig(z0=Z0)))
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.connect(("127.0.0.1", server.port))
    client.settimeout(1.0)
    yield server, client
    client.close()
    server.sock.close()


def deliver(server, client, payload):
    """Send ``payload`` and let the server handle it; the server's answer to continue (False: quit)."""
    client.send(payload)
    select.select([server.sock], [], [], 1.0)
    return server.receive()


def test_every_request_kind_has_a_handler():
    server = RigServer(RigConfig(), RigPhysics(RigConfig()))
    try:
        assert set(server.handlers) == {P.READ, P.WRITE, P.ENABLE, P.DISABLE, P.STATS, P.TILT, P.QUIT}
    finally:
        server.sock.close()


def test_the_server_dispatches_reads_writes_enable_disable_stats_and_quit(rig_and_client):
    server, client = rig_and_client
    assert deliver(server, client, P.read_request(7))
    seq, t_ns, angles = P.parse_measurement(client.recv(256))
    assert seq == 7 and angles == server.physics.angles()
    assert deliver(server, client, P.write_request(7, 0.4, 0.0))  # before enable: ignored, counted
    assert server.physics.tau.tolist() == [0.0, 0.0] and server.stats["torques_after_disable"] == 1
    assert deliver(server, client, P.ENABLE) and server.physics.started
    assert deliver(server, client, P.write_request(8, 0.4, -0.1))
    assert server.physics.tau.tolist() == [0.4, -0.1] and server.stats["last_tau"] == [0.4, -0.1]
    assert deliver(server, client, P.DISABLE) and server.physics.tau.tolist() == [0.0, 0.0]
    assert deliver(server, client, P.tilt_request(0.2, 0.0)) and server.physics.z[1] == 0.2
    assert deliver(server, client, P.STATS)
    reply = client.recv(65536)
    stats = json.loads(reply[1:])
    assert reply[:1] == P.JSON and stats["enabled"] is False and stats["commands"] == 2 and stats["reads"] == 1
    assert deliver(server, client, b"?")  # an unknown kind is ignored
    assert deliver(server, client, P.QUIT) is False
