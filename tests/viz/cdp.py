"""A small client of Chromium's DevTools protocol, for the viewer's tests (Debian's headless Chromium).

Starts ``chromium-headless-shell`` (or ``chromium --headless``) on a free port with a
throw-away profile, attaches to its page over a WebSocket (the ``websockets`` package),
and records every console message, exception and log entry, so a test can fail on any
error the page reports.
"""

from __future__ import annotations

import base64
import io
import json
import os
import signal
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

#: Executables tried, in order, with the flags that make each headless.
BROWSERS = (("chromium-headless-shell", []), ("chromium", ["--headless"]))


def find_browser() -> tuple[str, list[str]] | None:
    """The first of :data:`BROWSERS` on the PATH, with its flags; None if there is none."""
    for name, flags in BROWSERS:
        exe = shutil.which(name)
        if exe:
            return exe, flags
    return None


class Browser:
    """One headless Chromium with one page; use as a context manager.

    Parameters
    ----------
    width, height : int
        The window's size, CSS pixels.
    """

    def __init__(self, width: int = 1280, height: int = 720) -> None:
        found = find_browser()
        if found is None:
            raise RuntimeError("no chromium-headless-shell or chromium on the PATH")
        exe, flags = found
        self._profile = tempfile.TemporaryDirectory(prefix="sipfbm-chromium-")
        self.proc = subprocess.Popen(
            [exe, *flags, "--no-sandbox", "--remote-debugging-port=0", f"--user-data-dir={self._profile.name}",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run", "--hide-scrollbars",
             "--mute-audio", f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)  # Debian's launcher is a shell script: the browser is its child, so the
        # whole session is stopped on close (terminating the script alone left the browser running)
        self.ws = None
        try:
            self._connect(width, height)
        except BaseException:
            self.close()
            raise

    def _connect(self, width: int, height: int) -> None:
        from websockets.sync.client import connect

        port = self._port(Path(self._profile.name) / "DevToolsActivePort")
        pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10))
        url = next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
        self.ws = connect(url, max_size=None, open_timeout=10).__enter__()
        self.events: list[dict] = []
        self._id = 0
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                  mobile=False)

    def _port(self, path: Path, timeout: float = 30.0) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if path.exists() and path.read_text().strip():
                return int(path.read_text().split()[0])
            if self.proc.poll() is not None:
                raise RuntimeError(f"chromium exited with status {self.proc.returncode}")
            time.sleep(0.05)
        raise RuntimeError("chromium did not open its DevTools port")

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the browser (its whole session: the launcher and every browser process) and remove its profile."""
        try:
            if self.ws is not None:
                self.ws.close()
        finally:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(self.proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.proc.wait(timeout=10)
                    time.sleep(0.2)  # the browser's own children leave after the launcher
                except subprocess.TimeoutExpired:
                    continue
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)  # whatever of the session is left
            except ProcessLookupError:
                pass
            self._profile.cleanup()
            self.ws = None

    def call(self, method: str, timeout: float = 60.0, **params) -> dict:
        """Send ``method`` and return its result, recording the events that arrive meanwhile.

        Parameters
        ----------
        method : str
            A DevTools method, e.g. ``"Page.navigate"``.
        timeout : float
            Seconds to wait for the answer.
        **params : dict
            Its parameters.
        """
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def evaluate(self, expression: str, *, await_promise: bool = False):
        """The JSON value of a JavaScript expression in the page (an exception there raises here).

        Parameters
        ----------
        expression : str
            JavaScript.
        await_promise : bool
            Wait for the promise it returns.
        """
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=await_promise)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression!r} threw: {res['exceptionDetails']}")
        return res["result"].get("value")

    def open(self, url: str, *, ready: str, timeout: float = 60.0) -> None:
        """Navigate to ``url`` and wait until the expression ``ready`` is true.

        Parameters
        ----------
        url : str
            The page.
        ready : str
            JavaScript that becomes true when the page is ready.
        timeout : float
            Seconds to wait.
        """
        self.call("Page.navigate", url=url)
        deadline = time.monotonic() + timeout
        while not self.evaluate(f"!!({ready})"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{url}: {ready!r} did not become true in {timeout} s")
            time.sleep(0.1)

    def frames(self, n: int = 3) -> None:
        """Wait for ``n`` animation frames of the page.

        Parameters
        ----------
        n : int
            Frames.
        """
        self.evaluate("new Promise(r => { let k = %d; const f = () => (--k > 0 ? requestAnimationFrame(f) : r(1));"
                      " requestAnimationFrame(f); })" % n, await_promise=True)

    def screenshot(self):
        """The page as a PIL image."""
        from PIL import Image

        data = self.call("Page.captureScreenshot", format="png")["data"]
        return Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")

    def click(self, x: float, y: float) -> None:
        """A left click at ``(x, y)``, CSS pixels, as a person's mouse would.

        Parameters
        ----------
        x, y : float
            Where, from the page's top-left corner.
        """
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def errors(self) -> list[str]:
        """Every console error, uncaught exception and error log entry the page reported so far."""
        self.evaluate("1")  # collect what arrived
        out = []
        for ev in self.events:
            method, p = ev.get("method"), ev.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append(f"exception: {p['exceptionDetails'].get('exception', {}).get('description') or p}")
            elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(f"console.{p['type']}: {[a.get('value', a.get('description')) for a in p['args']]}")
            elif method == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"log: {p['entry'].get('text')} ({p['entry'].get('url', '')})")
        return out
