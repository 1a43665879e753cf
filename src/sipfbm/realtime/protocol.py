"""The datagrams between the loop runner and the simulated rig, over a socket pair only the two hold.

The channel is :func:`~sipfbm.realtime.sim.config.socket_pair`: two connected,
unnamed ``AF_UNIX`` ``SOCK_SEQPACKET`` sockets, one end inherited by the rig's
process; no port, nothing listening, nothing another process can send to.
Every request also carries the run's token, a random string of :data:`TOKEN_BYTES`
bytes that the loop draws when it starts the rig (``secrets.token_bytes``) and
hands to it on its standard input, so that no other process can read it from
the rig's command line. The rig drops, and counts, whatever is not a request of
this table of exactly its length (``malformed``), or does not carry the token
(``foreign``); see :func:`parse_request`.

Requests (runner -> rig), one datagram each: the kind byte, the token, the payload:

=======  ===========================  =========================================
kind     payload                      meaning
=======  ===========================  =========================================
``R``    seq (u32)                    read the encoders; the rig answers ``M`` (or ``F``)
``W``    seq (u32), tau1, tau2 (f64)  set the motor torques, N m (finite)
``E``    -                            enable the drives
``D``    -                            zero the torques and disable the drives
``S``    -                            ask for the rig's statistics (JSON answer)
``T``    phi, theta (f64)             fault injection: set the tilt, rad (any float)
``Q``    -                            quit
=======  ===========================  =========================================

Answers (rig -> runner), without the token (only the rig holds the other end of
the runner's socket): ``M`` seq (u32), t_ns (u64), q1, phi, theta, q2 (f64,
rad, quantized); ``J`` followed by UTF-8 JSON (statistics); ``F`` followed by
a UTF-8 reason: the rig has stopped itself (its model failed, its watchdog
fired) and will not move again.
"""

from __future__ import annotations

import hmac
import math
import struct

READ = b"R"
WRITE = b"W"
ENABLE = b"E"
DISABLE = b"D"
STATS = b"S"
TILT = b"T"
QUIT = b"Q"
MEASUREMENT = b"M"
JSON = b"J"
FAULT = b"F"

#: Length of the run's token, bytes.
TOKEN_BYTES = 16

_SEQ = struct.Struct("<I")
_WRITE = struct.Struct("<Idd")
_TILT = struct.Struct("<dd")
_MEAS = struct.Struct("<IQdddd")
_NONE = struct.Struct("")
#: The payload of each request kind.
_PAYLOADS = {READ: _SEQ, WRITE: _WRITE, ENABLE: _NONE, DISABLE: _NONE, STATS: _NONE, TILT: _TILT, QUIT: _NONE}
#: Request kinds, in the order of the table above.
REQUESTS = tuple(_PAYLOADS)


class DatagramError(ValueError):
    """A datagram that is not a request of the protocol (unknown kind, wrong length, a non-finite torque)."""


class ForeignDatagram(DatagramError):
    """A well-formed request without the run's token: from a process other than the loop that started the rig."""


def request(kind: bytes, token: bytes, *fields) -> bytes:
    """A request datagram: ``kind``, the token, the packed ``fields``.

    Parameters
    ----------
    kind : bytes
        One of :data:`REQUESTS`.
    token : bytes
        The run's token, :data:`TOKEN_BYTES` bytes.
    *fields : int or float
        The payload of ``kind`` (see the module's table).
    """
    return kind + token + _PAYLOADS[kind].pack(*fields)


def read_request(token: bytes, seq: int) -> bytes:
    """An ``R`` datagram: read the encoders.

    Parameters
    ----------
    token : bytes
        The run's token.
    seq : int
        Sequence number of the request (taken modulo 2**32); the answer carries it.
    """
    return request(READ, token, seq & 0xFFFFFFFF)


def write_request(token: bytes, seq: int, tau1: float, tau2: float) -> bytes:
    """A ``W`` datagram: set the motor torques.

    Parameters
    ----------
    token : bytes
        The run's token.
    seq : int
        Sequence number of the reading the command answers (modulo 2**32).
    tau1 : float
        Torque on the joint of q1, N m.
    tau2 : float
        Torque on the joint of q2, N m.
    """
    return request(WRITE, token, seq & 0xFFFFFFFF, tau1, tau2)


def tilt_request(token: bytes, phi: float, theta: float) -> bytes:
    """A ``T`` datagram: fault injection, set the pendulum's tilt.

    Parameters
    ----------
    token : bytes
        The run's token.
    phi : float
        The tilt phi, rad.
    theta : float
        The tilt theta, rad.
    """
    return request(TILT, token, phi, theta)


def parse_request(data: bytes, token: bytes) -> tuple[bytes, tuple]:
    """The kind and the payload's fields of a request, checked: the rig's only way to read a datagram.

    Parameters
    ----------
    data : bytes
        The datagram as received.
    token : bytes
        The run's token.

    Returns
    -------
    tuple
        ``(kind, fields)``: e.g. ``(b"W", (seq, tau1, tau2))``, ``(b"E", ())``.

    Raises
    ------
    DatagramError
        An unknown kind, a length other than the kind's, or a ``W`` with a
        non-finite torque.
    ForeignDatagram
        A well-formed request whose token is not ``token``.
    """
    kind = data[:1]
    layout = _PAYLOADS.get(kind)
    if layout is None:
        raise DatagramError(f"unknown kind {kind!r}")
    if len(data) != 1 + TOKEN_BYTES + layout.size:
        raise DatagramError(f"a {kind.decode()} datagram of {len(data)} bytes, not {1 + TOKEN_BYTES + layout.size}")
    if not hmac.compare_digest(data[1:1 + TOKEN_BYTES], token):
        raise ForeignDatagram(f"a {kind.decode()} datagram without the run's token")
    fields = layout.unpack(data[1 + TOKEN_BYTES:])
    if kind == WRITE and not (math.isfinite(fields[1]) and math.isfinite(fields[2])):
        raise DatagramError("a W datagram with a non-finite torque")
    return kind, fields


def measurement(seq: int, t_ns: int, angles) -> bytes:
    """An ``M`` datagram: the rig's answer to a read.

    Parameters
    ----------
    seq : int
        Sequence number of the request answered (modulo 2**32).
    t_ns : int
        When the angles were read, ns on the rig's clock (non-negative).
    angles : sequence of 4 floats
        q1, phi, theta, q2, rad.
    """
    return MEASUREMENT + _MEAS.pack(seq & 0xFFFFFFFF, t_ns, *angles)


def parse_measurement(data: bytes) -> tuple[int, int, tuple[float, float, float, float]]:
    """(seq, t_ns, (q1, phi, theta, q2)) of an ``M`` datagram (angles in rad, time in ns).

    Parameters
    ----------
    data : bytes
        The datagram, kind byte included.

    Raises
    ------
    DatagramError
        Not an ``M`` datagram of its length.
    """
    if data[:1] != MEASUREMENT or len(data) != 1 + _MEAS.size:
        raise DatagramError(f"not a measurement: {data[:16]!r} ({len(data)} bytes)")
    seq, t_ns, a, b, c, d = _MEAS.unpack(data[1:])
    return seq, t_ns, (a, b, c, d)


def fault(reason: str) -> bytes:
    """An ``F`` datagram: the rig has stopped itself, and why.

    Parameters
    ----------
    reason : str
        One line, e.g. ``"watchdog: no command for 5.2 ms; torque zeroed, drives disabled"``.
    """
    return FAULT + reason.encode("utf-8", "replace")[:1000]
