"""MuJoCo's offscreen renderer posing the exported MJCF (:mod:`sipfbm.export.mjcf`).

Nothing is simulated: each frame sets ``qpos`` from the full coordinates
``rho = [q1, beta1, phi, theta, q2, beta2]`` (the MJCF's joints of the same names)
and calls ``mj_forward``, so MuJoCo only places the bodies.

OpenGL without a display
------------------------
MuJoCo picks its OpenGL back end from ``MUJOCO_GL`` when ``mujoco`` is first
imported. :func:`choose_backend` keeps a value the user set; otherwise it tries
EGL (headless; Mesa's software rasterizer where there is no GPU) and then OSMesa,
each in a short child process (a failed attempt cannot be undone in this one), and
sets ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` to the first that renders. If
``mujoco`` was imported already (with its default, GLFW, which needs a display) but
PyOpenGL was not, its renderer is pointed at the chosen back end's context.

Camera model
------------
:meth:`RigRenderer.project` maps world points to pixels with MuJoCo's pinhole
camera: a camera at ``cam_xpos`` with axes ``cam_xmat`` (x right, y up, looking
along -z) and vertical field of view ``fovy`` gives, for a point ``p`` with
``c = cam_xmat^T (p - cam_xpos)``,

.. math::  u = W/2 + f c_x / (-c_z), \\qquad v = H/2 - f c_y / (-c_z), \\qquad f = \\frac{H/2}{\\tan(fovy/2)}

(pixels from the top-left corner, ``v`` down).
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.children import preexec
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.viz.deps import VizError, check_installed, require

#: Back ends tried, in order, when ``MUJOCO_GL`` is not set.
BACKENDS = ("egl", "osmesa")
#: Largest image (the MJCF's offscreen buffer), pixels.
MAX_WIDTH, MAX_HEIGHT = 1920, 1080
_PROBE = ("import mujoco\n"
          "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
          "r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render()\n")
_chosen: str | None = None


def _works(backend: str) -> bool:
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60,
                              preexec_fn=preexec())
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def _switch_context(backend: str) -> None:
    """Point an already imported mujoco's renderer at ``backend``'s GL context (its choice is made at import)."""
    import importlib

    context = importlib.import_module(f"mujoco.{backend}").GLContext
    for name in ("mujoco.rendering.classic.gl_context", "mujoco.gl_context"):
        module = sys.modules.get(name)
        if module is not None:
            module.GLContext = context


def choose_backend() -> str:
    """The OpenGL back end MuJoCo will render with here; sets ``MUJOCO_GL`` if it was not set.

    Returns
    -------
    str
        ``"egl"``, ``"osmesa"`` or the user's ``MUJOCO_GL``.

    Raises
    ------
    MissingVizPackage
        ``mujoco`` is not installed (a :class:`VizError`).
    VizError
        No back end renders here (the message says what to install), or ``mujoco`` was
        imported before without ``MUJOCO_GL`` (it then wants a display).
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    check_installed("mujoco", "rendering")  # else every back end's probe fails, as if none worked
    if os.environ.get("MUJOCO_GL"):
        _chosen = os.environ["MUJOCO_GL"]
        return _chosen
    late = "mujoco" in sys.modules  # imported already, with MuJoCo's default (GLFW, which needs a display)
    if late and "OpenGL" in sys.modules:
        raise VizError("mujoco and PyOpenGL were imported before MUJOCO_GL was set: set MUJOCO_GL=egl "
                       "(or osmesa) before importing them to render without a display")
    for backend in BACKENDS:
        if _works(backend):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            if late:
                _switch_context(backend)
            _chosen = backend
            return backend
    raise VizError("no OpenGL renderer works here: MuJoCo needs EGL (libegl1 and a Mesa driver, "
                   "e.g. apt-get install libegl1 libegl-mesa0) or OSMesa (apt-get install libosmesa6)")


