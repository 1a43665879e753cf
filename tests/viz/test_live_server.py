"""The live view's server (viz/live.py) against an independent WebSocket client (the ``websockets`` package).

The handshake against RFC 6455's own example; frame headers byte by byte; the page and the stream only
under the run's token, from the run's own Host and Origin; the poses sent match the kinematics (the
tip from ``kinematics.passive_angles``, not from the compiled kernel the server uses); the last batch
says how the run ended; closing the server ends the stream and frees the port; ``sipfbm run --live``
with a bad port or address is one line and exit status 2.

Abuse (the hostile run's findings): malformed requests are 400 with a status line and print nothing;
idle connections beyond the cap, or slow ones past the head's timeout, are cut and the token holder's
page still connects; beyond the cap with every connection busy a new one is 503; accepts are paced;
an empty host is refused and the URL is the address bound; the server does not outlive its process.
"""

from __future__ import annotations

import http.client
import json
import select
import socket
import struct
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.realtime.ring import SampleRing
from sipfbm.viz.frames import rig_points
from sipfbm.viz.live import CONNECTION_THREAD, LiveServer, accept_key, frame, live_view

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
                                         (["--live", "0", "--live-host", "256.1.1.1"], "--live: the live view cannot"),
                                         (["--live", "0", "--live-host", ""], "--live: the live host must be")])
def test_the_command_says_what_is_wrong_in_one_line(tmp_path, args, words):
    log = tmp_path / "run.csv"
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "run", "--duration", "0.2", "--log", str(log), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr
    assert not log.exists()  # nothing written


# --- abuse ---------------------------------------------------------------------------------------------------


def _raw(srv: LiveServer, data: bytes, *, half_close: bool = False) -> bytes:
    """Send ``data`` on a fresh connection and read until the server closes it."""
    with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as sock:
        sock.sendall(data)
        if half_close:
            sock.shutdown(socket.SHUT_WR)
        reply = b""
        while chunk := sock.recv(65536):
            reply += chunk
    return reply


def _upgrade_head(srv: LiveServer, key: bytes, host: str | None = None, origin: str | None = None) -> bytes:
    host = host or f"127.0.0.1:{srv.port}"
    extra = f"Origin: {origin}\r\n" if origin else ""
    return (f"GET /{srv.token}/ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Version: 13\r\n{extra}").encode() + b"Sec-WebSocket-Key: " + key + b"\r\n\r\n"


MALFORMED = {
    "a non-ASCII WebSocket key": lambda srv: _upgrade_head(srv, "é".encode("utf-8") * 12),
    "a WebSocket key of 5 bytes": lambda srv: _upgrade_head(srv, b"c2hvcnQ="),
    "a WebSocket key not base64": lambda srv: _upgrade_head(srv, b"#" * 24),
    "an HTTP/0.9 request for the page": lambda srv: f"GET /{srv.token}/\r\n".encode(),
    "a TLS hello (no line end)": lambda srv: bytes([0x16, 3, 1, 2, 0, 1, 0, 1, 0xFC, 3, 3]) + bytes(range(64)),
    "binary garbage on a line": lambda srv: b"G\x00\xff\xfe\x01 \x02\x03\r\n\r\n",
    "an empty request line": lambda srv: b"\r\n\r\n",
    "no Host": lambda srv: f"GET /{srv.token}/ HTTP/1.1\r\n\r\n".encode(),
    "two Hosts": lambda srv: f"GET /{srv.token}/ HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n"
                             f"Host: 127.0.0.1:{srv.port}\r\n\r\n".encode(),
    "a Host that is no host": lambda srv: f'GET /{srv.token}/ HTTP/1.1\r\nHost: "><b>:{srv.port}\r\n\r\n'.encode(),
}


@pytest.mark.parametrize("what", list(MALFORMED))
def test_a_malformed_request_is_400_with_a_status_line_and_prints_nothing(server, capfd, what):
    reply = _raw(server, MALFORMED[what](server))
    assert reply.startswith(b"HTTP/1.1 400 Bad Request\r\n"), reply[:80]
    assert server.errors == 0  # no handler failed, and nothing went to stderr
    assert capfd.readouterr().err == ""


def test_a_half_closed_line_without_its_end_is_400(server, capfd):
    assert _raw(server, b"Garbage\x00\x01", half_close=True).startswith(b"HTTP/1.1 400 ")
    assert capfd.readouterr().err == ""


def test_a_valid_websocket_key_still_upgrades(server):
    head = _upgrade_head(server, b"dGhlIHNhbXBsZSBub25jZQ==")
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(head)
        assert sock.recv(4096).startswith(b"HTTP/1.1 101 ")


def test_the_favicon_is_no_content(server):
    assert _get(server, "/favicon.ico") == (204, b"")


def _connection_threads() -> int:
    return sum(th.name == CONNECTION_THREAD for th in threading.enumerate())


def test_idle_connections_beyond_the_cap_do_not_lock_the_page_out():
    cap, n_idle = 6, 40
    with LiveServer(SampleRing(64), PARAMS, max_connections=cap, header_timeout_s=600) as srv:
        idle = [socket.create_connection(("127.0.0.1", srv.port), timeout=30) for _ in range(n_idle)]
        try:
            status, body = _get(srv, f"/{srv.token}/")  # queued behind the idle ones: each new one takes
            assert status == 200 and srv.ws_url.encode() in body  # the place of the oldest one waiting
            srv.ring.write(0.0, S.PAPER_EQUILIBRIUM, np.zeros(2))
            with ws_client.connect(srv.ws_url, open_timeout=30) as ws:
                assert json.loads(ws.recv(timeout=30))["t"] == [0.0]
                assert len(srv.httpd.gate) <= cap
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline:  # the cut ones' threads end, the others are capped
                    cut = sum(bool(select.select([s], [], [], 0)[0]) for s in idle)
                    if cut >= n_idle - cap and _connection_threads() <= cap:
                        break
                    time.sleep(0.05)
                assert cut >= n_idle - cap and _connection_threads() <= cap
        finally:
            for s in idle:
                s.close()


