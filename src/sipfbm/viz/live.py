"""The live view of a run: the viewer page and a WebSocket stream of the loop's state, from the standard library.

:class:`LiveServer` serves, on ``127.0.0.1`` by default, two addresses under a per-run
token (``secrets.token_urlsafe``) that only the command's own output shows:

* ``http://127.0.0.1:PORT/TOKEN/``: the viewer (:func:`~sipfbm.viz.viewer.live_viewer_html`,
  three.js inlined, nothing fetched from the network);
* ``ws://127.0.0.1:PORT/TOKEN/ws``: a WebSocket (RFC 6455, server to client text frames)
  sending, ``rate_hz`` times a second, one batch of the viewer's frames
  (:func:`~sipfbm.viz.viewer.frame_batch`) with the samples the loop wrote to its
  :class:`~sipfbm.realtime.ring.SampleRing` since the last batch, one pose every
  ``stride`` samples (100 poses/s of a 1 kHz loop by default).

Any other path, a wrong token, a foreign ``Host`` (DNS rebinding) or ``Origin`` (another
site's page) is answered 404 or 403 and gets no data. There is no TLS and no password:
on another address (``host=``, ``sipfbm run --live-host``) anyone who sees the URL can
watch, so the stream is unauthenticated there beyond its token.

The loop never waits for the server: it writes the ring and goes on. The server's
threads (daemons, closed by :meth:`LiveServer.close`) read the ring, assemble the poses
(:meth:`~sipfbm.dynamics.SIPFBM.observables`) and send; a client that stops reading is
dropped after ``send_timeout_s``. Why the standard library rather than ``websockets``:
the server only sends, so the protocol needed is the handshake and a frame header (about
60 lines here, checked against the ``websockets`` client in the tests), and
``sipfbm run --live`` then needs no extra package.
"""

from __future__ import annotations

import base64
import hashlib
import http.server
import secrets
import select
import socket
import struct
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from .. import state as S
from ..errors import SettingsError
from ..outputs import dumps
from ..params import Parameters
from ..realtime.ring import SampleRing

#: RFC 6455's key suffix for the handshake's ``Sec-WebSocket-Accept``.
WS_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
#: At most this many pages are streamed to at once.
MAX_CLIENTS = 4
#: Loopback names accepted in the ``Host`` header when the server binds a loopback address.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def accept_key(key: str) -> str:
    """The handshake's ``Sec-WebSocket-Accept`` for a client's ``Sec-WebSocket-Key`` (RFC 6455, 4.2.2).

    Parameters
    ----------
    key : str
        The client's base64 nonce.

    Returns
    -------
    str
        ``base64(sha1(key + WS_GUID))``.
    """
    return base64.b64encode(hashlib.sha1((key + WS_GUID).encode("ascii")).digest()).decode("ascii")


def frame(payload: bytes, opcode: int = 0x1) -> bytes:
    """One unmasked, final WebSocket frame from the server (RFC 6455, 5.2).

    Parameters
    ----------
    payload : bytes
        The data (UTF-8 text for ``opcode`` 1).
    opcode : int
        1 text, 8 close, 10 pong.

    Returns
    -------
    bytes
        Header (2, 4 or 10 bytes) and payload.
    """
    n = len(payload)
    if n < 126:
        head = struct.pack("!BB", 0x80 | opcode, n)
    elif n < 1 << 16:
        head = struct.pack("!BBH", 0x80 | opcode, 126, n)
    else:
        head = struct.pack("!BBQ", 0x80 | opcode, 127, n)
    return head + payload


def read_frame(sock: socket.socket) -> tuple[int, bytes]:
    """One frame from a client (masked, as RFC 6455 requires of clients): its opcode and unmasked payload.

    Parameters
    ----------
    sock : socket.socket
        The connection (with a timeout).

    Returns
    -------
    opcode, payload : int, bytes

    Raises
    ------
    ConnectionError
        The client closed the connection, or sent an unmasked or oversized frame.
    """
    b0, b1 = _exactly(sock, 2)
    n = b1 & 0x7F
    if n == 126:
        (n,) = struct.unpack("!H", _exactly(sock, 2))
    elif n == 127:
        (n,) = struct.unpack("!Q", _exactly(sock, 8))
    if not b1 & 0x80 or n > 1 << 16:
        raise ConnectionError("a client frame that is unmasked or longer than 64 kB")
    mask = _exactly(sock, 4)
    data = _exactly(sock, n)
    return b0 & 0x0F, bytes(c ^ mask[i % 4] for i, c in enumerate(data))


