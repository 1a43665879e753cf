"""Write ``kernel_reference.npz``: states, torques, forces and the kernels' outputs at commit 11d1013.

Run once, before the leaner kernel replaced the array-based one (issue 10, item 1), from the
commit named in the file (``commit``); that code was cross-checked against MuJoCo and a Kane
derivation (tests/validation/). Re-running it on later code would only copy that code's outputs:
``tests/test_kernel_reference.py`` checks later code against the stored file, not against this script.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm.engine import kernels as _kernels, simloop as _simloop
from sipfbm.control import LQRController

HERE = Path(__file__).resolve().parent


def _states(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = np.tile(sipfbm.PAPER_EQUILIBRIUM, (n, 1))
    z[:, [0, 3]] += rng.uniform(-0.6, 0.6, (n, 2))
    z[:, 1:3] += rng.uniform(-0.8, 0.8, (n, 2))
    z[:, 4:] += rng.normal(0, 3.0, (n, 4))
    tau = rng.normal(0, 2.0, (n, 2))
    force = rng.normal(0, 5.0, (n, 3)) * (rng.uniform(size=(n, 1)) < 0.5)
    # Statuses too: a NaN, an inf torque, an unreachable and a singular state, an overflow.
    z[3, 2] = np.nan
    tau[5, 1] = np.inf
    z[7, 0], z[7, 3] = math.pi, 0.0
    z[9, 4:] = 1e200
    return z, tau, force


def main() -> None:
    rng = np.random.default_rng(20261215)
    model = sipfbm.SIPFBM()
    p = model.parameter_array
    z, tau, force = _states(400, rng)
    n = len(z)
    arm = model.params.lcp
    out = {"z": z, "tau": tau, "force": force, "arm": np.float64(arm)}
    for branch in (1, -1):
        for nsub, h in ((0, 0.0), (1, 1e-3), (3, 5e-4)):
            for pushed in (False, True):
                f = force if pushed else np.zeros((n, 3))
                res = np.full((n, 8), np.nan)
                st = np.full(n, -1, dtype=np.int64)
                _kernels.dynamics_rows(z, tau, f, arm, p, branch, h, nsub, res, st, _kernels.new_work())
                key = f"rows_b{branch}_n{nsub}_{'push' if pushed else 'free'}"
                out[key], out[key + "_status"] = res, st
        rr, e, c, base = np.empty((n, 12)), np.empty(n), np.empty(n), np.empty((n, 2))
        st = np.empty(n, dtype=np.int64)
        _kernels.observables_batch(z, p, branch, rr, e, c, base, st)
        out.update({f"obs_b{branch}_rr": rr, f"obs_b{branch}_energy": e, f"obs_b{branch}_closure": c,
                    f"obs_b{branch}_base": base, f"obs_b{branch}_status": st})
    # A sampled LQR run with a knock (run_linear: the loop of simulate(..., dt=1e-3)).
    ctrl = LQRController(sipfbm.PAPER_K)
    z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
    steps = 500
    fk = np.zeros((steps, 3))
    fk[100:120, 0] = 0.5
    Z, TAU, Y = np.empty((steps + 1, 8)), np.empty((steps, 2)), np.empty((steps, 8))
    done, code = _simloop.run_linear(z0, p, 1, 1e-3, 2, ctrl.K, ctrl.z_eq, ctrl.tau_limit, False, np.zeros(4),
                                     np.zeros((steps, 4)), False, 0.0, fk, arm, 1.0, 0.05, Z, TAU, Y)
    out.update({"loop_z0": z0, "loop_force": fk, "loop_Z": Z, "loop_TAU": TAU, "loop_done": np.int64(done),
                "loop_code": np.int64(code)})
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=HERE, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "../../src/sipfbm"], cwd=HERE,
                           capture_output=True, text=True).stdout.strip()
    out["commit"] = np.array(commit + (" (src dirty)" if dirty else ""))
    np.savez_compressed(HERE / "kernel_reference.npz", **out)
    print("wrote", HERE / "kernel_reference.npz", "at", out["commit"])


if __name__ == "__main__":
    main()
