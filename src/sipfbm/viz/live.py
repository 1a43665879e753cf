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
site's page) is answered 404 or 403 and gets no data; ``/favicon.ico`` is 204 (no content),
and a malformed request (HTTP/0.9, binary data, a missing or invalid ``Host``, an invalid
``Sec-WebSocket-Key``) 400. There is no TLS and no password: on another address (``host=``,
``sipfbm run --live-host``) anyone who sees the URL can watch, so the stream is
unauthenticated there beyond its token. The URLs show the address bound (``0.0.0.0`` for
every interface: open the page with the machine's name or address instead; the page's
stream follows the name it was opened with).

Abuse is bounded (:class:`_Gate`): one request per connection (no keep-alive); at most
``max_connections`` open, a new one beyond them taking the place of the oldest still
sending its request, or answered 503 at once (no thread) when all are busy; a request's
line and headers must arrive within ``header_timeout_s``; at most ``accept_hz``
connections are accepted a second (the rest wait in the kernel's queue). Nothing is
printed: a failing connection is dropped and counted (:attr:`LiveServer.errors`).

The loop never waits for the server: it writes the ring and goes on. The server's
threads (daemons, closed by :meth:`LiveServer.close`) read the ring, assemble the poses
(:meth:`~sipfbm.model.dynamics.SIPFBM.observables`) and send; a client that stops reading is
dropped after ``send_timeout_s``. Why the standard library rather than ``websockets``:
the server only sends, so the protocol needed is the handshake and a frame header (about
60 lines here, checked against the ``websockets`` client in the tests), and
``sipfbm run --live`` then needs no extra package.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import http
import http.server
import ipaddress
import math
import re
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

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.core.outputs import dumps
from sipfbm.core.params import Parameters
from sipfbm.realtime.ring import SampleRing

#: RFC 6455's key suffix for the handshake's ``Sec-WebSocket-Accept``.
WS_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
#: At most this many pages are streamed to at once.
MAX_CLIENTS = 4
#: Loopback names accepted in the ``Host`` header when the server binds a loopback address.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
#: A ``Host`` header's value: a name or IPv4 address, or a bracketed IPv6 address, and a port (RFC 7230, 5.4).
HOST_FORM = re.compile(r"(?:[A-Za-z0-9][A-Za-z0-9.-]{0,252}|\[[0-9A-Fa-f:.]{2,45}\])(?::[0-9]{1,5})?")
#: The name of the server's threads that each serve one connection.
CONNECTION_THREAD = "sipfbm-live-connection"
#: Stands for the request's ``Host`` in the page built once (:meth:`LiveServer.page_for`).
_HOST_MARK = "sipfbm-live-host.invalid"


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
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.viz.viewer import frame_batch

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
        network without authentication beyond the URL's token; an empty one is refused
        (it would bind every interface).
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
    max_connections : int
        Connections open at once, at most (1 to 1024; the streams count among them).
    header_timeout_s : float
        A connection must send its request's line and headers within this long in all, s (more than 0,
        at most 3600).
    accept_hz : float
        New connections accepted a second, at most, 1/s (1 to 100000).

    Raises
    ------
    SettingsError
        An empty host, a port out of 0-65535, a rate, stride or limit out of range, or an address that
        cannot be bound.
    """

    def __init__(self, ring: SampleRing, params: Parameters, *, host: str = "127.0.0.1", port: int = 0,
                 rate_hz: float = 30.0, stride: int = 10, branch: int = 1, title: str = "sipfbm live",
                 send_timeout_s: float = 5.0, knocks: list | None = None, max_connections: int = 32,
                 header_timeout_s: float = 2.0, accept_hz: float = 100.0) -> None:
        _check_settings(host, port, rate_hz, stride)
        _check_limits(max_connections, header_timeout_s, accept_hz)
        self.ring, self.params, self.branch, self.title = ring, params, branch, title
        self.knocks = [dict(kn) for kn in knocks or []]
        self.rate_hz, self.stride, self.send_timeout_s = float(rate_hz), int(stride), float(send_timeout_s)
        self.token = secrets.token_urlsafe(16)
        self.stopping = threading.Event()
        self.final: dict[str, Any] = {}
        self.streams: list[threading.Thread] = []
        self.sent = 0  # batches sent, all pages
        self.errors = 0  # connections that failed with an exception (dropped, nothing printed)
        self._lock = threading.Lock()  # the server's own bookkeeping (never taken by the loop)
        gate = _Gate(int(max_connections), float(header_timeout_s))
        try:
            self.httpd = _HTTPServer((host, int(port)), _Handler, self, gate, float(accept_hz))
        except OSError as exc:
            raise SettingsError(f"the live view cannot listen on {host}:{port}: {exc.strerror or exc}",
                                ("live",)) from None
        bound, self.port = self.httpd.server_address[:2]
        self.host = bound  # the address bound (``localhost`` binds 127.0.0.1)
        self.loopback = _is_loopback(bound)
        self.netloc = f"[{bound}]:{self.port}" if ":" in bound else f"{bound}:{self.port}"
        from sipfbm.model.dynamics import SIPFBM
        from sipfbm.viz.viewer import live_viewer_html

        # the compiled kernels are loaded here, before the run: loading them in a stream's thread would hold
        # the interpreter lock for a long while during the run
        self.model = SIPFBM(params, branch=branch)
        batch_of(_one_sample(), params, stride=1, branch=branch, model=self.model)
        page = live_viewer_html(params, url=f"ws://{_HOST_MARK}/{self.token}/ws", title=title)
        self._page = page.encode("utf-8")
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                       name="sipfbm-live", daemon=True)

    @property
    def url(self) -> str:
        """The page's address, with the token and the address bound: ``http://127.0.0.1:PORT/TOKEN/``."""
        return f"http://{self.netloc}/{self.token}/"

    @property
    def ws_url(self) -> str:
        """The stream's address: ``ws://127.0.0.1:PORT/TOKEN/ws``."""
        return f"ws://{self.netloc}/{self.token}/ws"

    def page_for(self, host: str) -> bytes:
        """The viewer page, its stream at the ``host`` (``NAME:PORT``, checked by the caller) it was asked from.

        Parameters
        ----------
        host : str
            The request's ``Host``, matching :data:`HOST_FORM` (nothing to escape in HTML or JSON).

        Returns
        -------
        bytes
            The page, UTF-8.
        """
        return self._page.replace(_HOST_MARK.encode("ascii"), host.encode("ascii"))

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
        """Send each page the rest and the :meth:`finish` batch, close the streams, the connections and the socket.

        Parameters
        ----------
        timeout_s : float
            How long to wait for the streams' threads, all together, s; then their connections are cut.
        """
        self.stopping.set()
        if self.thread.is_alive():
            self.httpd.shutdown()
        self.httpd.server_close()
        self.httpd.gate.cut(busy=False)  # the connections still sending a request: nothing to finish
        with self._lock:
            streams = list(self.streams)
        deadline = time.monotonic() + timeout_s
        for th in streams:
            th.join(max(0.0, deadline - time.monotonic()))
        self.httpd.gate.cut(busy=True)  # a page that did not take its last batch in time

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
        Address to bind (``127.0.0.1``; any other is unauthenticated, see the module docstring; an
        empty one is refused, not taken for every interface).
    branch : {1, -1}
        The five-bar's assembly branch.
    knocks : list of dict, optional
        The run's planned knocks.
    title : str
        The page's title.

    Yields
    ------
    LiveServer or None
        Its :attr:`LiveServer.ring` is the loop's ``tap``; :attr:`LiveServer.url` the page, at the
        address bound.

    Raises
    ------
    SettingsError
        As :class:`LiveServer` (an empty host, a bad port, an address that cannot be bound).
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
    from sipfbm.realtime.ring import Samples

    return Samples(first=0, t=np.zeros(1), y=S.PAPER_EQUILIBRIUM[None, :].copy(), tau=np.zeros((1, 2)), lost=0)