def _exactly(sock: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        chunk = sock.recv(n - len(out))
        if not chunk:
            raise ConnectionError("the client closed the connection")
        out += chunk
    return out


def batch_of(samples, params: Parameters, *, stride: int, branch: int = 1, model=None) -> dict[str, Any] | None:
    """The viewer's batch (:func:`~sipfbm.viz.viewer.frame_batch`) of every ``stride``-th sample; None if none.

    Parameters
    ----------
    samples : Samples
        Rows of the loop's ring (:class:`~sipfbm.realtime.ring.Samples`): t (s), y (rad, rad/s), tau (N m).
    params : Parameters
        The rig.
    stride : int
        Keep the samples whose sequence number is a multiple of this.
    branch : {1, -1}
        The five-bar's assembly branch.
    model : SIPFBM, optional
        A model to reuse (else one is made).

    Returns
    -------
    dict or None
        The batch; samples whose pose cannot be assembled (a singular five-bar) are left out.
    """
    from ..dynamics import SIPFBM
    from .viewer import frame_batch

    keep = np.flatnonzero((np.arange(samples.first, samples.end) % stride) == 0)
    y = samples.y[keep]
    keep = keep[np.all(np.isfinite(y), axis=1)]
    if keep.size == 0:
        return None
    model = SIPFBM(params, branch=branch) if model is None else model
    obs = model.observables(samples.y[keep], strict=False)
    ok = np.all(np.isfinite(obs.rho_rhod[:, :S.N_RHO]), axis=1)
    if not ok.any():
        return None
    y = samples.y[keep][ok]
    tilt = np.maximum(np.abs(y[:, S.PHI]), np.abs(y[:, S.THETA]))
    return frame_batch(samples.t[keep][ok], obs.rho_rhod[ok, :S.N_RHO], tilt, samples.tau[keep][ok],
                       obs.base[ok], params)


class LiveServer:
    """The live view's HTTP and WebSocket server (module docstring); a context manager.

    Parameters
    ----------
    ring : SampleRing
        Where the loop writes its samples.
    params : Parameters
        The rig (for the poses and the scene).
    host : str
        Address to bind; ``127.0.0.1`` by default. Any other is reachable from the
        network without authentication beyond the URL's token.
    port : int
        Port; 0 picks a free one.
    rate_hz : float
        Batches per second per page (1 to 200), Hz.
    stride : int
        One pose every ``stride`` samples of the loop (1 to 1000).
    branch : {1, -1}
        The five-bar's assembly branch.
    title : str
        The page's title.
    send_timeout_s : float
        A page that takes no data for this long is dropped, s.
    knocks : list of dict, optional
        The run's planned knocks (``t``, ``duration``, ``force``, ``arm``; s, s, N, m), sent in each
        page's first batch.

    Raises
    ------
    SettingsError
        A port out of 0-65535, a rate or stride out of range, or an address that cannot be bound.
    """

    def __init__(self, ring: SampleRing, params: Parameters, *, host: str = "127.0.0.1", port: int = 0,
                 rate_hz: float = 30.0, stride: int = 10, branch: int = 1, title: str = "sipfbm live",
                 send_timeout_s: float = 5.0, knocks: list | None = None) -> None:
        _check_settings(port, rate_hz, stride)
        self.ring, self.params, self.branch, self.title = ring, params, branch, title
        self.knocks = [dict(kn) for kn in knocks or []]
        self.rate_hz, self.stride, self.send_timeout_s = float(rate_hz), int(stride), float(send_timeout_s)
        self.token = secrets.token_urlsafe(16)
        self.stopping = threading.Event()
        self.final: dict[str, Any] = {}
        self.streams: list[threading.Thread] = []
        self.sent = 0  # batches sent, all pages
        self._lock = threading.Lock()  # the server's own bookkeeping (never taken by the loop)
        try:
            self.httpd = _HTTPServer((host, int(port)), _Handler, self)
        except OSError as exc:
            raise SettingsError(f"the live view cannot listen on {host}:{port}: {exc.strerror or exc}",
                                ("live",)) from None
        self.host, self.port = host, self.httpd.server_address[1]
        self.loopback = host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")
        name = host if host not in ("0.0.0.0", "::", "") else socket.getfqdn()
        self.netloc = f"[{name}]:{self.port}" if ":" in name else f"{name}:{self.port}"
        from ..dynamics import SIPFBM
        from .viewer import live_viewer_html

        # the compiled kernels are loaded here, before the run: loading them in a stream's thread would hold
        # the interpreter lock for a long while during the run
        self.model = SIPFBM(params, branch=branch)
        batch_of(_one_sample(), params, stride=1, branch=branch, model=self.model)
        self.page = live_viewer_html(params, url=self.ws_url, title=title).encode("utf-8")
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                       name="sipfbm-live", daemon=True)

    @property
    def url(self) -> str:
        """The page's address, with the token: ``http://127.0.0.1:PORT/TOKEN/``."""
        return f"http://{self.netloc}/{self.token}/"

    @property
    def ws_url(self) -> str:
        """The stream's address: ``ws://127.0.0.1:PORT/TOKEN/ws``."""
        return f"ws://{self.netloc}/{self.token}/ws"

    def start(self) -> "LiveServer":
        """Start serving (a daemon thread); returns self."""
        self.thread.start()
        return self

    def finish(self, status: str, message: str = "", t_event: float | None = None) -> None:
        """What the last batch tells the pages about the run's end (sent by :meth:`close`).

        Parameters
        ----------
        status : str
            ``"completed"`` or ``"stopped"``.
        message : str
            Why it stopped.
        t_event : float, optional
            The stop's time, s (the page shows a banner from it on); default for a run that did not
            complete: the last sample's.
        """
        if t_event is None and status != "completed" and self.ring.seq:
            t_event = float(self.ring.t[(self.ring.seq - 1) % self.ring.capacity])  # the last cycle's time
        self.final = {"status": status, "message": message, "t_event": t_event}

    def close(self, timeout_s: float = 3.0) -> None:
        """Send each page the rest and the :meth:`finish` batch, close the streams and the socket.

        Parameters
        ----------
        timeout_s : float
            How long to wait for each stream's thread, s.
        """
        self.stopping.set()
        if self.thread.is_alive():
            self.httpd.shutdown()
        self.httpd.server_close()
        with self._lock:
            streams = list(self.streams)
        for th in streams:
            th.join(timeout_s)

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def admit(self) -> bool:
        """Register the calling thread as a stream if fewer than :data:`MAX_CLIENTS` are open."""
        with self._lock:
            self.streams = [th for th in self.streams if th.is_alive()]
            if len(self.streams) >= MAX_CLIENTS or self.stopping.is_set():
                return False
            self.streams.append(threading.current_thread())
            return True

    def stream(self, sock: socket.socket) -> None:
        """Send batches to one page until the server closes or the page leaves (runs in its handler's thread).

        Parameters
        ----------
        sock : socket.socket
            The page's connection, after the handshake.
        """
        cursor, period = 0, 1.0 / self.rate_hz
        sock.settimeout(self.send_timeout_s)
        due = time.monotonic()
        try:
            if self.knocks:
                sock.sendall(frame(dumps({"knocks": self.knocks}, separators=(",", ":")).encode("utf-8")))
            while not self.stopping.is_set():
                wait = due - time.monotonic()
                if wait > 0:  # until the next batch is due, answering what the page sends
                    if select.select([sock], [], [], wait)[0] and not _answer(sock):
                        return  # the page closed
                    continue
                due = max(due + period, time.monotonic() - period)  # a late batch does not bring a burst
                cursor = self._send_new(sock, cursor)
            self._send_new(sock, cursor, final=True)
            sock.sendall(frame(struct.pack("!H", 1000), opcode=0x8))
        except OSError:  # the page left or stopped reading (timeout): drop it, the run goes on
            return

    def _send_new(self, sock: socket.socket, cursor: int, *, final: bool = False) -> int:
        """Send the samples from ``cursor`` on as one batch (with :meth:`finish`'s end if ``final``)."""
        samples = self.ring.read(cursor)
        batch = batch_of(samples, self.params, stride=self.stride, branch=self.branch, model=self.model)
        if final:
            batch = dict(batch or {}, **self.final)
        if batch:
            sock.sendall(frame(dumps(batch, separators=(",", ":")).encode("utf-8")))
            self.sent += 1
        return samples.end


