"""The simulated rig's process: :class:`RigServer` on its end of the socket pair, and :func:`serve`.

The rig advances the nonlinear model in real time (compiled RK4 in ticks of
``tick_s``, on absolute deadlines, catching up if it falls behind), holds the
last torque it received, answers encoder reads with quantized angles, and can
lose packets and delay its answers. It is started by
:class:`~sipfbm.realtime.sim.client.SimPlant` (as
``python -m sipfbm.realtime.sim.server``, its configuration, the run's token
and the descriptor of its end of the socket pair on one JSON line of stdin),
runs in its own session, and prints :data:`~sipfbm.realtime.sim.config.READY`
on its first line of stdout when it serves.

It keeps statistics (commands received, the last torque applied, whether any
torque beyond ``report_limit`` ever arrived, the datagrams it dropped) that
tests query with ``S``. It obeys only the loop that started it (the run's
token in every request, on a channel only the loop holds), and it protects
itself: it zeroes its torque and disables its drives for good when its model
fails, when no command arrives within its watchdog time, on SIGTERM, and when
the loop's process is gone or has closed its end of the socket pair (then it
exits). Once stopped, it answers reads with ``F`` and the reason.

:class:`RigServer` holds its end of the socket pair, real time, packet loss
and latency, the checks of every datagram, the rig's own safety, and one
handler per datagram kind of :mod:`sipfbm.realtime.protocol`, in a dispatch
table; the physics is :class:`~sipfbm.realtime.sim.physics.RigPhysics`'s.
"""

from __future__ import annotations

import gc
import json
import os
import random
import select
import signal
import socket
import sys
import time
from collections.abc import Callable

from sipfbm.core.errors import SettingsError
from sipfbm.realtime import protocol as P
from sipfbm.realtime.sim.config import READY, RigConfig
from sipfbm.realtime.sim.physics import RigPhysics

#: Why the rig stops when the loop's end of the socket pair is closed.
LOOP_END_CLOSED = "the loop's end of its socket pair is closed"


