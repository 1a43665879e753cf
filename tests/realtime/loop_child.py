"""A loop process for the tests that kill or signal it (test_hostile.py): run_loop on a simulated rig.

Usage: ``python loop_child.py DURATION_S ORPHAN_GRACE_S``. It prints JSON lines on stdout:
``{"enabled": {"pid", "rig_pid", "port", "token"}}`` when the loop enables the drives (the token
lets the test, its parent, ask the rig for its statistics), then, if it lives to the end,
``{"result": SUMMARY, "rig_at_close": STATS}`` (the rig's statistics just before the loop closed it).
"""

import json
import math
import os
import sys

import sipfbm
from sipfbm.outputs import dumps
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.simrig import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor

Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]


class Announcing(SimPlant):
    """A SimPlant that says where its rig is when enabled, and keeps the rig's last statistics."""

    at_close: dict = {}

    def enable(self):
        super().enable()
        print(json.dumps({"enabled": {"pid": os.getpid(), "rig_pid": self.proc.pid, "port": self.port,
                                      "token": self.token.hex()}}), flush=True)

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
    supervisor = Supervisor(Limits(read_timeout=0.2, max_late_periods=200), params=sipfbm.Parameters())
    result = run_loop(plant, sipfbm.LQRController(sipfbm.PAPER_K), supervisor, duration_s=duration)
    print(json.dumps({"result": json.loads(dumps(result.summary())), "rig_at_close": plant.at_close}),
          flush=True)


if __name__ == "__main__":
    main()
