"""A simulated rig in its own process, over a socket pair: the software-in-the-loop plant.

The rig advances the nonlinear model in real time (compiled RK4 in ticks of
``tick_s``, on absolute deadlines, catching up if it falls behind), holds the
last torque it received, answers encoder reads with quantized angles, and can
lose packets and delay its answers. It is started by :class:`SimPlant` (as
``python -m sipfbm.realtime.simrig``, its configuration, the run's token and
the descriptor of its end of the socket pair on one JSON line of stdin), runs
in its own session, and prints :data:`READY` on its first line of stdout when
it serves.

The loop and the rig talk over a :func:`socket_pair` that the loop makes
before it starts the rig: the rig's process inherits one end (``pass_fds``),
the loop keeps the other. Neither end has an address and nothing listens, so
no other process can send to the rig or read its answers (a UDP port on
127.0.0.1, as before, let any local user's flood stop a run). Each message is
one datagram of :mod:`.protocol`.

The pendulum is held at its start state until the drives are first enabled
(as a rig is held by hand until its controller runs); from then on the physics
runs, and the rig's clock counts from that moment. It applies torque only while
enabled; "disable" zeroes the torque first. It keeps statistics (commands
received, the last torque applied, whether any torque beyond ``report_limit``
ever arrived, the datagrams it dropped) that tests query with ``S``.

It obeys only the loop that started it (the run's token in every request, on
a channel only the loop holds), and it protects itself: it zeroes its torque
and disables its drives for good when its model fails, when no command arrives
within its watchdog time, on SIGTERM, and when the loop's process is gone or
has closed its end of the socket pair (then it exits). Once stopped, it
answers reads with ``F`` and the reason.

Three pieces: :class:`RigPhysics` (the model, the torque held, the knocks, the
encoders; no sockets, no clock: it advances when told, so it is tested in
process), :class:`RigServer` (its end of the socket pair, real time, packet
loss and latency, the checks of every datagram, the rig's own safety, and one
handler per datagram kind of :mod:`.protocol`, in a dispatch table), and
:class:`SimPlant` (the loop's side).
"""

from __future__ import annotations

import gc
import json
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from sipfbm.realtime import protocol as P
from sipfbm.core.errors import SettingsError
from sipfbm.core.stops import StopCode
from sipfbm.realtime.plant import PlantError, PlantTimeout, Reading

#: The rig's first line of stdout: it serves from then on.
READY = "ready"
#: Why the rig stops when the loop's end of the socket pair is closed.
LOOP_END_CLOSED = "the loop's end of its socket pair is closed"


def socket_pair() -> tuple[socket.socket, socket.socket]:
    """A connected pair of sockets for a loop and its rig: ``(the loop's end, the rig's end)``.

    ``AF_UNIX``, ``SOCK_SEQPACKET``: datagrams kept whole and in order; the
    kernel drops none (a send to a full queue fails instead, and that datagram
    is lost, as on a network; the simulated losses are the rig's); each end
    sees the other's close (``POLLHUP``, then end of file). Neither end has a
    name, so no other process can reach them; both are non-inheritable (the
    loop hands the rig's end to its process with ``pass_fds``).
    """
    return socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)


