"""The docs/gains.md hypothesis end to end (issue 16, item 5): identify the rig, then design its gains.

docs/gains.md finds the paper's printed K consistent with five-bar inertia sums h1 = 0.00634,
h2 = 0.00702 kg m^2 (Table 1: 0.00510, 0.00562), most likely the motors' rotors. This script:

1. builds that rig as Table 1 plus rotor inertias Jr2 = 0.00634 - h1, Jr1 = 0.00702 - h2 (a rotor
   at q1 enters the equations exactly as I1 does, tests/identification, so the simulated rig is
   Table 1 with I1 + Jr1, I4 + Jr2);
2. logs excited balancing runs of it at 1 kHz (zero-order hold, one-sample delay) with the
   paper-experiment encoders (4096 counts/rev) and, for comparison, with exact angles;
3. identifies it (Table 1 as the prior) and writes the parameter file;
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
from sipfbm.excitation import ExcitationSpec, Excited
from sipfbm.linearization import paper_closed_form  # noqa: F401  (h1, h2 are defined there)

H1_FIT, H2_FIT = 0.00634, 0.00702  # docs/gains.md


def h_sums(p: sipfbm.Parameters) -> tuple[float, float]:
    """h1 (phi / q2 channel) and h2 (theta / q1 channel) of the paper's closed form, kg m^2."""
    L = p.L
    h1 = p.I2 + p.I4 + p.Ipz + L ** 2 * (p.m3 + p.mp) + p.lc2 ** 2 * p.m2 + p.lc4 ** 2 * p.m4
    h2 = p.I1 + p.I3 + L ** 2 * (p.m2 + p.mp) + p.lc1 ** 2 * p.m1 + p.lc3 ** 2 * p.m3
    return h1, h2


def hypothesis_rig() -> sipfbm.Parameters:
    """Table 1 with the rotor inertias that give docs/gains.md's h1, h2 (folded into I1, I4)."""
    p = sipfbm.Parameters()
    h1, h2 = h_sums(p)
    return p.replace(I1=p.I1 + (H2_FIT - h2), I4=p.I4 + (H1_FIT - h1))


def log_of(rig: sipfbm.Parameters, seconds: float, seed: int, measured: bool) -> idn.Log:
    """One excited 1 kHz run of ``rig`` balanced by its own LQR; the encoders' angles if ``measured``."""
    model = sipfbm.SIPFBM(rig)
    ctrl = Excited(sipfbm.LQRController(sipfbm.lqr(*model.linearize()).K),
                   ExcitationSpec(amplitude=0.15, band=(0.2, 6.0), period=10.0, seed=seed,
                                  phases="random" if seed else "schroeder"))
    from sipfbm import scenario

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
            result = idn.identify(logs, sipfbm.Parameters(), friction="none", **kw)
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
