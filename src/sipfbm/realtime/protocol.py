"""The UDP protocol between the loop runner and the simulated rig (loopback only).

Requests (runner -> rig), one datagram each:

=======  ==========================  =========================================
kind     payload                     meaning
=======  ==========================  =========================================
``R``    seq (u32)                   read the encoders; the rig answers ``M``
``W``    seq (u32), tau1, tau2 (f64) set the motor torques, N m
``E``    -                           enable the drives
``D``    -                           zero the torques and disable the drives
``S``    -                           ask for the rig's statistics (JSON answer)
``T``    phi, theta (f64)            fault injection: set the tilt, rad
``Q``    -                           quit
=======  ==========================  =========================================

Answers (rig -> runner): ``M`` seq (u32), t_ns (u64), q1, phi, theta, q2 (f64,
rad, quantized); ``J`` followed by UTF-8 JSON (statistics).
"""

from __future__ import annotations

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

_SEQ = struct.Struct("<I")
_WRITE = struct.Struct("<Idd")
_TILT = struct.Struct("<dd")
_MEAS = struct.Struct("<IQdddd")


def read_request(seq: int) -> bytes:
    """An ``R`` datagram: read the encoders.

    Parameters
    ----------
    seq : int
        Sequence number of the request (taken modulo 2**32); the answer carries it.
    """
    return READ + _SEQ.pack(seq & 0xFFFFFFFF)


def write_request(seq: int, tau1: float, tau2: float) -> bytes:
    """A ``W`` datagram: set the motor torques.

    Parameters
    ----------
    seq : int
        Sequence number of the reading the command answers (modulo 2**32).
    tau1 : float
        Torque on the joint of q1, N m.
    tau2 : float
        Torque on the joint of q2, N m.
    """
    return WRITE + _WRITE.pack(seq & 0xFFFFFFFF, tau1, tau2)


def tilt_request(phi: float, theta: float) -> bytes:
    """A ``T`` datagram: fault injection, set the pendulum's tilt.

    Parameters
    ----------
    phi : float
        The tilt phi, rad.
    theta : float
        The tilt theta, rad.
    """
    return TILT + _TILT.pack(phi, theta)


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
    """
    seq, t_ns, a, b, c, d = _MEAS.unpack(data[1:])
    return seq, t_ns, (a, b, c, d)


def parse_write(data: bytes) -> tuple[int, float, float]:
    """(seq, tau1, tau2) of a ``W`` datagram (torques in N m).

    Parameters
    ----------
    data : bytes
        The datagram, kind byte included.
    """
    return _WRITE.unpack(data[1:])


def parse_tilt(data: bytes) -> tuple[float, float]:
    """(phi, theta) of a ``T`` datagram, rad.

    Parameters
    ----------
    data : bytes
        The datagram, kind byte included.
    """
    return _TILT.unpack(data[1:])


def parse_seq(data: bytes) -> int:
    """The sequence number of an ``R`` (or ``W``) datagram.

    Parameters
    ----------
    data : bytes
        The datagram, kind byte included.
    """
    return _SEQ.unpack(data[1:5])[0]