def run_end(result) -> tuple[str, str]:
    """How a run ended, for :meth:`LiveServer.finish`: ``("completed", "")`` or ``("stopped", reason)``.

    Parameters
    ----------
    result : RunResult
        The loop's report (:class:`~sipfbm.realtime.runner.RunResult`).

    Returns
    -------
    status, message : str, str
    """
    if result.stop_reason == "completed":
        return "completed", ""
    return "stopped", str(result.stop_reason)


@contextmanager
def live_view(port: int | None, params: Parameters, *, period_s: float, host: str = "127.0.0.1",
              branch: int = 1, knocks: list | None = None, title: str = "sipfbm run") -> Iterator[LiveServer | None]:
    """A started :class:`LiveServer` on a fresh ring for a run at ``period_s``; None when ``port`` is None.

    The server is closed on every way out (its last batch carries :meth:`LiveServer.finish`'s end).

    Parameters
    ----------
    port : int or None
        Port (0: any free one); None: no live view.
    params : Parameters
        The rig.
    period_s : float
        The loop's period, s: the ring keeps 4 s of samples, and the stream 100 poses/s.
    host : str
        Address to bind (``127.0.0.1``; any other is unauthenticated, see the module docstring).
    branch : {1, -1}
        The five-bar's assembly branch.
    knocks : list of dict, optional
        The run's planned knocks.
    title : str
        The page's title.

    Yields
    ------
    LiveServer or None
        Its :attr:`LiveServer.ring` is the loop's ``tap``; :attr:`LiveServer.url` the page.
    """
    if port is None:
        yield None
        return
    ring = SampleRing(max(2, int(round(4.0 / period_s))))
    server = LiveServer(ring, params, host=host, port=port, stride=max(1, int(round(0.01 / period_s))),
                        branch=branch, knocks=knocks, title=title)
    try:
        yield server.start()
    finally:
        server.close()