@dataclass
class RigConfig:
    """Configuration of the simulated rig (JSON-serializable).

    Attributes
    ----------
    z0 : list of 8 floats
        Start state in the order of :mod:`sipfbm.core.state`, rad and rad/s; held
        until the drives are first enabled.
    params : dict
        The rig's :class:`~sipfbm.core.params.Parameters` as a dict (empty: Table 1).
    counts_per_rev : list of 4 floats or None
        Encoder counts per revolution of q1, phi, theta, q2 (None: exact angles).
    tick_s : float
        The physics' step, s.
    latency_s : float
        Delay of each answer, s.
    loss : float
        Probability that a read or write request, or a read's answer, is lost.
    seed : int
        Seed of the packet loss.
    knocks : list of dict
        Knocks in :meth:`sipfbm.scenario.disturbances.Knock.to_dict` form, times in s
        on the rig's clock (from the first enable); all at one arm.
    report_limit : float
        Torques beyond this (N m) are counted in the statistics' ``over_limit``.
    max_runtime_s : float
        The rig process exits after this long, s, whatever happens.
    watchdog_s : float
        The rig's own watchdog, s: while its drives are enabled, no valid
        command (``W``) for this long zeroes the torque and disables the
        drives for good (reads are then answered ``F`` with the reason).
        Default 5 ms, five periods of the 1 kHz loop; ``sipfbm run`` sets it
        to its ``--watchdog-ms``.
    orphan_grace_s : float
        When its parent (the loop's process) is gone, or has closed its end of
        the socket pair, the rig zeroes its torque, disables its drives and,
        after this long, exits, s (default 0; tests keep it a moment to ask for
        its statistics).
    """

    z0: list = field(default_factory=lambda: [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0])
    params: dict = field(default_factory=dict)
    counts_per_rev: list | None = field(default_factory=lambda: [4096.0] * 4)
    tick_s: float = 2.5e-4
    latency_s: float = 0.0
    loss: float = 0.0
    seed: int = 0
    knocks: list = field(default_factory=list)
    report_limit: float = math.inf
    max_runtime_s: float = 600.0
    watchdog_s: float = 5e-3
    orphan_grace_s: float = 0.0

    @classmethod
    def for_scenario(cls, scenario, *, duration_s: float, latency_s: float = 0.0, loss: float = 0.0,
                     seed: int = 0, watchdog_s: float = 5e-3) -> "RigConfig":
        """The rig of a :class:`~sipfbm.scenario.spec.Scenario`: its start, parameters, encoders and knocks.

        Parameters
        ----------
        scenario : Scenario
            Gives the start ``z0``, the parameters, the encoders and the knocks.
        duration_s : float
            Length of the run the rig serves, s; the rig lives a minute longer.
        latency_s : float
            Answer latency, s.
        loss : float
            Packet-loss probability, in [0, 1).
        seed : int
            Seed of the packet loss.
        watchdog_s : float
            The rig's watchdog, s (see the class's attributes).
        """
        p = scenario.params
        return cls(z0=np.asarray(scenario.z0, dtype=float).tolist(),
                   params={k: getattr(p, k) for k in p.__dataclass_fields__},
                   counts_per_rev=list(scenario.sensors.counts_per_rev or (4096.0,) * 4),
                   latency_s=latency_s, loss=loss, seed=seed, max_runtime_s=duration_s + 60.0, watchdog_s=watchdog_s,
                   knocks=[k.to_dict() for k in scenario.knocks])