class RigServer:
    """The simulated rig's side of the socket pair: real time, packet loss, latency, statistics, its own safety.

    Each datagram is read by :func:`.protocol.parse_request` and handled by
    the entry of its kind in :attr:`handlers`; a handler takes the payload's
    fields and returns False to end the rig. Before the dispatch, in
    :meth:`receive`: a datagram that is not a request of its length is dropped
    and counted (``malformed``), and so is one without the run's token
    (``foreign``); then the simulated loss. Its socket is one end of a
    :func:`socket_pair` whose other end only the loop holds: there is no
    sender to check, and no address to answer but the pair's.

    The rig stops itself (:meth:`stop_safely`: torque zeroed, drives disabled,
    for good; reads answered ``F`` with the reason) when its model fails, when
    no command arrived within ``watchdog_s`` while enabled, on SIGTERM, and
    when its parent is gone (the end of ``parent_pipe``, a new parent pid, or
    the loop's end of the socket pair closed); an orphan exits
    ``orphan_grace_s`` later.

    Parameters
    ----------
    config : RigConfig
        Latency, loss, seed, ``report_limit``, ``max_runtime_s``,
        ``watchdog_s`` and ``orphan_grace_s`` are used here.
    physics : RigPhysics
        The rig it serves.
    sock : socket.socket
        The rig's end of a :func:`socket_pair` (made non-blocking here; the
        caller closes it).
    token : bytes
        The run's token (:data:`.protocol.TOKEN_BYTES` bytes); requests without it are foreign.
    parent_pid : int, optional
        The loop's process: the rig stops and exits when its parent is no longer this pid.
    parent_pipe : int, optional
        A file descriptor the parent holds open (the rig's stdin): its end of file means the parent is gone.

    Raises
    ------
    SettingsError
        ``sock`` is not an ``AF_UNIX`` ``SOCK_SEQPACKET`` socket (the rig
        serves no socket that another process could reach).
    """

    #: Requests that the simulated network can lose.
    LOSSY = frozenset((P.READ, P.WRITE))
    #: Datagrams handled per :meth:`receive`, so that a flood cannot stop the physics.
    BATCH = 64

    def __init__(self, config: RigConfig, physics: RigPhysics, *, sock: socket.socket, token: bytes,
                 parent_pid: int | None = None, parent_pipe: int | None = None) -> None:
        if (sock.family, sock.type) != (socket.AF_UNIX, socket.SOCK_SEQPACKET):
            raise SettingsError(f"the rig serves one end of a socket pair (AF_UNIX, SOCK_SEQPACKET), not a "
                                f"{sock.family.name} {sock.type.name} socket", ("sock",))
        self.config, self.physics, self.token = config, physics, bytes(token)
        self.parent_pid, self.parent_pipe = parent_pid, parent_pipe
        self.rng = random.Random(config.seed)
        self.sock = sock
        self.sock.setblocking(False)
        self.connected = True  # until the loop's end of the socket pair is closed
        self.stats = {"commands": 0, "reads": 0, "dropped_in": 0, "dropped_out": 0, "last_tau": [0.0, 0.0],
                      "max_abs_tau": 0.0, "over_limit": 0, "torques_after_disable": 0, "malformed": 0,
                      "foreign": 0, "fault": None, "fault_at_ns": None}
        self.fault: str | None = None  # why the rig stopped itself, for good
        self.signalled: str | None = None  # set by SIGTERM
        self.orphan_since: int | None = None
        self.pending: list[tuple[int, bytes]] = []  # delayed answers: (due, ns; payload)
        self.tick_ns = int(round(physics.tick_s * 1e9))
        self.watchdog_ns = int(config.watchdog_s * 1e9)
        self.t0 = time.perf_counter_ns()  # the rig's clock origin; reset at the first enable
        self.next_tick = self.t0 + self.tick_ns
        self.end_ns = self.t0 + int(config.max_runtime_s * 1e9)
        self.last_command = self.t0
        self.handlers: dict[bytes, Callable[[tuple], bool]] = {
            P.READ: self.on_read, P.WRITE: self.on_write, P.ENABLE: self.on_enable, P.DISABLE: self.on_disable,
            P.TILT: self.on_tilt, P.STATS: self.on_stats, P.QUIT: self.on_quit}

    def serve(self) -> str:
        """Run until a quit request, ``max_runtime_s``, SIGTERM or the parent's end; advance the physics in real time.

        Returns
        -------
        str
            Why it ended: ``"quit"``, or the reason it stopped itself.
        """
        while True:
            now = time.perf_counter_ns()
            self._advance(now)
            if self.pending:
                self._send_due(now)
            wait = (min([self.next_tick] + [d for d, _ in self.pending]) - time.perf_counter_ns()) / 1e9
            ready, _, _ = select.select(self._watched(), [], [], max(0.0, wait))
            if self.sock in ready and not self.receive():
                return "quit"
            if self.parent_pipe is not None and self.parent_pipe in ready:
                self._read_parent_pipe()
            end = self.check(time.perf_counter_ns())  # after receiving: a command waiting in the socket counts
            if end is not None:
                return end

    def _watched(self) -> list:
        """What :meth:`serve` waits on: the socket while the loop holds its end, the parent's pipe until it ends."""
        return ([self.sock] if self.connected else []) + ([self.parent_pipe] if self.parent_pipe is not None else [])

    def _advance(self, now: int) -> None:
        physics = self.physics
        if not physics.started:
            self.next_tick = now + self.tick_ns
        while now >= self.next_tick:  # advance to the present in whole ticks, torque held
            physics.step()
            self.next_tick += self.tick_ns

    def _read_parent_pipe(self) -> None:
        try:
            if os.read(self.parent_pipe, 4096):
                return  # the parent wrote something: ignored
        except OSError:
            pass
        self._orphaned("its parent process is gone")

    def _loop_end_closed(self) -> bool:
        """True if the loop's end of the socket pair is closed (``POLLHUP``): an empty read may be a datagram."""
        poller = select.poll()
        poller.register(self.sock, select.POLLIN)
        return any(events & select.POLLHUP for _, events in poller.poll(0))

    def _disconnected(self) -> None:
        """The loop's end of the socket pair is closed: nothing more can come, nothing can be answered."""
        self.connected = False
        self._orphaned(LOOP_END_CLOSED)

    def _orphaned(self, reason: str) -> None:
        if self.orphan_since is None:
            self.stop_safely(reason)
            self.orphan_since = time.perf_counter_ns()
            self.parent_pipe = None

    def check(self, now: int) -> str | None:
        """The rig's own safety checks, at time ``now`` (ns): None to go on, else why the rig ends.

        In order: the parent gone (stop, then end after ``orphan_grace_s``),
        SIGTERM, ``max_runtime_s``, the model's failure and the command
        watchdog (both stop the rig for good, which goes on answering).

        Parameters
        ----------
        now : int
            The time, ns on :func:`time.perf_counter_ns`.
        """
        if self.parent_pid is not None and self.orphan_since is None and os.getppid() != self.parent_pid:
            self._orphaned("its parent process is gone")
        if self.orphan_since is not None:
            return self.fault if now - self.orphan_since >= self.config.orphan_grace_s * 1e9 else None
        if self.signalled or now > self.end_ns:
            self.stop_safely(self.signalled or f"ran for its maximum of {self.config.max_runtime_s:g} s")
            return self.fault
        if self.fault is None:
            if self.physics.status != "ok":
                self.stop_safely(self.physics.status)
            elif self.physics.enabled and now - self.last_command > self.watchdog_ns:
                self.stop_safely(f"watchdog: no command for {(now - self.last_command) / 1e6:.1f} ms "
                                 f"(its limit {self.config.watchdog_s * 1e3:g} ms)")
        return None

    def stop_safely(self, reason: str) -> None:
        """Zero the torque and disable the drives for good; reads are answered ``F`` with the first reason.

        Parameters
        ----------
        reason : str
            Why (kept in the statistics as ``fault``, with ``fault_at_ns`` on
            :func:`time.monotonic_ns`, and written to the rig's stderr).
        """
        self.physics.disable()
        self.stats["last_tau"] = [0.0, 0.0]
        if self.fault is None:
            self.fault = reason
            self.stats["fault"], self.stats["fault_at_ns"] = reason, time.monotonic_ns()
            print(f"sipfbm rig: {reason}; torque zeroed, drives disabled", file=sys.stderr, flush=True)

    def _send_due(self, now: int) -> None:
        keep = []
        for due, payload in self.pending:
            if due <= now:
                self._send(payload)
            else:
                keep.append((due, payload))
        self.pending = keep

    def _send(self, payload: bytes) -> None:
        try:
            self.sock.send(payload)
        except OSError:
            pass  # a full queue (the loop not reading), the loop's end closed: the answer is lost, as on a network

    def receive(self) -> bool:
        """Handle the datagrams waiting on the socket (at most :attr:`BATCH`); False if one asked the rig to quit."""
        for _ in range(self.BATCH):
            try:
                data = self.sock.recv(512)
            except BlockingIOError:  # nothing left
                return True
            except ConnectionResetError:  # the loop closed its end with answers unread: what it sent comes next
                continue
            except OSError:
                self._disconnected()
                return True
            if not data and self._loop_end_closed():
                self._disconnected()
                return True
            try:
                kind, fields = P.parse_request(data, self.token)
            except P.ForeignDatagram:
                self.stats["foreign"] += 1
                continue
            except P.DatagramError:
                self.stats["malformed"] += 1
                continue
            if kind in self.LOSSY and self.config.loss and self.rng.random() < self.config.loss:
                self.stats["dropped_in"] += 1
                continue
            if not self.handlers[kind](fields):
                return False
        return True

    def reply(self, payload: bytes, *, delay: bool = False) -> None:
        """Send ``payload`` to the loop, after the configured latency if ``delay``.

        Parameters
        ----------
        payload : bytes
            The datagram.
        delay : bool
            Hold the answer for ``latency_s`` (encoder answers).
        """
        if delay and self.config.latency_s:
            self.pending.append((time.perf_counter_ns() + int(self.config.latency_s * 1e9), payload))
        else:
            self._send(payload)

    def on_read(self, fields: tuple) -> bool:
        """``R``: answer with the quantized angles (the answer may be lost, or delayed); ``F`` once stopped.

        Parameters
        ----------
        fields : tuple
            ``(seq,)``.
        """
        self.stats["reads"] += 1
        if self.fault is not None:
            self.reply(P.fault(self.fault))
            return True
        if self.config.loss and self.rng.random() < self.config.loss:
            self.stats["dropped_out"] += 1
            return True
        # stamped with the time of the state it reports (the last tick), as an encoder's sample is with its own
        self.reply(P.measurement(fields[0], self.physics.tick * self.tick_ns, self.physics.angles()), delay=True)
        return True

    def on_write(self, fields: tuple) -> bool:
        """``W``: hold the torques if enabled (a nonzero torque while disabled is counted); feeds the watchdog.

        Parameters
        ----------
        fields : tuple
            ``(seq, tau1, tau2)``, torques in N m (finite: checked by the protocol).
        """
        _, t1, t2 = fields
        stats = self.stats
        stats["commands"] += 1
        self.last_command = time.perf_counter_ns()
        if self.fault is not None or not self.physics.command(t1, t2):
            if t1 or t2:
                stats["torques_after_disable"] += 1
            return True
        stats["last_tau"] = [t1, t2]
        m = max(abs(t1), abs(t2))
        stats["max_abs_tau"] = max(stats["max_abs_tau"], m)
        if m > self.config.report_limit:
            stats["over_limit"] += 1
        return True

    def on_enable(self, fields: tuple) -> bool:
        """``E``: enable the drives (not once the rig stopped itself); the first enable starts the physics.

        Parameters
        ----------
        fields : tuple
            ``()``.
        """
        if self.fault is not None:
            return True
        if self.physics.enable():
            self.t0 = time.perf_counter_ns()
            self.next_tick = self.t0 + self.tick_ns
        self.last_command = time.perf_counter_ns()  # the watchdog counts from the enable
        return True

    def on_disable(self, fields: tuple) -> bool:
        """``D``: zero the torques and disable the drives.

        Parameters
        ----------
        fields : tuple
            ``()``.
        """
        self.physics.disable()
        self.stats["last_tau"] = [0.0, 0.0]
        return True

    def on_tilt(self, fields: tuple) -> bool:
        """``T``: fault injection, set the tilt (any float: a NaN makes the model fail at its next tick).

        Parameters
        ----------
        fields : tuple
            ``(phi, theta)``, rad.
        """
        self.physics.set_tilt(*fields)
        return True

    def on_stats(self, fields: tuple) -> bool:
        """``S``: answer the statistics as ``J`` + JSON (a monitor holding the loop's end and the token may ask).

        Parameters
        ----------
        fields : tuple
            ``()``.
        """
        physics = self.physics
        reply = dict(self.stats, enabled=physics.enabled, status=physics.status, t=physics.t, z=physics.z.tolist(),
                     tau=physics.tau.tolist(), pid=os.getpid())
        self.reply(P.JSON + json.dumps(reply).encode())
        return True

    def on_quit(self, fields: tuple) -> bool:
        """``Q``: zero the torque, disable the drives, and end the rig.

        Parameters
        ----------
        fields : tuple
            ``()``.
        """
        self.physics.disable()
        return False


