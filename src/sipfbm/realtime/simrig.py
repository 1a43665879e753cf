"""A simulated rig in its own process, on UDP loopback: the software-in-the-loop plant.

The rig advances the nonlinear model in real time (compiled RK4 in ticks of
``tick_s``, on absolute deadlines, catching up if it falls behind), holds the
last torque it received, answers encoder reads with quantized angles, and can
lose packets and delay its answers. It is started by :class:`SimPlant` (or as
``python -m sipfbm.realtime.simrig CONFIG_JSON``) and prints its UDP port on
its first line of stdout.

The pendulum is held at its start state until the drives are first enabled
(as a rig is held by hand until its controller runs); from then on the physics
runs, and the rig's clock counts from that moment. It applies torque only while
enabled; "disable" zeroes the torque first. It keeps statistics (commands
received, the last torque applied, whether any torque beyond ``report_limit``
ever arrived) that tests query with ``S``.

Three pieces: :class:`RigPhysics` (the model, the torque held, the knocks, the
encoders; no sockets, no clock: it advances when told, so it is tested in
process), :class:`RigServer` (the socket, real time, packet loss and latency,
and one handler per datagram kind of :mod:`.protocol`, in a dispatch table),
and :class:`SimPlant` (the loop's side).
"""

from __future__ import annotations

import gc
import json
import math
import random
import select
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from . import protocol as P
from .plant import PlantError, PlantTimeout, Reading


