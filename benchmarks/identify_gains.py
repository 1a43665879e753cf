"""The docs/gains.md hypothesis end to end (issue 16, item 5): identify the rig, then design its gains.

docs/gains.md finds the paper's printed K consistent with five-bar inertia sums h1 = 0.00634,
h2 = 0.00702 kg m^2 (Table 1: 0.00510, 0.00562), most likely the motors' rotors. This script:

1. fits a rig to the printed gains: rotor inertias at q1, q2 (a rotor at q1 enters the equations
   exactly as I1 does, tests/identification, so they are folded into I1, I4) and the pendulum's mp,
   lcp, Ipx (Table 1 plus rotors alone does not reproduce K: its gains are 24 % off);
2. logs excited balancing runs of it at 1 kHz (zero-order hold, one-sample delay) with the
   paper-experiment encoders (4096 counts/rev) and, for comparison, with exact angles;
3. identifies it (prior: Table 1 with the pendulum's mass weighed) and writes the parameter file;
4. runs ``sipfbm gains --params rig.toml --json`` and compares K with the printed one.

Prints a table. Run: ``.venv/bin/python benchmarks/identify_gains.py [--seconds 40]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm import identification as idn
from sipfbm.scenario.excitation import ExcitationSpec, Excited
from sipfbm.model.linearization import paper_closed_form

H1_FIT, H2_FIT = 0.00634, 0.00702  # docs/gains.md
MODEL_GAINS = [(0, 2), (0, 4), (0, 6), (1, 1), (1, 5), (1, 7)]


def h_sums(p: sipfbm.Parameters) -> tuple[float, float]:
    """h1 (phi / q2 channel) and h2 (theta / q1 channel) of the paper's closed form, kg m^2."""
    L = p.L
    h1 = p.I2 + p.I4 + p.Ipz + L ** 2 * (p.m3 + p.mp) + p.lc2 ** 2 * p.m2 + p.lc4 ** 2 * p.m4
    h2 = p.I1 + p.I3 + L ** 2 * (p.m2 + p.mp) + p.lc1 ** 2 * p.m1 + p.lc3 ** 2 * p.m3
    return h1, h2


def hypothesis_rig() -> sipfbm.Parameters:
    """A rig whose LQR (the paper's Q, G) reproduces the printed K: fitted here.

    Unknowns: extra inertia at q1 and q2 (rotors, folded into I1, I4, which is exact), mp, lcp, Ipx;
    fitted by least squares to the six model-dependent printed gains (k11, k24 hold for any model).
    docs/gains.md finds a one-parameter family of such rigs; this is the one the solver lands on
    from Table 1 plus 25 % five-bar inertia.
    """
    from scipy.optimize import least_squares

    p0 = sipfbm.Parameters()
    paper = np.asarray(sipfbm.PAPER_K)

    def rig(x):
        return p0.replace(I1=p0.I1 + x[0], I4=p0.I4 + x[1], mp=x[2], lcp=x[3], Ipx=x[4])

    def res(x):
        K = sipfbm.lqr(*paper_closed_form(rig(x))).K
        return np.array([K[i, j] / paper[i, j] - 1 for i, j in MODEL_GAINS])

    h1, h2 = h_sums(p0)
    sol = least_squares(res, [H2_FIT - h2, H1_FIT - h1, p0.mp, p0.lcp, p0.Ipx],
                        x_scale=[1e-3, 1e-3, 0.1, 0.1, 1e-3],
                        bounds=([0, 0, 0.01, 0.01, 1e-6], [0.01, 0.01, 1.0, 0.3, 0.01]))
    print(f"fitted rig: rotor-like extra inertia at q1 {sol.x[0]:.6f}, at q2 {sol.x[1]:.6f} kg m^2; "
          f"mp {sol.x[2]:.5f} kg, lcp {sol.x[3]:.5f} m, Ipx {sol.x[4]:.6f} kg m^2; "
          f"largest gain mismatch {100 * np.abs(sol.fun).max():.4f} %")
    return rig(sol.x)