def serve(config: RigConfig, *, token: bytes, sock_fd: int, parent_pid: int | None = None,
          parent_pipe: int | None = None) -> str:
    """The rig process: build the physics, print :data:`READY` on stdout, serve until told to quit or stopped.

    SIGINT is ignored (the rig also runs in its own session, away from the
    terminal's Ctrl-C: the loop stops it); SIGTERM stops it safely.

    Parameters
    ----------
    config : RigConfig
        The rig.
    token : bytes
        The run's token.
    sock_fd : int
        The descriptor of the rig's end of the :func:`socket_pair` (inherited; closed on the way out).
    parent_pid : int, optional
        The loop's process id (see :class:`RigServer`).
    parent_pipe : int, optional
        A descriptor whose end of file means the parent is gone (see :class:`RigServer`).

    Returns
    -------
    str
        Why it ended (:meth:`RigServer.serve`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with socket.socket(fileno=sock_fd) as sock:
        sock.set_inheritable(False)
        physics = RigPhysics(config)
        gc.collect()
        gc.disable()
        P.measurement(0, 0, (0.0, 0.0, 0.0, 0.0))  # warm the answer path before the first request
        server = RigServer(config, physics, sock=sock, token=token, parent_pid=parent_pid, parent_pipe=parent_pipe)

        def on_term(signum, frame):
            server.signalled = "stopped by SIGTERM"

        signal.signal(signal.SIGTERM, on_term)
        print(READY, flush=True)
        return server.serve()


def _main() -> None:  # pragma: no cover - the child process; tested through SimPlant
    import stat

    start = json.loads(sys.stdin.buffer.readline())
    stdin_is_pipe = stat.S_ISFIFO(os.fstat(0).st_mode)
    serve(RigConfig(**start["config"]), token=bytes.fromhex(start["token"]), sock_fd=start["sock_fd"],
          parent_pid=start.get("parent_pid"), parent_pipe=0 if stdin_is_pipe else None)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # at once: the interpreter's teardown (numba's included) takes a while and has nothing to save

if __name__ == "__main__":  # pragma: no cover - the child process
    _main()
