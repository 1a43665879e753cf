"""First run on a fresh machine: wall time and compilations with a clean numba cache.

Each job runs in its own process with ``NUMBA_CACHE_DIR`` set to a new empty directory (so every
kernel compiles, as on a fresh clone), then again with that cache warm; last, what
``scripts/main.sh`` does on a fresh machine: ``sipfbm compile`` on a clean cache, then the main job. Printed per job: the wall
time (process start to exit) cold and warm, and, from a second cold process that records numba's
compile events, the number of compiled specialisations and the compile time of each function
(inclusive: a function's time contains the compilation of the functions it calls first).

Run: ``.venv/bin/python benchmarks/bench_first_run.py [--src DIR]`` (the machine's load changes these numbers:
state it beside them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
SIPFBM = str(Path(PY).parent / "sipfbm")

JOBS = {
    "sipfbm simulate --no-figures": [SIPFBM, "simulate", "--no-figures", "--out", "{tmp}/out"],
    "simulate(..., dt=1e-3)": [PY, "-c", "import sipfbm, numpy as np; from sipfbm.sim.simulation import simulate;"
                               "from sipfbm.control import LQRController; m = sipfbm.SIPFBM();"
                               "z0 = sipfbm.PAPER_EQUILIBRIUM.copy(); z0[1] = 0.05;"
                               "simulate(m, LQRController(sipfbm.PAPER_K), z0, 1.0, 1e-3);"
                               "m.observables(np.tile(z0, (3, 1)))"],
    "sipfbm sweep --runs 100": [SIPFBM, "sweep", "--runs", "100", "--t-final", "1"],
}

_RECORD = r"""
import json, sys
from numba.core import event
with event.install_recorder("numba:compile") as rec:
    sys.argv = {argv!r}
    try:
        if sys.argv[0] == "-c":
            exec(sys.argv[1])
        else:
            from sipfbm.cli.commands import main
            main()
    except SystemExit:
        pass
# Compilations nest (a callee compiles inside its caller's): a stack gives inclusive and own times.
out, stack = [], []
for ts, ev in rec.buffer:
    if ev.is_start:
        stack.append([ev.data["dispatcher"].py_func.__qualname__ + " " + str(ev.data["args"]), ts, 0.0])
    else:
        name, t0, inner = stack.pop()
        total = ts - t0
        if stack:
            stack[-1][2] += total
        out.append((name, total, total - inner, len(stack) == 0))
print("@@" + json.dumps(out))
"""


def _run(argv: list[str], cache: str, src: str | None) -> tuple[float, subprocess.CompletedProcess]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, MPLBACKEND="Agg")
    if src:
        env["PYTHONPATH"] = src
    t = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=cache)
    return time.perf_counter() - t, proc


def _job(label: str, argv: list[str], src: str | None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.replace("{tmp}", tmp) for a in argv]
        cold, proc = _run(argv, tmp, src)
        if proc.returncode != 0:
            raise SystemExit(f"{label} failed: {proc.stderr.strip()[-500:]}")
        warm, _ = _run(argv, tmp, src)
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.replace("{tmp}", tmp) for a in argv]
        rec_argv = ["-c", argv[2]] if argv[0] == PY else argv
        _, proc = _run([PY, "-c", _RECORD.format(argv=rec_argv)], tmp, src)
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("@@")]
        spans = json.loads(line[-1][2:]) if line else []
    return {"label": label, "cold": cold, "warm": warm, "spans": spans}


def _after_install(src: str | None) -> None:
    """The README's main job on a fresh machine: the install's `sipfbm compile` on a clean cache, then the run."""
    with tempfile.TemporaryDirectory() as tmp:
        t_compile, proc = _run([SIPFBM, "compile"], tmp, src)
        if proc.returncode != 0:
            raise SystemExit(f"sipfbm compile failed: {proc.stderr.strip()[-500:]}")
        first, proc = _run([SIPFBM, "simulate", "--out", f"{tmp}/out"], tmp, src)
        if proc.returncode != 0:
            raise SystemExit(f"sipfbm simulate failed: {proc.stderr.strip()[-500:]}")
        second, _ = _run([SIPFBM, "simulate", "--out", f"{tmp}/out2"], tmp, src)
    print(f"\nscripts/main.sh on a clean cache: `sipfbm compile` (the install's last step, both cores) "
          f"{t_compile:.1f} s; then the first `sipfbm simulate` (with figures) {first:.2f} s, the second {second:.2f} s")


def main() -> None:
    """Print the table; ``--src DIR`` runs the package found in DIR (e.g. an older commit's ``src``)."""
    src = sys.argv[sys.argv.index("--src") + 1] if "--src" in sys.argv else None
    where = subprocess.run([PY, "-c", "import sipfbm; print(sipfbm.__file__)"], capture_output=True, text=True,
                           env=dict(os.environ, **({"PYTHONPATH": src} if src else {}))).stdout.strip()
    print(f"package {where}")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'job':32s} {'cold s':>8s} {'warm s':>8s} {'compilations':>13s} {'compile s (top level)':>22s}")
    details = []
    for label, argv in JOBS.items():
        r = _job(label, argv, src)
        spans = r["spans"]
        # Top-level compile time: the spans not nested inside another (numba compiles callees inside).
        total = sum(s[1] for s in spans if s[3])
        print(f"{label:32s} {r['cold']:8.2f} {r['warm']:8.2f} {len(spans):13d} {total:22.2f}")
        details.append(r)
    _after_install(src)
    for r in details:
        print(f"\n{r['label']}: compiled specialisations (own seconds, inclusive seconds)")
        for name, total, own, _ in sorted(r["spans"], key=lambda s: -s[2]):
            print(f"  {own:7.2f} {total:7.2f}  {name[:140]}")


if __name__ == "__main__":
    main()