def log_of(rig: sipfbm.Parameters, seconds: float, seed: int, measured: bool) -> idn.Log:
    """One excited 1 kHz run of ``rig`` balanced by its own LQR; the encoders' angles if ``measured``."""
    model = sipfbm.SIPFBM(rig)
    ctrl = Excited(sipfbm.LQRController(sipfbm.lqr(*model.linearize()).K),
                   ExcitationSpec(amplitude=0.15, band=(0.2, 6.0), period=10.0, seed=seed,
                                  phases="random" if seed else "schroeder"))
    from sipfbm.scenario import spec as scenario

    sensors = scenario.load("paper-experiment").sensors if measured else None
    traj = sipfbm.simulate(model, ctrl, sipfbm.PAPER_EQUILIBRIUM.copy(), seconds, 1e-3, sensors=sensors, delay=1)
    assert traj.status == "completed", traj.message
    angles = traj.y if measured else traj.z
    return idn.Log(f"seed {seed}", traj.t, angles[:, :4], traj.tau)


def gains_of(rig_toml: Path) -> np.ndarray:
    """K from ``sipfbm gains --params FILE --json`` (the command a lab would run)."""
    exe = Path(sys.executable).with_name("sipfbm")
    out = subprocess.run([str(exe), "gains", "--params", str(rig_toml), "--json"], capture_output=True,
                         text=True, check=True, timeout=600)
    data = json.loads(out.stdout)
    return np.array(data["K"] if "K" in data else data["lqr"]["K"], dtype=float)


def main(seconds: float = 40.0) -> dict:
    """Run the whole workflow twice (exact and encoder angles) and print the comparison."""
    rig = hypothesis_rig()
    paper = np.asarray(sipfbm.PAPER_K)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        truth_toml = Path(tmp) / "truth.toml"
        truth_toml.write_text(rig.to_toml())
        rows["true rig"] = gains_of(truth_toml)
        for measured in (False, True):
            logs = [log_of(rig, seconds, seed, measured) for seed in (0, 1)]
            kw = {"cutoff_hz": 20.0, "equation_cutoff_hz": 3.0} if measured else {}
            # The prior: Table 1 with the pendulum weighed (mp is grouped with link 2's inertia and
            # cannot be told apart from it by the data; with Table 1's mp the split gives I2 < 0).
            result = idn.identify(logs, sipfbm.Parameters(mp=rig.mp), friction="none", **kw)
            path = Path(tmp) / "rig.toml"
            path.write_text(result.to_parameters().to_toml())
            name = "identified, encoders" if measured else "identified, exact angles"
            rows[name] = gains_of(path)
            h = h_sums(result.to_parameters())
            print(f"{name:26s} h1 = {h[0]:.5f}, h2 = {h[1]:.5f} kg m^2 (target {H1_FIT}, {H2_FIT}); "
                  f"condition {result.condition:.3g}")
    table1 = Path(tempfile.mkdtemp()) / "t1.toml"
    table1.write_text(sipfbm.Parameters().to_toml())
    rows["Table 1"] = gains_of(table1)
    idx = [(0, 0), (0, 2), (0, 4), (0, 6), (1, 1), (1, 3), (1, 5), (1, 7)]
    print(f"{'gain':6s} {'paper':>9s} " + " ".join(f"{k:>26s}" for k in rows))
    for i, j in idx:
        cells = " ".join(f"{K[i, j]:9.4f} ({100 * (K[i, j] / paper[i, j] - 1):+6.2f} %)".rjust(26)
                         for K in rows.values())
        print(f"k{i + 1}{j + 1:<4d} {paper[i, j]:9.4f} {cells}")
    worst = {k: float(np.max(np.abs(K[tuple(zip(*idx))] / paper[tuple(zip(*idx))] - 1))) for k, K in rows.items()}
    print("largest relative difference: " + ", ".join(f"{k} {100 * v:.2f} %" for k, v in worst.items()))
    return {"K": rows, "worst": worst}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    main(ap.parse_args().seconds)