class RigRenderer:
    """Offscreen renders of the rig in poses ``rho``, with the camera's projection.

    Use as a context manager (it frees the OpenGL context on exit) or call :meth:`close`.

    Parameters
    ----------
    params : Parameters, optional
        The rig (default Table 1).
    width, height : int
        Image size, pixels (at most 1920 x 1080).
    camera : str
        A camera of the MJCF: ``"rig"`` (front, three-quarter view) or ``"top"``.

    Raises
    ------
    VizError
        ``mujoco`` is not installed (:class:`~sipfbm.viz.deps.MissingVizPackage`, also a
        ``MissingExtraError``), or no OpenGL back end works (see :func:`choose_backend`).
    SettingsError
        A size out of range or an unknown camera.
    """

    def __init__(self, params: Parameters | None = None, *, width: int = 640, height: int = 480,
                 camera: str = "rig") -> None:
        from sipfbm.export.mjcf import CAMERA_NAMES, JOINT_NAMES, mjcf

        if not (isinstance(width, int) and isinstance(height, int) and 16 <= width <= MAX_WIDTH
                and 16 <= height <= MAX_HEIGHT):
            raise SettingsError(f"the image size must be from 16 x 16 to {MAX_WIDTH} x {MAX_HEIGHT} pixels, "
                                f"got {width!r} x {height!r}", ("size",))
        if camera not in CAMERA_NAMES:
            raise SettingsError(f"unknown camera {camera!r} (the MJCF has {', '.join(CAMERA_NAMES)})", ("camera",))
        self.params = Parameters() if params is None else params
        self.backend = choose_backend()
        self._mj = require("mujoco", "rendering")
        self.model = self._mj.MjModel.from_xml_string(mjcf(self.params))
        self.data = self._mj.MjData(self.model)
        self.width, self.height, self.camera = width, height, camera
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in JOINT_NAMES])
        assert JOINT_NAMES == S.RHO_NAMES
        try:
            self._renderer = self._mj.Renderer(self.model, height, width)
        except Exception as exc:  # mujoco raises plain Exceptions (FatalError, RuntimeError) for GL failures
            raise VizError(f"MuJoCo cannot render with MUJOCO_GL={self.backend}: {exc}") from None
        self._seg = False

    def __enter__(self) -> "RigRenderer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Free the renderer's OpenGL context (idempotent)."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    def pose(self, rho: np.ndarray) -> None:
        """Place the bodies at ``rho`` (``qpos`` and ``mj_forward``; nothing is integrated).

        Parameters
        ----------
        rho : numpy.ndarray, shape (6,)
            ``[q1, beta1, phi, theta, q2, beta2]``, rad.
        """
        self.data.qpos[self._qadr] = rho
        self._mj.mj_forward(self.model, self.data)

    def render(self, rho: np.ndarray, *, segmentation: bool = False) -> np.ndarray:
        """An image of the rig at ``rho``.

        Parameters
        ----------
        rho : numpy.ndarray, shape (6,)
            ``[q1, beta1, phi, theta, q2, beta2]``, rad.
        segmentation : bool
            Return the id of the geom seen at each pixel instead of colours (-1: none).

        Returns
        -------
        numpy.ndarray
            ``(height, width, 3)`` uint8 RGB, or ``(height, width)`` int32 geom ids.
        """
        self.pose(rho)
        if segmentation != self._seg:
            (self._renderer.enable_segmentation_rendering if segmentation
             else self._renderer.disable_segmentation_rendering)()
            self._seg = segmentation
        self._renderer.update_scene(self.data, camera=self.camera)
        img = self._renderer.render()
        if segmentation:
            ids, kinds = img[..., 0], img[..., 1]
            return np.where(kinds == int(self._mj.mjtObj.mjOBJ_GEOM), ids, -1).astype(np.int32)
        return img

    def geom_id(self, name: str) -> int:
        """MuJoCo's id of the geom ``name`` (e.g. ``"pendulum_tip_geom"``), for :meth:`render` segmentation.

        Parameters
        ----------
        name : str
            A geom of the MJCF.
        """
        return int(self.model.geom(name).id)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` of world points in the current camera (module docstring).

        Parameters
        ----------
        points : numpy.ndarray, shape (..., 3)
            Points in Sigma_0, m.

        Returns
        -------
        numpy.ndarray, shape (..., 2)
            ``u`` (right) and ``v`` (down) from the image's top-left corner, pixels.
        """
        cam = self.model.camera(self.camera).id
        self._mj.mj_kinematics(self.model, self.data)  # fixed cameras: placed by the kinematics alone
        pos, rot = self.data.cam_xpos[cam], self.data.cam_xmat[cam].reshape(3, 3)
        c = (np.asarray(points, float) - pos) @ rot  # = rot^T (p - pos) per point
        f = 0.5 * self.height / np.tan(np.radians(self.model.cam_fovy[cam]) / 2)
        depth = -c[..., 2]
        return np.stack([self.width / 2 + f * c[..., 0] / depth, self.height / 2 - f * c[..., 1] / depth], -1)