class RigPhysics:
    """The simulated rig's physics, without sockets or clocks: it advances one tick per :meth:`step`.

    Holds the state (held at ``z0`` until the first :meth:`enable`), the torque
    last commanded while enabled (zero while disabled), the knocks' force for
    each tick (precomputed: tick ``i``, the time ``[i tick_s, (i + 1) tick_s)``,
    holds each knock's mean force over it by
    :func:`~sipfbm.scenario.disturbances.force_schedule`'s rule, so that it gets the
    knock's exact impulse; only a knock's first and last ticks can be partial),
    and the encoders (:meth:`angles`, quantized).

    Parameters
    ----------
    config : RigConfig
        Start, parameters, encoders, tick and knocks (the network settings are
        :class:`RigServer`'s).

    Raises
    ------
    SettingsError
        A knock that is not valid, or knocks at different arms.
    """

    def __init__(self, config: RigConfig) -> None:
        from sipfbm.engine import kernels
        from sipfbm.scenario.disturbances import Knock, edge_shares, knock_arm
        from sipfbm.model.dynamics import SIPFBM
        from sipfbm.core.params import Parameters

        params = Parameters.from_dict(config.params)
        model = SIPFBM(params)
        self._kernels = kernels
        self._p, self._branch = params.as_array(), model.branch
        # The model extensions (friction, rotors, actuator lag): sipfbm.engine.simloop.advance_ext, the lag's state in
        # self._applied; Table 1's rig keeps the kernel it always had.
        self.extended = params.extended
        self._x = np.array(params.extensions())
        self._applied = np.zeros(2)
        self.tick_s = float(config.tick_s)
        self._z = np.asarray(config.z0, dtype=float).reshape(1, 8).copy()
        self._tau = np.zeros((1, 2))
        self._out = np.empty((1, 8))
        self._status = np.zeros(1, dtype=np.int64)
        self._work = kernels.new_work()
        self.knocks = tuple(Knock.from_dict(k) for k in config.knocks)
        self.arm = knock_arm(self.knocks, params.lcp)
        # (first tick, last tick, share of the first, share of the last, Fx, Fy) per knock
        self._knock_ticks = [(*edge_shares(k, self.tick_s), k.force[0], k.force[1]) for k in self.knocks]
        self._F_zero, self._F = np.zeros((1, 3)), np.zeros((1, 3))
        counts = config.counts_per_rev
        self._steps = 2 * math.pi / np.asarray(counts, dtype=float) if counts else None
        self.enabled = False
        self.started = False  # the pendulum is held at z0 until the drives are first enabled
        self.tick = 0  # ticks simulated since then
        self.status = "ok"
        self._advance(self._F_zero, commit=False)  # compile (or load) before the first request

    @property
    def z(self) -> np.ndarray:
        """The true state, shape (8,), in the order of :mod:`sipfbm.core.state` (a copy)."""
        return self._z[0].copy()

    @property
    def tau(self) -> np.ndarray:
        """The torque held, [tau1, tau2], N m (a copy; zero while disabled)."""
        return self._tau[0].copy()

    @property
    def t(self) -> float:
        """The rig's time, s since the first enable (``tick x tick_s``)."""
        return self.tick * self.tick_s

    def enable(self) -> bool:
        """Enable the drives; the first enable releases the pendulum and starts the rig's clock.

        Returns
        -------
        bool
            True if this enable started the physics (the first one).
        """
        first = not self.started
        self.enabled = self.started = True
        return first

    def disable(self) -> None:
        """Zero the torque, then disable the drives (a disabled drive applies no torque: no lag)."""
        self._tau[:] = 0.0
        self._applied[:] = 0.0
        self.enabled = False

    def command(self, tau1: float, tau2: float) -> bool:
        """Hold the torques [tau1, tau2], N m, if the drives are enabled; ignore them if not.

        Parameters
        ----------
        tau1 : float
            Torque on the joint of q1, N m.
        tau2 : float
            Torque on the joint of q2, N m.

        Returns
        -------
        bool
            True if applied, False if ignored (drives disabled).
        """
        if not self.enabled:
            return False
        self._tau[0, 0], self._tau[0, 1] = tau1, tau2
        return True

    def set_tilt(self, phi: float, theta: float) -> None:
        """Fault injection: set the pendulum's tilt.

        Parameters
        ----------
        phi : float
            The tilt phi, rad.
        theta : float
            The tilt theta, rad.
        """
        self._z[0, 1], self._z[0, 2] = phi, theta

    def force(self, tick: int) -> np.ndarray:
        """The knocks' force held over tick ``tick``, (1, 3): (Fx, Fy, 0) in Sigma_0, N.

        Parameters
        ----------
        tick : int
            Tick index; tick ``i`` is ``[i tick_s, (i + 1) tick_s)`` on the rig's clock.
        """
        F = self._F_zero
        for first, last, share_first, share_last, fx, fy in self._knock_ticks:
            if first <= tick <= last:
                share = share_first if tick == first else share_last if tick == last else 1.0
                if F is self._F_zero:
                    F = self._F
                    F[0, 0] = F[0, 1] = 0.0
                F[0, 0] += share * fx
                F[0, 1] += share * fy
        return F

    def step(self) -> None:
        """Advance one tick with the torque and the tick's knock force held (nothing before the first enable).

        A failure of the model (e.g. the five-bar out of its workspace, or a
        state that became non-finite) freezes the state and is reported in
        :attr:`status` (``"ok"`` until then), named by its
        :class:`~sipfbm.core.stops.StopCode`.
        """
        if not self.started:
            return
        if self.status == "ok":
            self._advance(self.force(self.tick))
            if self._status[0]:
                code = int(self._status[0])
                self.status = f"its model failed: {StopCode(code).message(self.t)} (kernel status {code})"
            else:
                self._z[:] = self._out
        self.tick += 1

    @property
    def applied(self) -> np.ndarray:
        """The torque the drives apply, [tau1, tau2], N m (a copy): :attr:`tau` after the actuator lag."""
        return (self._applied if self.extended else self._tau[0]).copy()

    def _advance(self, F: np.ndarray, commit: bool = True) -> None:
        """One RK4 tick into ``self._out`` and ``self._status`` (the extended model's with its lag, if any)."""
        if not self.extended:
            self._kernels.dynamics_rows(self._z, self._tau, F, self.arm, self._p, self._branch, self.tick_s, 1,
                                        self._out, self._status, self._work)
            return
        from sipfbm.engine.simloop import advance_ext

        a = self._applied if commit else self._applied.copy()
        self._status[0] = advance_ext(self._z[0], self._tau[0], a, F[0], self.arm, self._p, self._x,
                                      self._branch, self.tick_s, 1, self._out[0])

    def angles(self) -> tuple[float, float, float, float]:
        """What the encoders read: q1, phi, theta, q2, rad, quantized to the counts per revolution."""
        a = self._z[0, :4]
        if self._steps is not None:
            a = self._steps * np.round(a / self._steps)
        return tuple(float(v) for v in a)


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


