"""The loop's side of the simulated rig: :class:`SimPlant`, a plant whose rig runs in a child process.

:meth:`SimPlant.open` makes a :func:`~sipfbm.realtime.sim.config.socket_pair`,
starts the rig's process (``python -m sipfbm.realtime.sim.server``) in its own
session with one end of the pair, and keeps the other; it speaks
:mod:`sipfbm.realtime.protocol` over it.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import asdict

import numpy as np

from sipfbm.realtime import protocol as P
from sipfbm.realtime.plant import PlantError, PlantTimeout, Reading
from sipfbm.realtime.sim.config import READY, RigConfig, socket_pair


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
                self.proc = subprocess.Popen([sys.executable, "-m", "sipfbm.realtime.sim.server"],
                                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                                             text=True, start_new_session=True, pass_fds=(rig_end.fileno(),))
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
