"""What is written on a video frame: time, tilt, torques, knocks and the stop event.

Drawn with Pillow on the rendered image:

* top left: run time and playback speed, the tilt (deg) and both torques (N m);
* a strip along the bottom: the tilt over the whole run (knocks shaded orange, the
  stop event a red line) with a cursor at the frame's time;
* during a knock: ``KNOCK Fx, Fy N`` and an arrow at the point where it acts, drawn
  in the force's direction (projected with the camera);
* from the stop event on: a red banner with the run's status and message.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from sipfbm.viz.deps import require
from sipfbm.viz.frames import Animation, rig_points

#: Colours (RGB) of the overlay.
TEXT, SHADE, KNOCK, STOP, TRACE = (20, 20, 25), (255, 255, 255), (240, 140, 0), (200, 30, 30), (30, 80, 170)
#: The overlay's colours that may first appear after the first frame (for a GIF's palette).
SWATCH = (KNOCK, STOP, (255, 255, 255))
#: Height of the tilt strip as a fraction of the image height.
STRIP = 0.16


@lru_cache(maxsize=8)
def _font(size: int):
    image_font = require("PIL.ImageFont", "the video overlay")
    try:
        return image_font.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType
        return image_font.load_default()


def _strip_box(width: int, height: int) -> tuple[int, int, int, int]:
    h = int(STRIP * height)
    return 8, height - h - 6, width - 8, height - 6


class Overlay:
    """Draws the overlay of each frame of an :class:`~sipfbm.viz.frames.Animation`.

    Parameters
    ----------
    anim : Animation
        What the frames show.
    width, height : int
        Frame size, pixels.
    project : callable or None
        ``project(points (..., 3)) -> pixels (..., 2)``: the camera's projection, for the
        knock arrow (None: no arrow).
    """

    def __init__(self, anim: Animation, width: int, height: int, project=None) -> None:
        self.anim, self.width, self.height, self.project = anim, width, height, project
        self._pil = require("PIL.Image", "the video overlay")
        self._draw = require("PIL.ImageDraw", "the video overlay")
        self._size = max(10, round(height / 30))
        self._trace = self._trace_points()

    def _trace_points(self) -> list[tuple[float, float]]:
        x0, y0, x1, y1 = _strip_box(self.width, self.height)
        t, tilt = self.anim.t_run, np.degrees(self.anim.signals["tilt"])
        self._t0, self._t1 = float(t[0]), float(max(t[-1], t[0] + 1e-9))
        self._top = float(max(np.nanmax(tilt) if np.isfinite(tilt).any() else 1.0, 1.0))
        n = max(2, x1 - x0)
        ts = np.linspace(self._t0, self._t1, n)
        ys = np.interp(ts, t, np.nan_to_num(tilt, nan=0.0))
        return [(self._x(a), y1 - 3 - (y1 - y0 - 6) * v / self._top) for a, v in zip(ts, ys)]

    def _x(self, t: float) -> float:
        x0, _, x1, _ = _strip_box(self.width, self.height)
        return x0 + (x1 - x0) * (t - self._t0) / (self._t1 - self._t0)

    def draw(self, frame: np.ndarray, k: int) -> np.ndarray:
        """``frame`` (the render of frame ``k``) with the overlay drawn on it.

        Parameters
        ----------
        frame : numpy.ndarray, shape (height, width, 3), uint8
            The rendered image.
        k : int
            Frame index in the animation.

        Returns
        -------
        numpy.ndarray, shape (height, width, 3), uint8
        """
        img = self._pil.fromarray(frame)
        d = self._draw.Draw(img, "RGBA")
        a, f = self.anim, _font(self._size)
        lines = [f"t = {a.t[k]:7.3f} s" + ("" if a.speed == 1 else f"   (x{a.speed:g})"),
                 f"tilt {math.degrees(a.tilt[k]):6.2f} deg",
                 f"tau1 {a.tau[k, 0]:+.4f} N m", f"tau2 {a.tau[k, 1]:+.4f} N m"]
        pad = self._size // 2
        d.rectangle((4, 4, 4 + 15 * self._size, 8 + len(lines) * (self._size + 4)), fill=SHADE + (170,))
        for i, line in enumerate(lines):
            d.text((4 + pad, 6 + i * (self._size + 4)), line, fill=TEXT, font=f)
        self._draw_strip(d, a.t[k])
        knock = a.knock_at(k)
        if knock is not None:
            self._draw_knock(d, knock, k, f)
        if a.stopped_at(k):
            text = f"STOPPED ({a.status}) at {a.t_event:.3f} s" + (f": {a.message}" if a.message else "")
            y = self.height // 2 - self._size
            d.rectangle((0, y - 4, self.width, y + self._size + 8), fill=STOP + (210,))
            d.text((8, y), text[:120], fill=(255, 255, 255), font=f)
        return np.asarray(img)

    def _draw_strip(self, d, t: float) -> None:
        x0, y0, x1, y1 = _strip_box(self.width, self.height)
        d.rectangle((x0, y0, x1, y1), fill=SHADE + (170,))
        for kn in self.anim.knocks:
            xa, xb = self._x(kn["t"]), self._x(kn["t"] + kn["duration"])
            d.rectangle((xa, y0, max(xb, xa + 2), y1), fill=KNOCK + (150,))
        if self.anim.t_event is not None:
            xe = self._x(self.anim.t_event)
            d.line((xe, y0, xe, y1), fill=STOP, width=2)
        d.line(self._trace, fill=TRACE, width=2)
        d.text((x0 + 4, y0 + 2), f"tilt, deg (max {self._top:.1f})", fill=TEXT, font=_font(max(9, self._size * 3 // 4)))
        xc = self._x(min(max(t, self._t0), self._t1))
        d.line((xc, y0, xc, y1), fill=TEXT, width=1)

    def _draw_knock(self, d, knock: dict, k: int, f) -> None:
        fx, fy = knock["force"]
        x = self.width - 15 * self._size
        d.rectangle((x - 6, 4, self.width - 4, 10 + self._size), fill=SHADE + (200,))
        d.text((x, 6), f"KNOCK {fx:+.2f}, {fy:+.2f} N", fill=KNOCK, font=f)
        if self.project is None or math.hypot(fx, fy) == 0:
            return
        pts = rig_points(self.anim.rho[k], self.anim.params)
        base, tip = pts[2], pts[6]
        arm = knock["arm"] if knock["arm"] is not None else 2 * self.anim.params.lcp
        at = base + (tip - base) * (arm / max(2 * self.anim.params.lcp, 1e-9))
        unit = np.array([fx, fy, 0.0]) / math.hypot(fx, fy)
        tail = at - 0.12 * unit  # the arrow pushes at the point: it ends there
        (ut, vt), (ua, va) = self.project(np.stack([tail, at]))
        d.line((ut, vt, ua, va), fill=KNOCK, width=4)
        ang = math.atan2(va - vt, ua - ut)
        for s in (+1, -1):
            d.line((ua, va, ua - 12 * math.cos(ang + s * 0.5), va - 12 * math.sin(ang + s * 0.5)), fill=KNOCK, width=4)