class SimPlant:
    """The :class:`~sipfbm.realtime.plant.Plant` of a simulated rig in a child process.

    :meth:`open` makes a :func:`socket_pair`, starts the rig in its own
    session (the terminal's Ctrl-C reaches the loop, which stops the rig, and
    not the rig itself) with one end of the pair, and keeps the other: no
    address, no port, nothing that another process could send to. It draws
    the run's token and hands it to the rig on its standard input with the
    configuration (so that no other process can read it from the command
    line), and keeps that pipe open: its end tells the rig that the loop is
    gone (as does the end of the loop's socket). The rig's stderr goes to a
    temporary file, quoted when the rig fails.

    Parameters
    ----------
    config : RigConfig, optional
        What the rig simulates and how it misbehaves (latency, packet loss);
        default :class:`RigConfig`'s.
    """

    def __init__(self, config: RigConfig | None = None) -> None:
        self.config = config or RigConfig()
        self.proc: subprocess.Popen | None = None
        self.sock: socket.socket | None = None  # the loop's end of the socket pair (non-blocking)
        self.seq = 0
        self._token = b""
        self._stderr = None

    @property
    def token(self) -> bytes:
        """The run's token (empty before :meth:`open`): whoever holds it may ask the rig for its statistics."""
        return self._token

    def open(self) -> None:
        """Start the rig's process on one end of a new socket pair, and keep the other (drives disabled).

        Raises
        ------
        PlantError
            If the rig did not start (its exit status and its last line of stderr are quoted).
        """
        import contextlib
        import secrets
        import tempfile

        self._token = secrets.token_bytes(P.TOKEN_BYTES)
        self._stderr = tempfile.TemporaryFile()
        with contextlib.ExitStack() as on_failure:
            loop_end, rig_end = socket_pair()
            on_failure.callback(loop_end.close)
            with rig_end:  # closed here once the rig has its copy: the rig's exit must close its end for good
                self.proc = subprocess.Popen([sys.executable, "-m", "sipfbm.realtime.simrig"], stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, stderr=self._stderr, text=True,
                                             start_new_session=True, pass_fds=(rig_end.fileno(),))
                start = {"config": asdict(self.config), "token": self._token.hex(), "parent_pid": os.getpid(),
                         "sock_fd": rig_end.fileno()}
            try:
                self.proc.stdin.write(json.dumps(start) + "\n")
                self.proc.stdin.flush()
            except OSError:
                pass  # the rig died at once: said below
            line = self.proc.stdout.readline()
            if line.strip() != READY:
                raise PlantError(f"the simulated rig did not start: {self._fate(wait_s=2.0) or repr(line)}")
            loop_end.setblocking(False)
            on_failure.pop_all()
        self.sock = loop_end

    def _fate(self, wait_s: float = 0.1) -> str:
        """What became of the rig's process: its exit status and the last line of its stderr."""
        if self.proc is None:
            return ""
        try:
            code = self.proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            status = "its process is still running"
        else:
            status = (f"killed by {signal.Signals(-code).name}" if code < 0 else f"it exited with status {code}")
        said = ""
        if self._stderr is not None:
            self._stderr.seek(0, 2)
            size = self._stderr.tell()
            self._stderr.seek(max(0, size - 4096))
            lines = [ln.strip() for ln in self._stderr.read().decode("utf-8", "replace").splitlines() if ln.strip()]
            said = f": {lines[-1]}" if lines else ""
        return status + said

    def _gone(self, exc: OSError | None) -> PlantError:
        """The error of a rig whose end of the socket pair is closed (``exc`` None: the end of file), or failed."""
        why = "its end of the socket pair is closed" if exc is None or isinstance(exc, ConnectionError) else \
            exc.strerror or str(exc)
        return PlantError(f"the simulated rig is not answering ({why}); {self._fate()}")

    def _send(self, payload: bytes) -> None:
        if self.sock is None:
            raise PlantError("the simulated rig is not open: call open() first")
        try:
            self.sock.send(payload)
        except BlockingIOError:
            pass  # the rig has not read its queue (stalled): the request is lost, as on a network
        except OSError as exc:
            raise self._gone(exc) from None

    def _receive(self, deadline: float, size: int) -> bytes | None:
        """The rig's next datagram (at most ``size`` bytes), or None if none came by ``deadline`` (s, perf_counter).

        Raises
        ------
        PlantError
            The rig's end of the socket pair is closed (its exit status and last words are quoted).
        """
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0 or not select.select([self.sock], [], [], remaining)[0]:
                return None
            try:
                data = self.sock.recv(size)
            except (BlockingIOError, ConnectionResetError):  # a reset is told once: what the rig sent comes next
                continue
            except OSError as exc:
                raise self._gone(exc) from None
            if not data:  # the rig sends no empty datagram: this is the end of file of its closed end
                raise self._gone(None)
            return data

    def read(self, timeout_s: float) -> Reading:
        """Read the encoders.

        Parameters
        ----------
        timeout_s : float
            How long to wait for the answer, s.

        Raises
        ------
        PlantTimeout
            No answer to this request within ``timeout_s`` (late answers to
            earlier requests are dropped).
        PlantError
            The rig stopped itself (its reason is quoted), is gone (its end of
            the socket pair is closed: its exit status and last words are
            quoted), or the plant is not open.
        """
        self.seq += 1
        self._send(P.read_request(self._token, self.seq))
        deadline = time.perf_counter() + timeout_s
        while True:
            data = self._receive(deadline, 2048)
            if data is None:
                raise PlantTimeout(f"no reading within {timeout_s * 1e3:.2f} ms (request {self.seq})")
            if data[:1] == P.FAULT:
                raise PlantError(f"the simulated rig stopped: {data[1:].decode('utf-8', 'replace')}")
            if data[:1] != P.MEASUREMENT:
                continue
            seq, t_ns, angles = P.parse_measurement(data)
            if seq == (self.seq & 0xFFFFFFFF):
                return Reading(t_ns, np.array(angles), seq)
            # a late answer to an earlier request: drop it

    def write(self, tau: np.ndarray) -> None:
        """Command the torques.

        Parameters
        ----------
        tau : numpy.ndarray, shape (2,)
            [tau1, tau2], N m (already checked by the supervisor).
        """
        self._send(P.write_request(self._token, self.seq, float(tau[0]), float(tau[1])))

    def enable(self) -> None:
        """Enable the drives (the first enable releases the pendulum and starts the rig's clock)."""
        self._send(P.request(P.ENABLE, self._token))

    def disable(self) -> None:
        """Send zero torque, then disable the drives; harmless on a closed plant or a dead rig."""
        if self.sock is None:
            return
        try:
            self.sock.send(P.write_request(self._token, self.seq, 0.0, 0.0))
            self.sock.send(P.request(P.DISABLE, self._token))
        except OSError:
            pass  # the rig is gone: nothing left to disable

    def stats(self, timeout_s: float = 0.5) -> dict:
        """The rig's statistics (for tests and summaries).

        Parameters
        ----------
        timeout_s : float
            How long to wait for the answer, s.

        Returns
        -------
        dict
            ``commands``, ``reads``, ``dropped_in``, ``dropped_out``,
            ``enabled``, ``last_tau``, ``tau`` (the torque held),
            ``max_abs_tau``, ``over_limit``, ``torques_after_disable``,
            ``malformed``, ``foreign``, ``fault`` (why the rig stopped itself,
            or None) and ``fault_at_ns`` (:func:`time.monotonic_ns`),
            ``status``, ``t`` (s), ``z`` (8,) and ``pid``.

        Raises
        ------
        PlantTimeout
            No answer within ``timeout_s``.
        PlantError
            The rig is gone, or the plant is not open.
        """
        self._send(P.request(P.STATS, self._token))
        deadline = time.perf_counter() + timeout_s
        while True:
            data = self._receive(deadline, 65536)
            if data is None:
                raise PlantTimeout("the simulated rig did not report its statistics")
            if data[:1] == P.JSON:
                return json.loads(data[1:])

    def inject_tilt(self, phi: float, theta: float) -> None:
        """Fault injection: set the pendulum's tilt.

        Parameters
        ----------
        phi : float
            The tilt phi, rad.
        theta : float
            The tilt theta, rad.
        """
        self._send(P.tilt_request(self._token, phi, theta))

    def kill(self) -> None:
        """Fault injection: kill the rig's process."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()

    def close(self) -> None:
        """Ask the rig to quit, close the loop's socket and the rig's stdin, reap its process (killed after 2 s)."""
        if self.sock is not None:
            try:
                self.sock.send(P.request(P.QUIT, self._token))
            except OSError:
                pass
            self.sock.close()
            self.sock = None
        if self.proc is not None:
            for stream in (self.proc.stdin,):
                try:
                    stream.close()  # its end tells the rig that the loop is gone, should the quit be lost
                except OSError:
                    pass
            try:
                self.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc.stdout.close()
            self.proc = None
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None


if __name__ == "__main__":  # pragma: no cover - the child process
    _main()
