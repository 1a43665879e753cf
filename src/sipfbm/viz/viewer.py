"""The browser viewer: one self-contained HTML file (three.js inlined), working offline.

The page (``assets/viewer.html``, ``assets/viewer.js``) shows the rig in 3-D with an
orbit camera (drag to turn, wheel to zoom, right-drag to pan), play/pause (space),
speed, a time slider, and plots of the tilt, the torques and the base path that follow
the slider; knocks are shaded on the plots and drawn as an arrow while they act; the
stop event is a red line and a banner.

Frames: one format for the file and for a live stream
-----------------------------------------------------
The page draws what it is given and computes no kinematics. Its data is a *batch*
(:func:`frame_batch`), a JSON object with, for ``n`` samples:

===========  ==========  ====================================================
key          shape       what
===========  ==========  ====================================================
``t``        n           time, s
``points``   n * 7 * 3   :func:`~sipfbm.viz.frames.rig_points` flattened, m
``tilt``     n           tilt, deg
``tau``      n * 2       tau1, tau2, N m
``base``     n * 2       xb, yb, m
``knocks``   list        (optional) ``{t, duration, force, arm}``, s, N, m
``t_event``  number      (optional) time of the stop event, s
``status``   str         (optional) ``"completed"``, ``"fell"``, ``"stopped"``, ...
``message``  str         (optional) what stopped the run
===========  ==========  ====================================================

The file embeds one batch (the whole run) beside ``rig`` (``L``, ``h`` = 2 lcp,
``floor_z``; m), ``title``, ``description`` and ``speed``. Opened as
``viewer.html?live=ws://127.0.0.1:PORT/PATH`` (or with ``live = {"url": ...}`` in the
embedded data, :func:`viewer_html` ``live_url``), the page also connects to that
WebSocket and appends every message, each one batch in the same format (a few samples
at a time, e.g. 30 messages/s), following the newest unless "follow live" is unticked.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import numpy as np

from sipfbm.core.outputs import dumps
from sipfbm.core.params import Parameters
from sipfbm.viz.frames import Animation, rig_points


def _asset(name: str) -> str:
    return resources.files(__package__).joinpath("assets", name).read_text(encoding="utf-8")


def frame_batch(t: np.ndarray, rho: np.ndarray, tilt: np.ndarray, tau: np.ndarray, base: np.ndarray,
                params: Parameters) -> dict[str, Any]:
    """Samples of a run as one batch of the viewer's frames (module docstring); JSON-ready.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Time, s.
    rho : numpy.ndarray, shape (n, 6)
        Full coordinates ``[q1, beta1, phi, theta, q2, beta2]``, rad.
    tilt : numpy.ndarray, shape (n,)
        Tilt, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques, N m.
    base : numpy.ndarray, shape (n, 2)
        Pendulum base, m.
    params : Parameters
        The rig (for the points).

    Returns
    -------
    dict
        ``t``, ``points``, ``tilt``, ``tau``, ``base`` as flat lists of numbers (rounded
        to 10 um, 1 mdeg, 1e-6 N m; NaN becomes null).
    """
    pts = rig_points(np.asarray(rho, float).reshape(-1, 6), params)
    return {"t": np.round(np.asarray(t, float), 6).tolist(),
            "points": np.round(pts, 5).ravel().tolist(),
            "tilt": np.round(np.degrees(np.asarray(tilt, float)), 3).tolist(),
            "tau": np.round(np.asarray(tau, float), 6).ravel().tolist(),
            "base": np.round(np.asarray(base, float), 6).ravel().tolist()}


def viewer_data(anim: Animation, *, title: str = "", speed: float = 1.0,
                live_url: str | None = None) -> dict[str, Any]:
    """The data the page embeds: the whole run as one batch, the rig, the title and the speed.

    Parameters
    ----------
    anim : Animation
        The run, sampled at the poses to embed.
    title : str
        Shown as the page's title.
    speed : float
        Initial playback speed (run seconds per second).
    live_url : str, optional
        A WebSocket the page connects to for more batches (see the module docstring).

    Returns
    -------
    dict
    """
    from sipfbm.export.mjcf import FLOOR_Z

    data = frame_batch(anim.t, anim.rho, anim.tilt, anim.tau, anim.base, anim.params)
    data.update(knocks=[dict(kn, force=list(kn["force"])) for kn in anim.knocks], t_event=anim.t_event,
                status=anim.status, message=anim.message, title=title,
                description=f"{len(anim)} poses, {anim.t[0]:.3f} to {anim.t[-1]:.3f} s, status {anim.status}",
                speed=float(speed),
                rig={"L": anim.params.L, "h": 2 * anim.params.lcp, "floor_z": FLOOR_Z})
    if live_url:
        data["live"] = {"url": live_url}
    return data


def _page(data: dict[str, Any], title: str) -> str:
    """The page with ``data`` embedded and three.js and viewer.js inlined."""
    import html

    text = dumps(data, separators=(",", ":")).replace("</", "<\\/")  # never close the <script> element early
    page = _asset("viewer.html")
    for marker, value in (("__TITLE__", html.escape(title or "sipfbm run")), ("__DATA__", text),
                          ("/*THREE*/", _asset("three.min.js")), ("/*VIEWER*/", _asset("viewer.js"))):
        head, _, tail = page.partition(marker)
        page = head + value + tail
    return page


def viewer_html(anim: Animation, *, title: str = "", speed: float = 1.0, live_url: str | None = None) -> str:
    """The self-contained viewer page of a run (no network needed to view it).

    Parameters
    ----------
    anim : Animation
        The run (typically at 100 poses per second of run time).
    title : str
        The page's title.
    speed : float
        Initial playback speed.
    live_url : str, optional
        A WebSocket to take further frames from (module docstring).

    Returns
    -------
    str
        The HTML document.
    """
    return _page(viewer_data(anim, title=title, speed=speed, live_url=live_url), title)


def live_viewer_html(params: Parameters, *, url: str, title: str = "live") -> str:
    """The viewer with no frames yet, taking all of them from the WebSocket ``url`` (module docstring).

    Parameters
    ----------
    params : Parameters
        The rig (link length and pendulum length, for the scene).
    url : str
        ``ws://127.0.0.1:PORT/PATH`` sending batches of :func:`frame_batch`.
    title : str
        The page's title.

    Returns
    -------
    str
        The HTML document.
    """
    from sipfbm.export.mjcf import FLOOR_Z

    data = {"t": [], "points": [], "tilt": [], "tau": [], "base": [], "knocks": [], "t_event": None,
            "status": "", "message": "", "title": title, "description": f"live from {url}", "speed": 1.0,
            "rig": {"L": params.L, "h": 2 * params.lcp, "floor_z": FLOOR_Z}, "live": {"url": url}}
    return _page(data, title)
