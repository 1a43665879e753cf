"""The live view in a real browser: headless Chromium opens the page of ``sipfbm run --plant sim --live``.

During the run the page must take the stream's batches at 20 Hz or more (counted by the page itself,
on its own clock), draw the rig (the canvas is not blank, the red pendulum is there), and report no
console error; at the end the page says the stream closed, and it holds every 10th cycle of the run's
log from its first pose to the last, none lost. With ``SIPFBM_DOCS_SCREENSHOTS=1`` the
screenshot goes to docs/viz-live.png.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("websockets", reason="the test extra's websockets (the DevTools client) is not installed")
pytest.importorskip("PIL", reason="the [viz] extra (Pillow, to read screenshots) is not installed")

from sipfbm.analysis.readers import read_log  # noqa: E402

from .cdp import Browser, find_browser  # noqa: E402

if find_browser() is None:
    pytest.skip("no headless Chromium on the PATH (apt-get install chromium-headless-shell; .ci/run does)",
                allow_module_level=True)

DOCS = Path(__file__).resolve().parents[2] / "docs"
READY = "window.sipfbmViewer && window.sipfbmViewer.state().n > 0"
DURATION_S = 30
#: How long the page's intake is counted, s (while the run goes on).
WINDOW_S = 4.0


def _lines(stream, out: queue.Queue) -> None:
    for line in stream:
        out.put(line)
    out.put(None)


def _upright(tmp_path: Path) -> Path:
    """A scenario that starts upright at rest with no knock: it stays up even on a loop that misses a
    quarter of its deadlines (a loaded machine with a software-WebGL browser; the default scenario's
    knocks then make it fall, and the run ends before the page's window). The view is what is tested."""
    path = tmp_path / "upright.toml"
    path.write_text('description = "upright, at rest, no knock"\nt_final = 30.0\ndt = 0.001\ngains = "paper"\n'
                    'z0_deg = [0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0]\n')
    return path


def _start_run(tmp_path: Path) -> tuple[subprocess.Popen, str, queue.Queue]:
    """``sipfbm run --live`` in a child; its page's URL (read from its stderr) and the rest of its stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "sipfbm.cli", "run", "--plant", "sim", "--duration",
                             str(DURATION_S), "--rt-priority", "0", "--watchdog-ms", "2000", "--scenario", str(_upright(tmp_path)), "--log",
                             str(tmp_path / "run.csv"), "--live"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, lines), daemon=True).start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=1)
        except queue.Empty:
            continue
        if line is None:
            break
        found = re.search(r"live view: (http://127\.0\.0\.1:\d+/\S+/)", line)
        if found:
            return proc, found.group(1), lines
    proc.kill()
    raise AssertionError("sipfbm run --live printed no URL")


def test_the_live_page_follows_a_run_at_20_hz_or_more(tmp_path):
    with Browser(800, 600) as browser:  # started first: on a loaded machine it can take seconds
        proc, url, lines = _start_run(tmp_path)
        try:
            t_start = time.monotonic()
            # the first pose comes when the loop starts: after the rig's start-up (which compiles its kernels
            # when numba's cache is stale: minutes on a loaded machine)
            browser.open(url, ready=READY, timeout=600)
            opened_after = time.monotonic() - t_start
            browser.frames(3)  # past the first pose's draw (software WebGL compiles the shaders then)
            page_t0, n0 = browser.evaluate("[performance.now(), window.sipfbmViewer.state().n]")
            time.sleep(WINDOW_S)  # the run goes on: count what the page takes meanwhile
            page_t1, state = browser.evaluate("[performance.now(), window.sipfbmViewer.state()]")
            running = proc.poll() is None
            shot = browser.screenshot()
            left, top, right, bottom = (round(v) for v in browser.evaluate(
                "(() => { const r = document.getElementById('view').getBoundingClientRect();"
                " return [r.left, r.top, r.right, r.bottom]; })()"))
            proc.wait(timeout=DURATION_S + 120)
            deadline = time.monotonic() + 60
            while "closed" not in browser.evaluate("document.getElementById('live').textContent"):
                assert time.monotonic() < deadline, "the page never saw the stream close"
                time.sleep(0.2)
            n_end = browser.evaluate("window.sipfbmViewer.state().n")
            t_first = browser.evaluate("(window.sipfbmViewer.setFrame(0), window.sipfbmViewer.state().t)")
            t_last = browser.evaluate("(window.sipfbmViewer.setFrame(1e9), window.sipfbmViewer.state().t)")
            errors = browser.errors()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    said = []
    while not lines.empty():
        said.append(lines.get_nowait() or "")
    assert running, (f"the run ended before the window closed (the page opened after {opened_after:.1f} s); "
                     f"rc {proc.returncode}, its stderr: {''.join(said)[-1500:]}")
    arrivals = np.array(state["arrivals"])  # ms, the page's clock
    inside = arrivals[(arrivals > page_t0) & (arrivals <= page_t1)]
    rate = len(inside) / ((page_t1 - page_t0) / 1e3)
    print(f"live page: opened after {opened_after:.1f} s, {len(inside)} batches in {(page_t1 - page_t0) / 1e3:.2f} s"
          f" = {rate:.1f}/s, poses {n0} -> {state['n']} -> {n_end}")
    assert rate >= 20, f"the page took {rate:.1f} batches/s"
    assert state["n"] > n0 and state["k"] == state["n"] - 1  # poses kept coming, and the view followed
    # every 10th cycle of the log (one pose per 10 ms), from the page's first pose to the run's end: none lost
    # (the stream rounds t to 1 us, and so does this; the log's t and the loop's are the same instant written
    # with different digits, so the two roundings may differ by one unit: cycles are 1 ms apart, 1.5 us is exact)
    log_t = np.round(read_log(tmp_path / "run.csv").t, 6)
    first = int(np.argmin(np.abs(log_t - t_first)))
    expected = log_t[first::10]
    assert abs(log_t[first] - t_first) <= 1.5e-6 and abs(t_last - expected[-1]) <= 1.5e-6
    assert first % 10 == 0 and n_end == len(expected)
    px = np.asarray(shot.crop((left, top, right, bottom))).reshape(-1, 3).astype(int)
    assert len(np.unique(px // 8, axis=0)) > 30, "the canvas is (nearly) one colour"
    red = (px[:, 0] > 100) & (px[:, 0] > 2 * px[:, 1]) & (px[:, 0] > 2 * px[:, 2])
    assert red.sum() > 100, "no red pendulum on the canvas"
    assert errors == []
    assert proc.returncode in (0, 1)  # 1: a loaded machine may trip the run's watchdog; the view is what is tested
    if os.environ.get("SIPFBM_DOCS_SCREENSHOTS"):
        shot.quantize(colors=128).save(DOCS / "viz-live.png", optimize=True)
