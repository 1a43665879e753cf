"""Identification against a rig with the model extensions: how close, for which data and filters.

The truth (tests/identification/test_identify_truth.py): Table 1 with five-bar inertias x 1.25,
rotors at q1, q2, viscous and Coulomb friction at all six joints. Logs: excited balancing at 1 kHz,
one-sample delay, the paper-experiment encoders (4096 counts/rev), the test's excitation unless
given. For each set of logs (pairs of seeds, then all of them pooled) and each angle low-pass (the
equations at 3 Hz), prints the relative error of every base parameter, %.

Run: ``.venv/bin/python benchmarks/identify_truth.py [--seconds 80] [--seeds 6] [--amplitude 0.25]
[--band 0.5-4] [--design nominal|true]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm import identification as idn
from sipfbm.scenario import spec as scenario
from sipfbm.scenario.excitation import ExcitationSpec, Excited

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "identification"))
from test_identify_truth import AMPLITUDE, BAND, P0, TRUTH  # noqa: E402


def logs_of(seeds, seconds: float, amplitude: float, band: tuple[float, float], design: str) -> list:
    """Excited encoder logs of the truth, one per seed, balanced by the LQR designed on ``design``."""
    model = sipfbm.SIPFBM(TRUTH)
    K = sipfbm.lqr(*sipfbm.SIPFBM({"nominal": P0, "true": TRUTH}[design]).linearize()).K
    sensors = scenario.load("paper-experiment").sensors
    out = []
    for seed in seeds:
        ctrl = Excited(sipfbm.LQRController(K), ExcitationSpec(amplitude=amplitude, band=band, period=10.0,
                                                               seed=seed, phases="random"))
        traj = sipfbm.simulate(model, ctrl, sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), seconds, 1e-3,
                               sensors=sensors, delay=1)
        out.append(idn.Log(f"seed {seed}", traj.t, traj.y[:, :4], traj.tau))
    return out


def row(logs, cutoff: float) -> tuple[list[str], np.ndarray]:
    """Names and relative errors of the base parameters fitted to ``logs``."""
    r = idn.identify(logs, P0, friction="both", cutoff_hz=cutoff, equation_cutoff_hz=3.0)
    exact = r.base.K @ idn.standard_parameters(TRUTH)
    return list(r.base.names), r.estimate / exact - 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=80.0)
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--amplitude", type=float, default=AMPLITUDE, help="N m (default: the test's)")
    ap.add_argument("--band", default=f"{BAND[0]:g}-{BAND[1]:g}", help="Hz, LO-HI (default: the test's)")
    ap.add_argument("--design", choices=("nominal", "true"), default="nominal",
                    help="the rig the balancing LQR is designed on (default: nominal, as the test)")
    args = ap.parse_args()
    band = tuple(float(v) for v in args.band.split("-"))
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    logs = logs_of(seeds, args.seconds, args.amplitude, band, args.design)
    print(f"excitation {args.amplitude:g} N m, {band[0]:g}-{band[1]:g} Hz; LQR designed on the {args.design} rig")
    sets = [(f"seeds {seeds[a]},{seeds[a + 1]}", logs[a:a + 2]) for a in range(0, args.seeds - 1, 2)]
    sets.append((f"all {args.seeds}", logs))
    header = None
    for label, chosen in sets:
        for cutoff in (20.0, 30.0, 40.0):
            names, rel = row(chosen, cutoff)
            if header is None:
                header = f"| logs ({args.seconds:g} s each) | angle filter | " + " | ".join(names) + " |"
                print(header)
                print("|" + "---|" * (len(names) + 2))
            print(f"| {label} | {cutoff:g} Hz | " + " | ".join(f"{100 * v:+.1f}" for v in rel) + " |", flush=True)


if __name__ == "__main__":
    main()
