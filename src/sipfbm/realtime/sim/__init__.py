"""A simulated rig in its own process, over a socket pair: the software-in-the-loop plant.

Four modules: :mod:`.config` (:class:`RigConfig`, the rig as JSON-serializable
data, and :func:`socket_pair`, the channel between the loop and the rig),
:mod:`.physics` (:class:`RigPhysics`: the model, the torque held, the knocks,
the encoders; no sockets, no clock: it advances when told, so it is tested in
process), :mod:`.server` (:class:`RigServer`: the rig's end of the socket
pair, real time, packet loss and latency, the checks of every datagram, the
rig's own safety, one handler per datagram kind; :func:`serve`, the rig's
process, started as ``python -m sipfbm.realtime.sim.server``) and
:mod:`.client` (:class:`SimPlant`, the loop's side, which starts that
process).

The names of :mod:`.server` (:class:`RigServer`, :func:`serve`,
:data:`LOOP_END_CLOSED`) are imported when first asked for: the rig's process
runs that module as ``__main__``, and a copy imported beforehand by this
package would be a second one.
"""

from sipfbm.realtime.sim.client import SimPlant
from sipfbm.realtime.sim.config import READY, RigConfig, socket_pair
from sipfbm.realtime.sim.physics import RigPhysics

__all__ = ["LOOP_END_CLOSED", "READY", "RigConfig", "RigPhysics", "RigServer", "SimPlant", "serve", "socket_pair"]

_SERVER_NAMES = frozenset(("LOOP_END_CLOSED", "RigServer", "serve"))


def __getattr__(name: str):
    """The names of :mod:`sipfbm.realtime.sim.server`, imported at their first use.

    Parameters
    ----------
    name : str
        ``"RigServer"``, ``"serve"`` or ``"LOOP_END_CLOSED"``.

    Raises
    ------
    AttributeError
        Any other name.
    """
    if name in _SERVER_NAMES:
        from sipfbm.realtime.sim import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names, the lazily imported ones included."""
    return sorted(set(globals()) | _SERVER_NAMES)
