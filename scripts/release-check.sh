#!/usr/bin/env bash
# Build the sdist and the wheel, check them with twine, then install the wheel (not the source tree) into a
# fresh virtual environment outside the repository and run `sipfbm simulate` and a smoke test from there:
# a file missing from the package data, or an import of a test-only dependency, fails here.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet build twine
rm -rf dist
.venv/bin/python -m build --outdir dist . >/dev/null
.venv/bin/python -m twine check --strict dist/*
wheel=$(ls "$root"/dist/*.whl)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$wheel"
cd "$work"  # nothing of the source tree on the path from here on
"$work/venv/bin/python" - "$root" <<'PY'
import sys, pathlib
import numpy as np
import sipfbm
root = pathlib.Path(sys.argv[1]).resolve()
where = pathlib.Path(sipfbm.__file__).resolve()
assert root not in where.parents, f"sipfbm imported from the source tree: {where}"
from sipfbm import scenario
names = scenario.shipped()
assert {"paper-simulation", "paper-experiment"} <= set(names), names
model = sipfbm.SIPFBM(sipfbm.Parameters())
zdot = model.forward_dynamics(np.array(sipfbm.PAPER_EQUILIBRIUM, float), np.zeros(2))
assert np.allclose(zdot, 0.0, atol=1e-12), zdot
print(f"smoke: sipfbm {sipfbm.__version__} from {where.parent}; scenarios {', '.join(names)}")
PY
"$work/venv/bin/sipfbm" simulate --out "$work/out" >/dev/null
test -s "$work/out/trajectory.csv" && test -s "$work/out/summary.json" && test -s "$work/out/joint_errors.png"
"$work/venv/bin/sipfbm" gains --json >/dev/null
"$work/venv/bin/sipfbm" export mjcf -o "$work/rig.xml"
echo "release-check: $(basename "$wheel") ($(du -k "$wheel" | cut -f1) kB, $(python3 -m zipfile -l "$wheel" | tail -n +2 | wc -l) files) installs and runs outside the source tree"
