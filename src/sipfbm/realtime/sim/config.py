"""The simulated rig's settings and its channel: :class:`RigConfig` and :func:`socket_pair`.

:class:`RigConfig` says what the rig simulates (start, parameters, encoders,
tick, knocks) and how it misbehaves (latency, packet loss), its watchdog and
its lifetime; it travels to the rig's process as JSON. The loop and the rig
talk over a :func:`socket_pair` that the loop makes before it starts the rig:
the rig's process inherits one end (``pass_fds``), the loop keeps the other.
Neither end has an address and nothing listens, so no other process can send
to the rig or read its answers (a UDP port on 127.0.0.1, as before, let any
local user's flood stop a run). Each message is one datagram of
:mod:`sipfbm.realtime.protocol`.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass, field

import numpy as np

#: The rig's first line of stdout: it serves from then on.
READY = "ready"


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