def test_a_connection_that_does_not_send_its_request_in_time_is_closed():
    with LiveServer(SampleRing(64), PARAMS, header_timeout_s=0.3) as srv:
        with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as quiet:
            assert quiet.recv(1024) == b""  # closed (without the timeout: socket.timeout after 30 s)
        with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as slow:
            slow.sendall(b"GET /x HTTP/1.1\r\nX-Slow: ")
            deadline = time.monotonic() + 20
            with pytest.raises(OSError):  # a byte of a header each 50 ms: each read in time, the head not
                while time.monotonic() < deadline:
                    slow.sendall(b"x")
                    if select.select([slow], [], [], 0.05)[0] and slow.recv(1024) == b"":
                        raise ConnectionResetError("closed by the server")
        assert _get(srv, f"/{srv.token}/")[0] == 200


def test_beyond_the_cap_with_every_connection_busy_a_new_one_is_503_at_once():
    with LiveServer(SampleRing(64), PARAMS, max_connections=2) as srv:
        with ws_client.connect(srv.ws_url, open_timeout=30), ws_client.connect(srv.ws_url, open_timeout=30):
            with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as third:
                assert third.recv(1024).startswith(b"HTTP/1.1 503 ")
        deadline = time.monotonic() + 30  # the streams' threads end once their pages left
        while len(srv.httpd.gate) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _get(srv, f"/{srv.token}/")[0] == 200


def test_connections_are_accepted_at_most_accept_hz_a_second():
    with LiveServer(SampleRing(64), PARAMS, accept_hz=20) as srv:
        t0 = time.monotonic()
        for _ in range(10):
            assert _get(srv, "/nope")[0] == 404
        assert time.monotonic() - t0 >= 9 / 20 - 0.02  # a lower bound: holds on a loaded machine


@pytest.mark.parametrize("host", ["", "  "])
def test_an_empty_host_is_refused_not_taken_for_every_interface(host):
    with pytest.raises(SettingsError, match="the live host must be an address") as exc:
        LiveServer(SampleRing(8), PARAMS, host=host)
    assert exc.value.settings == ("live",)
    with pytest.raises(SettingsError, match="live host"):
        with live_view(0, PARAMS, period_s=1e-3, host=host):
            pass


@pytest.mark.parametrize("kw", [{"max_connections": 0}, {"header_timeout_s": 0}, {"accept_hz": -1.0},
                                {"header_timeout_s": float("nan")}])
def test_bad_limits_are_settings_errors(kw):
    with pytest.raises(SettingsError, match=next(iter(kw))):
        LiveServer(SampleRing(8), PARAMS, **kw)


def test_the_url_is_the_address_bound_and_the_page_streams_from_the_host_it_was_opened_with():
    with LiveServer(SampleRing(8), PARAMS, host="localhost") as srv:
        assert srv.url == f"http://127.0.0.1:{srv.port}/{srv.token}/"
        status, body = _get(srv, f"/{srv.token}/", {"Host": f"localhost:{srv.port}"})
        assert status == 200 and f"ws://localhost:{srv.port}/{srv.token}/ws".encode() in body
        with socket.create_connection(("127.0.0.1", srv.port), timeout=30) as sock:  # that page's own Origin
            sock.sendall(_upgrade_head(srv, b"dGhlIHNhbXBsZSBub25jZQ==", host=f"localhost:{srv.port}",
                                       origin=f"http://localhost:{srv.port}"))
            assert sock.recv(4096).startswith(b"HTTP/1.1 101 ")
    with LiveServer(SampleRing(8), PARAMS, host="0.0.0.0") as srv:
        assert srv.url == f"http://0.0.0.0:{srv.port}/{srv.token}/" and not srv.loopback
        status, body = _get(srv, f"/{srv.token}/", {"Host": f"192.0.2.7:{srv.port}"})
        assert status == 200 and f"ws://192.0.2.7:{srv.port}/{srv.token}/ws".encode() in body


CHILD = """
    import sys
    import sipfbm
    from sipfbm.realtime.ring import SampleRing
    from sipfbm.viz.live import LiveServer

    srv = LiveServer(SampleRing(64), sipfbm.Parameters()).start()
    print(srv.port, srv.ws_url, flush=True)
    sys.stdin.readline()
    # returns without closing the server: its threads must not keep the process
"""


def test_the_server_does_not_outlive_its_process():
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CHILD)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port, url = proc.stdout.readline().split()
        with socket.create_connection(("127.0.0.1", int(port)), timeout=30) as idle, \
                ws_client.connect(url, open_timeout=30):
            proc.stdin.write("\n")
            proc.stdin.flush()
            assert proc.wait(timeout=120) == 0  # with a page streaming and a connection waiting
            assert proc.stderr.read() == ""
            with pytest.raises(OSError):
                socket.create_connection(("127.0.0.1", int(port)), timeout=5).close()
            assert idle.recv(1024) == b""
    finally:
        proc.kill()
        proc.wait()
