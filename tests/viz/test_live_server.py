"""The live view's server (viz/live.py) against an independent WebSocket client (the ``websockets`` package).

The handshake against RFC 6455's own example; frame headers byte by byte; the page and the stream only
under the run's token, from the run's own Host and Origin; the poses sent match the kinematics (the
tip from ``kinematics.passive_angles``, not from the compiled kernel the server uses); the last batch
says how the run ended; closing the server ends the stream and frees the port; ``sipfbm run --live``
with a bad port or address is one line and exit status 2.
"""

from __future__ import annotations

import http.client
import json
import socket
import struct
import subprocess
import sys
import threading

import numpy as np
import pytest

import sipfbm
from sipfbm import kinematics
from sipfbm import state as S
from sipfbm.errors import SettingsError
from sipfbm.realtime.ring import SampleRing
from sipfbm.viz.frames import rig_points
from sipfbm.viz.live import LiveServer, accept_key, frame, live_view

ws_client = pytest.importorskip("websockets.sync.client", reason="the test extra's websockets is not installed")
from websockets.exceptions import ConnectionClosedOK, InvalidStatus  # noqa: E402

PARAMS = sipfbm.Parameters()


def test_the_handshake_key_is_rfc_6455s_example():
    assert accept_key("dGhlIHNhbXBsZSBub25jZQ==") == "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="  # RFC 6455, section 1.3


@pytest.mark.parametrize("n, head", [(0, b"\x81\x00"), (125, b"\x81\x7d"), (126, b"\x81\x7e\x00\x7e"),
                                     (65535, b"\x81\x7e\xff\xff"),
                                     (65536, b"\x81\x7f\x00\x00\x00\x00\x00\x01\x00\x00")])
def test_frame_headers_follow_section_5_2(n, head):
    out = frame(b"x" * n)
    assert out[:len(head)] == head and len(out) == len(head) + n


def _states(n: int) -> np.ndarray:
    """States near the paper's operating point: q1, q2 and the tilts moving."""
    k = np.arange(n)
    y = np.tile(S.PAPER_EQUILIBRIUM, (n, 1))
    y[:, S.Q1] += 0.05 * np.sin(k / 40)
    y[:, S.Q2] -= 0.04 * np.cos(k / 30)
    y[:, S.PHI] = 0.1 * np.sin(k / 25)
    y[:, S.THETA] = -0.08 * np.cos(k / 35)
    return y


@pytest.fixture
def server():
    ring = SampleRing(1024)
    srv = LiveServer(ring, PARAMS, rate_hz=50, stride=5, knocks=[{"t": 0.1, "duration": 0.02,
                                                                  "force": [0.3, 0.0], "arm": 0.31}])
    srv.start()
    try:
        yield srv
    finally:
        srv.close()


def _get(srv: LiveServer, path: str, headers: dict | None = None) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    try:
        conn.request("GET", path, headers=headers or {})
        resp = conn.getresponse()
        return resp.status, resp.read()
    finally:
        conn.close()


def test_it_binds_the_loopback_address_and_serves_the_page_only_under_its_token(server):
    assert server.httpd.server_address[0] == "127.0.0.1"
    status, body = _get(server, f"/{server.token}/")
    assert status == 200 and server.ws_url.encode() in body and b"<script src" not in body
    for path in ("/", f"/{server.token}", "/wrong-token/", f"/{server.token}x/", "/../", f"/{server.token[:-1]}/ws"):
        assert _get(server, path)[0] == 404, path
    assert _get(server, f"/{server.token}/", {"Host": f"evil.example:{server.port}"})[0] == 403  # DNS rebinding
    assert len(server.token) >= 20


def test_the_stream_refuses_a_wrong_token_and_a_foreign_origin(server):
    with pytest.raises(InvalidStatus) as bad:
        ws_client.connect(f"ws://127.0.0.1:{server.port}/not-the-token/ws", open_timeout=30)
    assert bad.value.response.status_code == 404
    with pytest.raises(InvalidStatus) as foreign:
        ws_client.connect(server.ws_url, origin="http://evil.example", open_timeout=30)
    assert foreign.value.response.status_code == 403
    with ws_client.connect(server.ws_url, origin=f"http://127.0.0.1:{server.port}", open_timeout=30) as ws:
        assert json.loads(ws.recv(timeout=30))["knocks"][0]["t"] == 0.1  # its own page's origin is welcome


