"""A loop process for the tests that kill or signal it (test_hostile.py): run_loop on a simulated rig.

Usage: ``python loop_child.py DURATION_S ORPHAN_GRACE_S [MONITOR_FD]``. It prints JSON lines on stdout:
``{"enabled": {"pid", "rig_pid", "token"}}`` when the loop enables the drives; ``{"balancing": STATS}``
(the rig's statistics, asked by the loop itself) after its 300th command; then, if it lives to the end,
``{"result": SUMMARY, "rig_at_close": STATS}`` (the rig's statistics just before the loop closed it).
With ``MONITOR_FD`` (an ``AF_UNIX`` socket inherited from the test), it also sends the test a copy of the
loop's end of the socket pair (``SCM_RIGHTS``) when it enables the drives: with it and the token, the test
can ask the rig for its statistics once the loop is dead (while the loop lives, the two would share its
answers). No other process can reach the rig.
"""

import json
import math
import os
import socket
import sys

import sipfbm
from sipfbm.core.outputs import dumps
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.sim import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor

Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
#: Commands after which the loop reports the rig's statistics (balancing by then).
BALANCING_AFTER = 300


class Announcing(SimPlant):
    """A SimPlant that says where its rig is when enabled, and keeps the rig's last statistics."""

    at_close: dict = {}
    monitor_fd: int | None = None
    writes = 0

    def enable(self):
        super().enable()
        if self.monitor_fd is not None:
            with socket.socket(fileno=os.dup(self.monitor_fd)) as monitor:
                socket.send_fds(monitor, [b"loop end"], [self.sock.fileno()])
        print(json.dumps({"enabled": {"pid": os.getpid(), "rig_pid": self.proc.pid, "token": self.token.hex()}}),
              flush=True)

    def write(self, tau):
        super().write(tau)
        self.writes += 1
        if self.writes == BALANCING_AFTER:
            try:
                stats = self.stats()
            except sipfbm.SipfbmError as exc:
                stats = {"error": str(exc)}
            print(json.dumps({"balancing": stats}), flush=True)

    def close(self):
        if self.sock is not None:
            try:
                self.at_close = self.stats()
            except sipfbm.SipfbmError as exc:
                self.at_close = {"error": str(exc)}
        super().close()


def main():
    duration, grace = float(sys.argv[1]), float(sys.argv[2])
    plant = Announcing(RigConfig(z0=Z0, watchdog_s=0.2, orphan_grace_s=grace))
    plant.monitor_fd = int(sys.argv[3]) if len(sys.argv) > 3 else None
    supervisor = Supervisor(Limits(read_timeout=0.2, max_late_periods=200), params=sipfbm.Parameters())
    result = run_loop(plant, sipfbm.LQRController(sipfbm.PAPER_K), supervisor, duration_s=duration)
    print(json.dumps({"result": json.loads(dumps(result.summary())), "rig_at_close": plant.at_close}),
          flush=True)


if __name__ == "__main__":
    main()
