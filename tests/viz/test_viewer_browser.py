"""The HTML viewer in a real browser: Debian's headless Chromium, driven over the DevTools protocol (cdp.py).

Fails on any console error or uncaught exception; checks that the 3-D canvas and the
plots are drawn, that moving the slider (a real mouse click on it) moves the rig's
pixels and shows a knock, that play advances time, that the stop event shows, that a
15 s run gives a file well under 10 MB, and that the page takes frames from a
WebSocket (the live view's format), all of them, in order, following the newest. With ``SIPFBM_DOCS_SCREENSHOTS=1`` the screenshots
go to docs/ (viz-viewer.png, viz-viewer-live.png).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("websockets", reason="the test extra's websockets (the DevTools client) is not installed")
pytest.importorskip("PIL", reason="the [viz] extra (Pillow, to read screenshots) is not installed")

from sipfbm.scenario import spec as sc  # noqa: E402
from sipfbm.viz.animate import animate  # noqa: E402
from sipfbm.viz.frames import Animation  # noqa: E402
from sipfbm.viz.viewer import frame_batch, live_viewer_html  # noqa: E402

from .cdp import Browser, find_browser  # noqa: E402

if find_browser() is None:
    pytest.skip("no headless Chromium on the PATH (apt-get install chromium-headless-shell; .ci/run does)",
                allow_module_level=True)

DOCS = Path(__file__).resolve().parents[2] / "docs"
READY = "window.sipfbmViewer && window.sipfbmViewer.state().n > 0"


def _save(img, name: str) -> None:
    if os.environ.get("SIPFBM_DOCS_SCREENSHOTS"):
        img.resize((img.width * 3 // 4, img.height * 3 // 4)).quantize(colors=128).save(DOCS / name, optimize=True)


def _rect(browser: Browser, element: str) -> tuple[int, int, int, int]:
    r = browser.evaluate(f"JSON.stringify(document.getElementById('{element}').getBoundingClientRect())")
    r = json.loads(r)
    return round(r["left"]), round(r["top"]), round(r["right"]), round(r["bottom"])


def _not_blank(img) -> None:
    px = np.asarray(img).reshape(-1, 3)
    assert len(np.unique(px // 8, axis=0)) > 30, "the canvas is (nearly) one colour"
    px = px.astype(int)
    red = (px[:, 0] > 100) & (px[:, 0] > 2 * px[:, 1]) & (px[:, 0] > 2 * px[:, 2])
    assert red.sum() > 300, "no red pendulum on the canvas"


@pytest.fixture(scope="module")
def browser():
    with Browser(1280, 720) as b:
        yield b


@pytest.fixture(scope="module")
def experiment_page(tmp_path_factory):
    scen = sc.load("paper-experiment")
    traj = sc.run(scen)
    path = tmp_path_factory.mktemp("viewer") / "experiment.html"
    result = animate(traj, path, params=scen.params, title="paper-experiment")
    return path, result, traj


def test_a_15_s_run_is_a_small_file(experiment_page):
    path, result, traj = experiment_page
    assert traj.t[-1] == pytest.approx(15.0)
    assert result.size == path.stat().st_size < 3e6  # the issue asks < 10 MB for 10 s
    assert "<script src" not in path.read_text() and "http" not in path.read_text().split("</script>")[-1]


def test_the_viewer_plays_and_follows_the_slider(browser, experiment_page):
    path, _, traj = experiment_page
    browser.events.clear()
    browser.open(path.as_uri(), ready=READY)
    browser.frames(5)
    view = _rect(browser, "view")
    before = browser.screenshot()
    _not_blank(before.crop(view))
    for plot in ("plot-tilt", "plot-tau", "plot-base"):
        crop = np.asarray(before.crop(_rect(browser, plot)))
        assert len(np.unique(crop.reshape(-1, 3) // 8, axis=0)) > 5, f"{plot} is blank"
    # a click on the slider at t = 6.08 s (during the first knock's marking)
    left, top, right, bottom = _rect(browser, "slider")
    n = browser.evaluate("window.sipfbmViewer.state().n")
    frac = 6.08 / traj.t[-1]
    browser.click(left + 8 + frac * (right - left - 16), (top + bottom) / 2)  # the thumb's track is inset
    browser.frames(5)
    state = browser.evaluate("window.sipfbmViewer.state()")
    assert abs(state["t"] - 6.08) < 0.15 and state["k"] > n // 3
    assert browser.evaluate("document.getElementById('knock').style.display") == "block"
    after = browser.screenshot()
    changed = np.abs(np.asarray(after.crop(view), int) - np.asarray(before.crop(view), int)).max(axis=2) > 30
    assert changed.sum() > 100, "the rig did not move on the canvas"
    orange = np.asarray(after.crop(view), int)
    orange = (orange[..., 0] > 200) & (orange[..., 1] > 100) & (orange[..., 1] < 180) & (orange[..., 2] < 60)
    assert orange.sum() > 30, "no knock arrow"
    _save(after, "viz-viewer.png")
    # play: time advances at the chosen speed
    browser.evaluate("document.getElementById('play').click()")
    t0 = browser.evaluate("window.sipfbmViewer.state().t")
    time.sleep(0.6)
    t1 = browser.evaluate("window.sipfbmViewer.state().t")
    assert 0.2 < t1 - t0 < 1.5 and browser.evaluate("window.sipfbmViewer.state().playing")
    assert browser.errors() == []


def test_the_stop_event_is_shown(browser, tmp_path):
    scen = sc.load("free-fall")
    path = tmp_path / "fall.html"
    animate(sc.run(scen), path, params=scen.params)
    browser.events.clear()
    browser.open(path.as_uri(), ready=READY)
    assert browser.evaluate("document.getElementById('banner').style.display") == "none"
    browser.evaluate("window.sipfbmViewer.setFrame(1e9)")
    assert browser.evaluate("document.getElementById('banner').style.display") == "block"
    assert "fell" in browser.evaluate("document.getElementById('banner').textContent")
    assert browser.errors() == []


def _serve(batches: list[str], period: float):
    """A WebSocket server on 127.0.0.1 sending ``batches`` to its first client, one every ``period`` s."""
    from websockets.sync.server import serve

    def handler(ws):
        for text in batches:
            ws.send(text)
            time.sleep(period)
        time.sleep(2)

    server = serve(handler, "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def test_the_viewer_takes_frames_from_a_websocket(browser, tmp_path):
    scen = sc.load("paper-simulation")
    traj = sc.run(scen, t_final=2.0)
    anim = Animation.from_trajectory(traj, scen.params, fps=100, hold=0)
    batches = [json.dumps(frame_batch(anim.t[i:i + 4], anim.rho[i:i + 4], anim.tilt[i:i + 4], anim.tau[i:i + 4],
                                      anim.base[i:i + 4], scen.params)) for i in range(0, len(anim), 4)]
    server = _serve(batches, 1 / 50)
    try:
        port = server.socket.getsockname()[1]
        page = tmp_path / "live.html"
        page.write_text(live_viewer_html(scen.params, url=f"ws://127.0.0.1:{port}/"), encoding="utf-8")
        browser.events.clear()
        browser.open(page.as_uri(), ready=READY)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            state = browser.evaluate("window.sipfbmViewer.state()")
            if state["n"] == len(anim):
                break
            time.sleep(0.1)
        assert state["n"] == len(anim) and state["k"] == len(anim) - 1  # all arrived, the view follows
        arrivals = np.array(state["arrivals"]) / 1e3  # when the page took each message, s (its own clock)
        assert len(arrivals) == len(batches)
        rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
        # Not asserted against the live view's 20 Hz: with software WebGL (SwiftShader) on a shared 2-core
        # machine the page took 8 to 15 batches/s of the 50/s sent (the rate grows as the window shrinks);
        # the live view's own test measures its server and page together.
        print(f"live: {len(arrivals)} batches, {rate:.1f}/s taken by the page (sent at 50/s)")
        assert rate > 2, f"{rate:.1f} batches/s reached the page (sent at 50/s)"
        browser.frames(3)
        shot = browser.screenshot()
        _not_blank(shot.crop(_rect(browser, "view")))
        _save(shot, "viz-viewer-live.png")
        assert browser.errors() == []
    finally:
        server.shutdown()