def test_the_poses_sent_are_the_kinematics_of_the_samples_and_the_end_is_told(server):
    y = _states(400)
    tau = np.stack([np.linspace(-0.1, 0.1, 400), np.linspace(0.2, -0.2, 400)], 1)
    for k in range(200):
        server.ring.write(k * 1e-3, y[k], tau[k])
    batches = []
    with ws_client.connect(server.ws_url, open_timeout=30) as ws:
        batches.append(json.loads(ws.recv(timeout=30)))  # the knocks
        batches.append(json.loads(ws.recv(timeout=30)))  # what the ring holds
        for k in range(200, 400):
            server.ring.write(k * 1e-3, y[k], tau[k])
        server.finish("stopped", "tilt 21 deg past the limit")
        closing = threading.Thread(target=server.close, daemon=True)
        closing.start()
        try:
            while True:
                batches.append(json.loads(ws.recv(timeout=30)))
        except ConnectionClosedOK as closed:
            assert closed.rcvd.code == 1000
    t = np.concatenate([b.get("t", []) for b in batches])
    k = np.round(t * 1e3).astype(int)
    assert k.tolist() == list(range(0, 400, 5))  # every 5th sample, in order, none twice, none lost
    pts = np.concatenate([b.get("points", []) for b in batches]).reshape(-1, 7, 3)
    beta1, beta2 = kinematics.passive_angles(y[k, S.Q1], y[k, S.Q2], PARAMS)
    rho = np.stack([y[k, S.Q1], beta1, y[k, S.PHI], y[k, S.THETA], y[k, S.Q2], beta2], 1)
    np.testing.assert_allclose(pts, rig_points(rho, PARAMS), atol=1e-5)  # rounded to 10 um on the wire
    xb, yb = kinematics.direct(y[k, S.Q1], y[k, S.Q2], PARAMS)
    np.testing.assert_allclose(np.concatenate([b.get("base", []) for b in batches]).reshape(-1, 2),
                               np.stack([xb, yb], 1), atol=1e-6)
    np.testing.assert_allclose(np.concatenate([b.get("tau", []) for b in batches]).reshape(-1, 2), tau[k], atol=1e-6)
    tilt = np.degrees(np.maximum(np.abs(y[k, S.PHI]), np.abs(y[k, S.THETA])))
    np.testing.assert_allclose(np.concatenate([b.get("tilt", []) for b in batches]), tilt, atol=1e-3)
    closing.join(30)
    last = batches[-1]
    assert last["status"] == "stopped" and last["message"] == "tilt 21 deg past the limit"
    assert last["t_event"] == pytest.approx(0.399)  # the last sample's time
    with pytest.raises(OSError):  # the port is closed
        socket.create_connection(("127.0.0.1", server.port), timeout=5).close()
    assert not server.thread.is_alive() and not any(th.is_alive() for th in server.streams)


def test_a_page_that_leaves_is_dropped_and_the_next_one_streams(server):
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    sock.sendall((f"GET /{server.token}/ws HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nUpgrade: websocket\r\n"
                  "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = sock.recv(4096)
    assert head.startswith(b"HTTP/1.1 101") and b"s3pPLMBiTxaQ9kYGzzhZRbK+xOo=" in head
    sock.sendall(bytes([0x88, 0x82, 1, 2, 3, 4]) + bytes(b ^ m for b, m in zip(struct.pack("!H", 1000), (1, 2))))
    reply = b""
    while True:  # the knocks batch, then the answer to the close
        chunk = sock.recv(65536)
        if not chunk:
            break
        reply += chunk
    sock.close()
    assert b"\x88\x02\x03\xe8" in reply  # close 1000 acknowledged
    server.ring.write(0.0, S.PAPER_EQUILIBRIUM, np.zeros(2))
    with ws_client.connect(server.ws_url, open_timeout=30) as ws:
        ws.recv(timeout=30)
        assert json.loads(ws.recv(timeout=30))["t"] == [0.0]


@pytest.mark.parametrize("kw, match", [({"port": 70000}, "port"), ({"port": -1}, "port"), ({"rate_hz": 0.5}, "rate"),
                                       ({"stride": 0}, "stride"), ({"host": "256.1.1.1"}, "cannot listen")])
def test_bad_settings_are_settings_errors(kw, match):
    with pytest.raises(SettingsError, match=match):
        LiveServer(SampleRing(8), PARAMS, **kw)


def test_a_port_in_use_is_a_settings_error():
    with live_view(0, PARAMS, period_s=1e-3) as first:
        with pytest.raises(SettingsError, match=f"cannot listen on 127.0.0.1:{first.port}"):
            LiveServer(SampleRing(8), PARAMS, port=first.port)
    with live_view(None, PARAMS, period_s=1e-3) as none:
        assert none is None


@pytest.mark.parametrize("args, words", [(["--live", "70000"], "--live"),
                                         (["--live", "0", "--live-host", "256.1.1.1"], "--live: the live view cannot")])
def test_the_command_says_what_is_wrong_in_one_line(tmp_path, args, words):
    log = tmp_path / "run.csv"
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "0.2", "--log", str(log), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr
    assert not log.exists()  # nothing written