def _check_settings(host: str, port: int, rate_hz: float, stride: int) -> None:
    if not isinstance(host, str) or not host.strip():
        raise SettingsError(f"the live host must be an address to listen on (127.0.0.1, or 0.0.0.0 for every "
                            f"interface), got {host!r}", ("live",))
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise SettingsError(f"the live view's port must be an integer from 0 to 65535, got {port!r}", ("live",))
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not 1 <= rate_hz <= 200:
        raise SettingsError(f"the live view's rate must be 1 to 200 Hz, got {rate_hz!r}", ("rate_hz",))
    if isinstance(stride, bool) or not isinstance(stride, int) or not 1 <= stride <= 1000:
        raise SettingsError(f"the live view's stride must be an integer from 1 to 1000, got {stride!r}",
                            ("stride",))


def _check_limits(max_connections: int, header_timeout_s: float, accept_hz: float) -> None:
    if isinstance(max_connections, bool) or not isinstance(max_connections, int) or not 1 <= max_connections <= 1024:
        raise SettingsError(f"the live view's max_connections must be an integer from 1 to 1024, got "
                            f"{max_connections!r}", ("max_connections",))
    if not _number(header_timeout_s) or not 0 < header_timeout_s <= 3600:
        raise SettingsError(f"the live view's header_timeout_s must be more than 0 and at most 3600 s, got "
                            f"{header_timeout_s!r}", ("header_timeout_s",))
    if not _number(accept_hz) or not 1 <= accept_hz <= 1e5:  # at least 1: the accepting thread sleeps 1/accept_hz
        raise SettingsError(f"the live view's accept_hz must be 1 to 100000 per s, got {accept_hz!r}", ("accept_hz",))


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_loopback(address: str) -> bool:
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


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