def _one_sample():
    from ..realtime.ring import Samples

    return Samples(first=0, t=np.zeros(1), y=S.PAPER_EQUILIBRIUM[None, :].copy(), tau=np.zeros((1, 2)), lost=0)


def _check_settings(port: int, rate_hz: float, stride: int) -> None:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise SettingsError(f"the live view's port must be an integer from 0 to 65535, got {port!r}", ("live",))
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not 1 <= rate_hz <= 200:
        raise SettingsError(f"the live view's rate must be 1 to 200 Hz, got {rate_hz!r}", ("rate_hz",))
    if isinstance(stride, bool) or not isinstance(stride, int) or not 1 <= stride <= 1000:
        raise SettingsError(f"the live view's stride must be an integer from 1 to 1000, got {stride!r}",
                            ("stride",))


def _answer(sock: socket.socket) -> bool:
    """Read one client frame: answer a ping, acknowledge a close. False when the page closed."""
    try:
        opcode, payload = read_frame(sock)
    except (ConnectionError, OSError):
        return False
    if opcode == 0x8:
        sock.sendall(frame(payload[:2], opcode=0x8))
        return False
    if opcode == 0x9:
        sock.sendall(frame(payload, opcode=0xA))
    return True


class _HTTPServer(http.server.ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False

    def __init__(self, address, handler, live: LiveServer) -> None:
        self.live = live
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        super().__init__(address, handler)


class _Handler(http.server.BaseHTTPRequestHandler):
    """The page at ``/TOKEN/``, the stream at ``/TOKEN/ws``; everything else refused."""

    server_version = "sipfbm-live"
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 - the library never prints
        return None

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        live: LiveServer = self.server.live
        if not self._host_ok(live):
            return self._refuse(403, "foreign Host")
        if self.path == f"/{live.token}/":
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(live.page)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(live.page)
            return None
        if self.path != f"/{live.token}/ws":
            return self._refuse(404, "not found")
        return self._upgrade(live)

    def _host_ok(self, live: LiveServer) -> bool:
        if not live.loopback:
            return True
        host = (self.headers.get("Host") or "").strip().lower()
        return host in {f"{name}:{live.port}" for name in LOOPBACK_NAMES}

    def _upgrade(self, live: LiveServer) -> None:
        origin = self.headers.get("Origin")
        key = self.headers.get("Sec-WebSocket-Key")
        if origin is not None and origin.lower() != f"http://{self.headers.get('Host', '').lower()}":
            return self._refuse(403, "foreign Origin")
        if (self.headers.get("Upgrade") or "").lower() != "websocket" or not key \
                or self.headers.get("Sec-WebSocket-Version") != "13":
            return self._refuse(400, "not a WebSocket request")
        if not live.admit():
            return self._refuse(503, "too many pages")
        self.send_response(101, "Switching Protocols")
        self.send_header("Upgrade", "websocket")
        self.send_header("Connection", "Upgrade")
        self.send_header("Sec-WebSocket-Accept", accept_key(key))
        self.end_headers()
        self.wfile.flush()
        self.close_connection = True
        live.stream(self.connection)
        return None

    def _refuse(self, code: int, why: str) -> None:
        body = why.encode("utf-8")
        self.send_response(code)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(body)
        self.close_connection = True
