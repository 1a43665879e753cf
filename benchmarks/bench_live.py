"""The 1 kHz loop's timing with the live view off, on with no page, and on with a page in headless Chromium.

Run: .venv/bin/python benchmarks/bench_live.py [--rounds 3] [--duration 10] [--spin-us 300]

The three set-ups alternate within one invocation (round 1: off, on, page; round 2: ...), so that the
load of a shared machine falls on all of them alike; one row per run, then the median of each set-up.
The page is the viewer of ``sipfbm run --live`` (``LiveServer``'s own page, 100 poses/s in 30 batches/s),
drawn by Chromium's software WebGL (SwiftShader) in an 800 x 600 window, connected before the run
starts; "page/s" is the batches the page took per second while the run sent them, counted by the page.
Needs ``chromium-headless-shell`` (or ``chromium``) and the test extra's ``websockets`` for the DevTools
client of tests/viz/cdp.py.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.simrig import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor
from sipfbm.viz.live import live_view

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.viz.cdp import Browser  # noqa: E402 - the DevTools client of the browser tests

SETUPS = ("off", "on", "page")
Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
LIMITS = Limits(read_timeout=0.1, max_late_periods=100)  # a stall is measured, not turned into a stop


def one_run(setup: str, duration: float, spin_s: float, browser: Browser, tmp: Path, i: int) -> dict:
    """One run of the loop on the simulated rig under ``setup``; its summary and the page's intake."""
    params = sipfbm.Parameters()
    with live_view(None if setup == "off" else 0, params, period_s=1e-3) as view:
        page_rate = None
        if setup == "page":
            browser.open(view.url, ready="!!window.sipfbmViewer")
            deadline = time.monotonic() + 60
            while not any(th.is_alive() for th in view.streams):
                if time.monotonic() > deadline:
                    raise RuntimeError("the page did not connect")
                time.sleep(0.05)
        rig = SimPlant(RigConfig(z0=Z0, watchdog_s=LIMITS.read_timeout))
        r = run_loop(rig, sipfbm.LQRController(sipfbm.PAPER_K), Supervisor(LIMITS, params=params),
                     duration_s=duration, log=LogWriter(tmp / f"run{i}.csv"), spin_s=spin_s,
                     tap=None if view is None else view.ring)
        if setup == "page":
            time.sleep(0.5)  # the last batches on their way
            arrivals = np.array(browser.evaluate("window.sipfbmViewer.state().arrivals"))  # ms, the page's clock
            # every batch carries new samples (none is sent without), so they span the run
            page_rate = float((len(arrivals) - 1) / ((arrivals[-1] - arrivals[0]) / 1e3))
            browser.call("Page.navigate", url="about:blank")
    s = r.summary()
    s.update(setup=setup, page_rate=page_rate, over_1ms=int((r.late_us > 1000).sum()),
             missed_pct=100 * r.missed_share)
    return s


COLUMNS = (("setup", "{:>5}", "setup"), ("stop", "{:>9}", "stop_reason"), ("cycles", "{:6d}", "cycles"),
           ("period p50", "{:.1f}us", "period_p50_us"), ("p99 |err|", "{:.1f}us", "period_error_p99_us"),
           ("late p99", "{:.1f}us", "late_p99_us"), ("worst late", "{:.0f}us", "worst_late_us"),
           (">1 ms late", "{:d}", "over_1ms"), ("overruns", "{:d}", "overruns"),
           ("missed", "{:.2f}%", "missed_pct"), ("rate", "{:.0f}Hz", "effective_rate_hz"),
           ("ctrl p99", "{:.1f}us", "compute_p99_us"), ("page/s", "{:.1f}", "page_rate"))
WIDTH = 10


def header() -> str:
    return "  ".join(["round".rjust(5)] + [head.rjust(WIDTH) for head, _, _ in COLUMNS])


def row(s: dict, label: str) -> str:
    cells = [f"{label:>5}"]
    for _, fmt, key in COLUMNS:
        value = s[key]
        text = "-" if value is None else fmt.format(value[:9] if key == "stop_reason" else value)
        cells.append(text.rjust(WIDTH))
    return "  ".join(cells)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--spin-us", type=float, default=300.0)
    args = ap.parse_args()
    print(f"1 kHz loop, simulated rig, paper's gains, log on; {args.duration:g} s per run; SCHED_OTHER; "
          f"spin {args.spin_us:g} us")
    print(header())
    results = []
    with tempfile.TemporaryDirectory() as tmp, Browser(800, 600) as browser:
        for k in range(args.rounds):
            for setup in SETUPS:
                s = one_run(setup, args.duration, args.spin_us * 1e-6, browser, Path(tmp), len(results))
                results.append(s)
                print(row(s, str(k)), flush=True)
    print("median of each set-up")
    for setup in SETUPS:
        mine = [s for s in results if s["setup"] == setup]
        med = {key: (None if mine[0][key] is None else
                     (mine[0][key] if isinstance(mine[0][key], str) else type(mine[0][key])(
                         np.median([s[key] for s in mine]))))
               for _, _, key in COLUMNS}
        print(row(med, "med"))


if __name__ == "__main__":
    main()