class _Gate:
    """The server's open connections: at most ``cap``, each sending its request's head within ``timeout_s``.

    A connection is *waiting* from its accept until its request's line and headers are read (deadline:
    ``timeout_s`` after the accept), then *busy* (answering, or streaming) until it closes.

    Parameters
    ----------
    cap : int
        Connections open at once, at most.
    timeout_s : float
        How long a connection may take to send its request's head, s.
    """

    def __init__(self, cap: int, timeout_s: float) -> None:
        self.cap, self.timeout_s = cap, timeout_s
        self._open: dict[socket.socket, float] = {}  # connection -> deadline of its head (monotonic s; inf: busy)
        self._lock = threading.Lock()  # a socket is shut down only while registered, so never after its close

    def __len__(self) -> int:
        return len(self._open)

    def admit(self, sock: socket.socket) -> bool:
        """Register a new connection; at the cap, in place of the oldest waiting one (cut). False: all are busy."""
        with self._lock:
            if len(self._open) >= self.cap:
                oldest = min(self._open, key=self._open.__getitem__)
                if self._open[oldest] == math.inf:
                    return False
                self._cut(oldest)
            self._open[sock] = time.monotonic() + self.timeout_s
            return True

    def busy(self, sock: socket.socket) -> None:
        """The connection's request head is read: no deadline from now on."""
        with self._lock:
            if sock in self._open:
                self._open[sock] = math.inf

    def drop(self, sock: socket.socket) -> None:
        """Forget a connection (before it is closed)."""
        with self._lock:
            self._open.pop(sock, None)

    def expire(self) -> None:
        """Cut the connections past their head's deadline."""
        now = time.monotonic()
        with self._lock:
            for sock in [s for s, deadline in self._open.items() if deadline < now]:
                self._cut(sock)

    def cut(self, *, busy: bool) -> None:
        """Cut every waiting connection, and the busy ones too if ``busy``."""
        with self._lock:
            for sock in [s for s, deadline in self._open.items() if busy or deadline < math.inf]:
                self._cut(sock)

    def _cut(self, sock: socket.socket) -> None:
        """Unregister and shut down (its thread's blocked read or write returns); the lock is held."""
        del self._open[sock]
        try:
            sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass


class _HTTPServer(http.server.ThreadingHTTPServer):
    """A thread per admitted connection (daemons), admitted by the :class:`_Gate`; accepts paced; silent."""

    daemon_threads = True
    block_on_close = False
    request_queue_size = 64  # the kernel's queue of connections not yet accepted

    def __init__(self, address, handler, live: LiveServer, gate: _Gate, accept_hz: float) -> None:
        self.live, self.gate, self.accept_period = live, gate, 1.0 / accept_hz
        self.next_accept = 0.0
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        super().__init__(address, handler)

    def get_request(self):
        """Accept one connection, at most one each ``1 / accept_hz`` s (the rest wait in the kernel's queue)."""
        now = time.monotonic()
        if self.next_accept > now:
            time.sleep(self.next_accept - now)
        self.next_accept = max(now, self.next_accept) + self.accept_period
        return super().get_request()

    def process_request(self, request, client_address) -> None:
        """A thread (a daemon) for an admitted connection; 503 at once, in this thread, when all are busy."""
        if self.gate.admit(request):
            threading.Thread(target=self.process_request_thread, args=(request, client_address),
                             name=CONNECTION_THREAD, daemon=True).start()
            return None
        try:
            request.settimeout(0.0)  # never wait: a client not reading its 503 is not waited for
            request.send(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
        except OSError:
            pass
        self.shutdown_request(request)
        return None

    def service_actions(self) -> None:
        """Between accepts (every ``poll_interval`` at least): cut the connections past their head's deadline."""
        self.gate.expire()

    def shutdown_request(self, request) -> None:
        self.gate.drop(request)
        super().shutdown_request(request)

    def handle_error(self, request, client_address) -> None:
        """Count it; print nothing (the library never prints; the connection is closed by the caller)."""
        with self.live._lock:
            self.live.errors += 1


class _Handler(http.server.BaseHTTPRequestHandler):
    """The page at ``/TOKEN/``, the stream at ``/TOKEN/ws``, 204 at ``/favicon.ico``; everything else refused.

    One request per connection; a malformed one (not three words on its line, binary data, no valid
    ``Host``) is 400 with a status line, whatever the version it claims.
    """

    server_version = "sipfbm-live"
    protocol_version = "HTTP/1.1"
    default_request_version = "HTTP/1.1"  # so that every refusal has a status line (http.server's: HTTP/0.9)

    def log_message(self, format: str, *args) -> None:  # noqa: A002 - the library never prints
        return None

    def version_string(self) -> str:
        return self.server_version  # the Server header names no Python version

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """http.server's own refusals (400, 414, 431, 501, 505) as ours: the standard reason, nothing echoed."""
        self._refuse(int(code), http.HTTPStatus(code).phrase)

    def setup(self) -> None:
        self.timeout = self.server.gate.timeout_s  # each read of the request's head, s (the gate bounds the sum)
        super().setup()

    def handle(self) -> None:
        """One request (no keep-alive: an idle connection holds no thread); binary data refused at its first byte."""
        try:
            first = self.connection.recv(1, socket.MSG_PEEK)
        except OSError:  # timed out or cut before a byte came: nothing to answer
            return None
        if first and not b"A" <= first <= b"Z":  # not a method's first letter: a TLS hello, garbage
            return self._malformed("not an HTTP request")
        if first:
            self.handle_one_request()
        return None

    def parse_request(self) -> bool:
        if len(self.raw_requestline.split()) != 3:  # HTTP/0.9 (two words), an empty line, garbage
            return self._malformed("not an HTTP/1.x request line")
        if not super().parse_request():
            return False
        self.server.gate.busy(self.connection)
        if self._host() is None:
            return self._malformed("no valid Host")
        return True

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        live: LiveServer = self.server.live
        host = self._host()
        if live.loopback and host.lower() not in {f"{name}:{live.port}" for name in LOOPBACK_NAMES} | {live.netloc}:
            return self._refuse(403, "foreign Host")
        if self.path == "/favicon.ico":  # the browser asks; none (an error in its console otherwise)
            return self._reply(204, b"", {"Cache-Control": "max-age=86400"})
        if self.path == f"/{live.token}/":
            return self._reply(200, live.page_for(host), {"Content-Type": "text/html; charset=utf-8",
                                                          "Cache-Control": "no-store"})
        if self.path != f"/{live.token}/ws":
            return self._refuse(404, "not found")
        return self._upgrade(live, host)

    def _host(self) -> str | None:
        """The request's one ``Host``, if of :data:`HOST_FORM` (RFC 7230, 5.4: else 400)."""
        hosts = self.headers.get_all("Host") or []
        if len(hosts) != 1 or not HOST_FORM.fullmatch(hosts[0].strip()):
            return None
        return hosts[0].strip()

    def _upgrade(self, live: LiveServer, host: str) -> None:
        origin = self.headers.get("Origin")
        keys = self.headers.get_all("Sec-WebSocket-Key") or []
        if origin is not None and origin.strip().lower() != f"http://{host.lower()}":
            return self._refuse(403, "foreign Origin")
        connection = {word.strip().lower() for word in (self.headers.get("Connection") or "").split(",")}
        if (self.headers.get("Upgrade") or "").strip().lower() != "websocket" or "upgrade" not in connection \
                or (self.headers.get("Sec-WebSocket-Version") or "").strip() != "13" \
                or len(keys) != 1 or not _valid_key(keys[0].strip()):
            return self._refuse(400, "not a WebSocket request")
        if not live.admit():
            return self._refuse(503, "too many pages")
        self.send_response(101, "Switching Protocols")
        self.send_header("Upgrade", "websocket")
        self.send_header("Connection", "Upgrade")
        self.send_header("Sec-WebSocket-Accept", accept_key(keys[0].strip()))
        self.end_headers()
        self.wfile.flush()
        live.stream(self.connection)
        return None

    def _malformed(self, why: str) -> bool:
        """Answer 400 to a request that could not be parsed; False (for :meth:`parse_request`)."""
        self.command, self.request_version, self.requestline = None, self.default_request_version, ""
        self._refuse(400, why)
        return False

    def _refuse(self, code: int, why: str) -> None:
        self._reply(code, why.encode("utf-8"), {"Content-Type": "text/plain; charset=utf-8"})

    def _reply(self, code: int, body: bytes, headers: dict[str, str]) -> None:
        """A whole response, and the connection closed after it."""
        self.send_response(code)
        for name, value in headers.items():
            self.send_header(name, value)
        if code != 204:
            self.send_header("Content-Length", str(len(body)))
        self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(body)
        self.close_connection = True


def _valid_key(key: str) -> bool:
    """Whether a ``Sec-WebSocket-Key`` is the base64 of 16 bytes (RFC 6455, 4.1 and 11.3.1)."""
    try:
        return len(key) == 24 and len(base64.b64decode(key.encode("ascii"), validate=True)) == 16
    except (UnicodeEncodeError, binascii.Error):
        return False
