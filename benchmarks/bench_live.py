"""The 1 kHz loop's timing with the live view off, on with no page, streaming to a bare client, and to a browser.

Run: .venv/bin/python benchmarks/bench_live.py [--rounds 3] [--duration 10] [--spin-us 300]

The four set-ups alternate within one invocation (round 1: off, on, ws, page; round 2: ...), so that the
load of a shared machine falls on all of them alike; one row per run, then the median of each set-up.
"off": no live view; "on": the server listening, no page; "ws": streaming to a ``websockets`` client in
another process that draws nothing (the server's own cost to the loop: its thread shares the interpreter
lock); "page": streaming to the viewer in Chromium (the server's cost and the browser's CPU).
The page is the viewer of ``sipfbm run --live`` (``LiveServer``'s own page, 100 poses/s in 30 batches/s),
drawn by Chromium's software WebGL (SwiftShader) in an 800 x 600 window, connected before the run
starts. "sent/s": batches the server sent per second of the run; "page/s": batches the page took
during the run's cycles (the page's arrival times on the wall clock); "page lag": how long after the run's last cycle the
page took its last batch (a page that falls behind takes the rest later).
Needs ``chromium-headless-shell`` (or ``chromium``) and the test extra's ``websockets`` for the DevTools
client of tests/viz/cdp.py.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sipfbm
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.sim import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor
from sipfbm.viz.live import _one_sample, batch_of, live_view

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.viz.cdp import Browser  # noqa: E402 - the DevTools client of the browser tests

SETUPS = ("off", "on", "ws", "page")
Z0 = [0.0, math.radians(3.0), 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
LIMITS = Limits(read_timeout=0.1, max_late_periods=100)  # a stall is measured, not turned into a stop


WS_CLIENT = """
import sys
from websockets.sync.client import connect
with connect(sys.argv[1], max_size=None) as ws:
    for _ in ws:
        pass
"""


def _wait_connected(view) -> None:
    deadline = time.monotonic() + 60
    while not any(th.is_alive() for th in view.streams):
        if time.monotonic() > deadline:
            raise RuntimeError("the page did not connect")
        time.sleep(0.05)


def one_run(setup: str, duration: float, spin_s: float, browser: Browser, tmp: Path, i: int) -> dict:
    """One run of the loop on the simulated rig under ``setup``; its summary and the page's intake."""
    params = sipfbm.Parameters()
    with live_view(None if setup == "off" else 0, params, period_s=1e-3) as view:
        page_rate = lag = None
        if setup == "page":
            browser.open(view.url, ready="!!window.sipfbmViewer")
            _wait_connected(view)
            # one pose at the operating point drawn before the run: the first pose's draw compiles the rig's
            # shaders, which with software WebGL on a loaded machine stalls the page for seconds
            browser.evaluate(f"window.sipfbmViewer.append({json.dumps(batch_of(_one_sample(), params, stride=1))})")
            browser.frames(5)
        client = None
        if setup == "ws":  # a client in its own process that takes every batch and draws nothing
            client = subprocess.Popen([sys.executable, "-c", WS_CLIENT, view.ws_url])
            _wait_connected(view)
        rig = SimPlant(RigConfig(z0=Z0, watchdog_s=LIMITS.read_timeout))
        r = run_loop(rig, sipfbm.LQRController(sipfbm.PAPER_K), Supervisor(LIMITS, params=params),
                     duration_s=duration, log=LogWriter(tmp / f"run{i}.csv"), spin_s=spin_s,
                     tap=None if view is None else view.ring)
        sent_rate = None if view is None else view.sent / r.elapsed_s
        if client is not None:
            view.close()
            client.wait(timeout=60)
        if setup == "page":
            sent, deadline = view.sent, time.monotonic() + 60
            while len(arrivals := browser.evaluate("window.sipfbmViewer.state().arrivals")) < sent + 1:  # + the pose
                if time.monotonic() > deadline:
                    break  # the page never caught up: counted as it is
                time.sleep(0.2)
            # on the machine's wall clock, which the page shares (performance.timeOrigin is an epoch time), ms
            arrivals = browser.evaluate("performance.timeOrigin") + np.array(arrivals)
            end = 1e3 * (time.time() - (time.perf_counter_ns() - r.stopped_at_ns) / 1e9)  # the loop's last cycle
            start = end - r.elapsed_s * 1e3
            page_rate = float(((arrivals >= start) & (arrivals <= end)).sum() / r.elapsed_s)
            lag = float(arrivals[-1] - end) / 1e3 if len(arrivals) else None
            browser.call("Page.navigate", url="about:blank")
    s = r.summary()
    s.update(setup=setup, page_rate=page_rate, sent_rate=sent_rate, lag=lag, over_1ms=int((r.late_us > 1000).sum()),
             missed_pct=100 * r.missed_share)
    return s


COLUMNS = (("setup", "{:>5}", "setup"), ("stop", "{:>9}", "stop_reason"), ("cycles", "{:6d}", "cycles"),
           ("period p50", "{:.1f}us", "period_p50_us"), ("p99 |err|", "{:.1f}us", "period_error_p99_us"),
           ("late p99", "{:.1f}us", "late_p99_us"), ("worst late", "{:.0f}us", "worst_late_us"),
           (">1 ms late", "{:d}", "over_1ms"), ("overruns", "{:d}", "overruns"),
           ("missed", "{:.2f}%", "missed_pct"), ("rate", "{:.0f}Hz", "effective_rate_hz"),
           ("ctrl p99", "{:.1f}us", "compute_p99_us"), ("sent/s", "{:.1f}", "sent_rate"),
           ("page/s", "{:.1f}", "page_rate"), ("page lag", "{:.2f}s", "lag"))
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