@dataclass
class RigConfig:
    """Configuration of the simulated rig (JSON-serializable).

    Attributes
    ----------
    z0 : list of 8 floats
        Start state in the order of :mod:`sipfbm.state`, rad and rad/s; held
        until the drives are first enabled.
    params : dict
        The rig's :class:`~sipfbm.params.Parameters` as a dict (empty: Table 1).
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
        Knocks in :meth:`sipfbm.disturbances.Knock.to_dict` form, times in s
        on the rig's clock (from the first enable); all at one arm.
    report_limit : float
        Torques beyond this (N m) are counted in the statistics' ``over_limit``.
    max_runtime_s : float
        The rig process exits after this long, s, so that an orphan cannot linger.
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

    @classmethod
    def for_scenario(cls, scenario, *, duration_s: float, latency_s: float = 0.0, loss: float = 0.0,
                     seed: int = 0) -> "RigConfig":
        """The rig of a :class:`~sipfbm.scenario.Scenario`: its start, parameters, encoders and knocks.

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
        """
        p = scenario.params
        return cls(z0=np.asarray(scenario.z0, dtype=float).tolist(),
                   params={k: getattr(p, k) for k in p.__dataclass_fields__},
                   counts_per_rev=list(scenario.sensors.counts_per_rev or (4096.0,) * 4),
                   latency_s=latency_s, loss=loss, seed=seed, max_runtime_s=duration_s + 60.0,
                   knocks=[k.to_dict() for k in scenario.knocks])


class RigPhysics:
    """The simulated rig's physics, without sockets or clocks: it advances one tick per :meth:`step`.

    Holds the state (held at ``z0`` until the first :meth:`enable`), the torque
    last commanded while enabled (zero while disabled), the knocks' force for
    each tick (precomputed: tick ``i``, the time ``[i tick_s, (i + 1) tick_s)``,
    holds each knock's mean force over it by
    :func:`~sipfbm.disturbances.force_schedule`'s rule, so that it gets the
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
        from .. import _kernels as kernels
        from ..disturbances import Knock, edge_shares, knock_arm
        from ..dynamics import SIPFBM
        from ..params import Parameters

        params = Parameters.from_dict(config.params)
        model = SIPFBM(params)
        self._kernels = kernels
        self._p, self._branch = params.as_array(), model.branch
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
        kernels.dynamics_rows(self._z, self._tau, self._F_zero, self.arm, self._p, self._branch, self.tick_s, 1,
                              self._out, self._status, self._work)  # compile (or load) before the first request

    @property
    def z(self) -> np.ndarray:
        """The true state, shape (8,), in the order of :mod:`sipfbm.state` (a copy)."""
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
        """Zero the torque, then disable the drives."""
        self._tau[:] = 0.0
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

        A failure of the model (e.g. the five-bar out of its workspace) freezes
        the state and is reported in :attr:`status`.
        """
        if not self.started:
            return
        if self.status == "ok":
            self._kernels.dynamics_rows(self._z, self._tau, self.force(self.tick), self.arm, self._p, self._branch,
                                        self.tick_s, 1, self._out, self._status, self._work)
            if self._status[0]:
                self.status = f"plant stopped: kernel status {int(self._status[0])}"
            else:
                self._z[:] = self._out
        self.tick += 1

    def angles(self) -> tuple[float, float, float, float]:
        """What the encoders read: q1, phi, theta, q2, rad, quantized to the counts per revolution."""
        a = self._z[0, :4]
        if self._steps is not None:
            a = self._steps * np.round(a / self._steps)
        return tuple(float(v) for v in a)


class RigServer:
    """The simulated rig's network side: real time, the socket, packet loss, latency, statistics.

    Each datagram is handled by the entry of its kind in :attr:`handlers` (see
    :mod:`.protocol`); a handler returns False to end the rig. Checks that
    apply to every datagram (the loss today; a run token, a rig-side watchdog
    later) sit in :meth:`receive`, before the dispatch.

    Parameters
    ----------
    config : RigConfig
        Latency, loss, seed, ``report_limit`` and ``max_runtime_s`` are used here.
    physics : RigPhysics
        The rig it serves.
    """

    #: Requests that the simulated network can lose.
    LOSSY = frozenset((P.READ, P.WRITE))

    def __init__(self, config: RigConfig, physics: RigPhysics) -> None:
        self.config, self.physics = config, physics
        self.rng = random.Random(config.seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.stats = {"commands": 0, "reads": 0, "dropped_in": 0, "dropped_out": 0, "last_tau": [0.0, 0.0],
                      "max_abs_tau": 0.0, "over_limit": 0, "torques_after_disable": 0}
        self.pending: list[tuple[int, bytes, tuple]] = []  # delayed answers: (due, ns; payload; address)
        self.tick_ns = int(round(physics.tick_s * 1e9))
        self.t0 = time.perf_counter_ns()  # the rig's clock origin; reset at the first enable
        self.next_tick = self.t0 + self.tick_ns
        self.end_ns = self.t0 + int(config.max_runtime_s * 1e9)
        self.handlers: dict[bytes, Callable[[bytes, tuple], bool]] = {
            P.READ: self.on_read, P.WRITE: self.on_write, P.ENABLE: self.on_enable, P.DISABLE: self.on_disable,
            P.TILT: self.on_tilt, P.STATS: self.on_stats, P.QUIT: self.on_quit}

    @property
    def port(self) -> int:
        """The UDP port the rig listens on (127.0.0.1)."""
        return self.sock.getsockname()[1]

    def serve(self) -> None:
        """Run until a quit request or ``max_runtime_s``: advance the physics in real time, answer requests."""
        physics = self.physics
        while True:
            now = time.perf_counter_ns()
            if now > self.end_ns:
                return
            if not physics.started:
                self.next_tick = now + self.tick_ns
            while now >= self.next_tick:  # advance to the present in whole ticks, torque held
                physics.step()
                self.next_tick += self.tick_ns
            if self.pending:
                self._send_due(now)
            wait = (min([self.next_tick] + [d for d, _, _ in self.pending]) - time.perf_counter_ns()) / 1e9
            ready, _, _ = select.select([self.sock], [], [], max(0.0, wait))
            if ready and not self.receive():
                return

    def _send_due(self, now: int) -> None:
        keep = []
        for due, payload, addr in self.pending:
            if due <= now:
                self.sock.sendto(payload, addr)
            else:
                keep.append((due, payload, addr))
        self.pending = keep

    def receive(self) -> bool:
        """Handle every datagram waiting on the socket; False if one asked the rig to quit."""
        while True:
            try:
                data, addr = self.sock.recvfrom(256)
            except OSError:  # BlockingIOError: nothing left
                return True
            kind = data[:1]
            if kind in self.LOSSY and self.config.loss and self.rng.random() < self.config.loss:
                self.stats["dropped_in"] += 1
                continue
            handler = self.handlers.get(kind)
            if handler is not None and not handler(data, addr):
                return False

    def reply(self, payload: bytes, addr: tuple, *, delay: bool = False) -> None:
        """Send ``payload`` to ``addr``, after the configured latency if ``delay``.

        Parameters
        ----------
        payload : bytes
            The datagram.
        addr : tuple
            (host, port) of the requester.
        delay : bool
            Hold the answer for ``latency_s`` (encoder answers).
        """
        if delay and self.config.latency_s:
            self.pending.append((time.perf_counter_ns() + int(self.config.latency_s * 1e9), payload, addr))
        else:
            self.sock.sendto(payload, addr)

    def on_read(self, data: bytes, addr: tuple) -> bool:
        """``R``: answer with the quantized angles (the answer may be lost, or delayed).

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        self.stats["reads"] += 1
        if self.config.loss and self.rng.random() < self.config.loss:
            self.stats["dropped_out"] += 1
            return True
        self.reply(P.measurement(P.parse_seq(data), time.perf_counter_ns() - self.t0, self.physics.angles()), addr,
                   delay=True)
        return True

    def on_write(self, data: bytes, addr: tuple) -> bool:
        """``W``: hold the torques if enabled (a nonzero torque while disabled is counted).

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        _, t1, t2 = P.parse_write(data)
        stats = self.stats
        stats["commands"] += 1
        if not self.physics.command(t1, t2):
            if t1 or t2:
                stats["torques_after_disable"] += 1
            return True
        stats["last_tau"] = [t1, t2]
        m = max(abs(t1), abs(t2))
        stats["max_abs_tau"] = max(stats["max_abs_tau"], m)
        if m > self.config.report_limit:
            stats["over_limit"] += 1
        return True

    def on_enable(self, data: bytes, addr: tuple) -> bool:
        """``E``: enable the drives; the first enable starts the physics and the rig's clock.

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        if self.physics.enable():
            self.t0 = time.perf_counter_ns()
            self.next_tick = self.t0 + self.tick_ns
        return True

    def on_disable(self, data: bytes, addr: tuple) -> bool:
        """``D``: zero the torques and disable the drives.

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        self.physics.disable()
        self.stats["last_tau"] = [0.0, 0.0]
        return True

    def on_tilt(self, data: bytes, addr: tuple) -> bool:
        """``T``: fault injection, set the tilt.

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        self.physics.set_tilt(*P.parse_tilt(data))
        return True

    def on_stats(self, data: bytes, addr: tuple) -> bool:
        """``S``: answer the statistics as ``J`` + JSON.

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        physics = self.physics
        reply = dict(self.stats, enabled=physics.enabled, status=physics.status, t=physics.t, z=physics.z.tolist())
        self.reply(P.JSON + json.dumps(reply).encode(), addr)
        return True

    def on_quit(self, data: bytes, addr: tuple) -> bool:
        """``Q``: end the rig.

        Parameters
        ----------
        data : bytes
            The request.
        addr : tuple
            Its sender.
        """
        return False


def serve(config: RigConfig) -> None:
    """The rig process: build the physics, print the port on stdout, serve until told to quit.

    Parameters
    ----------
    config : RigConfig
        The rig.
    """
    physics = RigPhysics(config)
    gc.collect()
    gc.disable()
    P.measurement(0, 0, (0.0, 0.0, 0.0, 0.0))  # warm the answer path before the first request
    server = RigServer(config, physics)
    print(server.port, flush=True)
    server.serve()


class SimPlant:
    """The :class:`~sipfbm.realtime.plant.Plant` of a simulated rig in a child process.

    Parameters
    ----------
    config : RigConfig, optional
        What the rig simulates and how it misbehaves (latency, packet loss);
        default :class:`RigConfig`'s.
    """

    def __init__(self, config: RigConfig | None = None) -> None:
        self.config = config or RigConfig()
        self.proc: subprocess.Popen | None = None
        self.sock: socket.socket | None = None
        self.seq = 0

    def open(self) -> None:
        """Start the rig's process and connect to its port (drives disabled).

        Raises
        ------
        PlantError
            If the rig did not start (its last line of stderr is quoted).
        """
        self.proc = subprocess.Popen([sys.executable, "-m", "sipfbm.realtime.simrig", json.dumps(asdict(self.config))],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.strip().isdigit():
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            raise PlantError(f"the simulated rig did not start: {err.strip().splitlines()[-1:] or line!r}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", int(line)))

    def _send(self, payload: bytes) -> None:
        if self.sock is None:
            raise PlantError("the simulated rig is not open: call open() first")
        try:
            self.sock.send(payload)
        except OSError as exc:
            raise PlantError(f"the simulated rig is not answering: {exc}") from None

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
            The rig is gone (its port refuses), or the plant is not open.
        """
        self.seq += 1
        self._send(P.read_request(self.seq))
        deadline = time.perf_counter() + timeout_s
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                raise PlantTimeout(f"no reading within {timeout_s * 1e3:.2f} ms (request {self.seq})")
            self.sock.settimeout(remaining)
            try:
                data = self.sock.recv(256)
            except socket.timeout:
                raise PlantTimeout(f"no reading within {timeout_s * 1e3:.2f} ms (request {self.seq})") from None
            except OSError as exc:  # ECONNREFUSED: the rig's port is closed
                raise PlantError(f"the simulated rig is not answering: {exc}") from None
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
        self._send(P.write_request(self.seq, float(tau[0]), float(tau[1])))

    def enable(self) -> None:
        """Enable the drives (the first enable releases the pendulum and starts the rig's clock)."""
        self._send(P.ENABLE)

    def disable(self) -> None:
        """Send zero torque, then disable the drives; harmless on a closed plant or a dead rig."""
        if self.sock is None:
            return
        try:
            self.sock.send(P.write_request(self.seq, 0.0, 0.0))
            self.sock.send(P.DISABLE)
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
            ``enabled``, ``last_tau``, ``max_abs_tau``, ``over_limit``,
            ``torques_after_disable``, ``status``, ``t`` (s) and ``z`` (8,).
        """
        self._send(P.STATS)
        deadline = time.perf_counter() + timeout_s
        while time.perf_counter() < deadline:
            self.sock.settimeout(max(1e-3, deadline - time.perf_counter()))
            try:
                data = self.sock.recv(65536)
            except (socket.timeout, OSError):
                break
            if data[:1] == P.JSON:
                return json.loads(data[1:])
        raise PlantTimeout("the simulated rig did not report its statistics")

    def inject_tilt(self, phi: float, theta: float) -> None:
        """Fault injection: set the pendulum's tilt.

        Parameters
        ----------
        phi : float
            The tilt phi, rad.
        theta : float
            The tilt theta, rad.
        """
        self._send(P.tilt_request(phi, theta))

    def kill(self) -> None:
        """Fault injection: kill the rig's process."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()

    def close(self) -> None:
        """Ask the rig to quit, close the socket, and reap its process (killed after 2 s)."""
        if self.sock is not None:
            try:
                self.sock.send(P.QUIT)
            except OSError:
                pass
            self.sock.close()
            self.sock = None
        if self.proc is not None:
            try:
                self.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            for stream in (self.proc.stdout, self.proc.stderr):
                if stream:
                    stream.close()
            self.proc = None


if __name__ == "__main__":  # pragma: no cover - the child process
    serve(RigConfig(**json.loads(sys.argv[1])))
