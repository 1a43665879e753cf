"""Seeing a run: MuJoCo renders to MP4 and GIF, and a self-contained 3-D viewer in the browser.

Rooms (none is imported here, so ``import sipfbm.viz`` imports nothing heavy):

* :mod:`sipfbm.viz.deps` -- :class:`~sipfbm.viz.deps.VizError` and the lazy imports of the
  optional ``[viz]`` extra (``mujoco``, ``imageio-ffmpeg``, ``Pillow``): a missing one raises
  :class:`~sipfbm.viz.deps.MissingVizPackage` (a ``VizError`` and a ``MissingExtraError``) with a one-line hint.
* :mod:`sipfbm.viz.frames` -- :class:`~sipfbm.viz.frames.Animation`: a run resampled at the
  frame rate (poses, signals, knocks, the stop event) and :func:`~sipfbm.viz.frames.rig_points`,
  the rig's joints in 3-D from the full coordinates.
* :mod:`sipfbm.viz.render` -- :class:`~sipfbm.viz.render.RigRenderer`: MuJoCo's offscreen
  renderer (EGL, OSMesa as a fallback) posing the exported MJCF, and the camera's projection.
* :mod:`sipfbm.viz.overlay` -- time, tilt, torques, knocks and the stop event drawn on a frame.
* :mod:`sipfbm.viz.video` -- MP4 (imageio-ffmpeg) and GIF (Pillow), written all or nothing.
* :mod:`sipfbm.viz.viewer` -- the HTML viewer (three.js inlined; works offline) and the
  format of its frames, which a live stream can send as well.
* :mod:`sipfbm.viz.animate` -- :func:`~sipfbm.viz.animate.animate`, behind ``sipfbm animate``.
"""
