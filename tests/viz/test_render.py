"""sipfbm.viz.render: MuJoCo's pixels of the pendulum tip and base land where the kinematics and the camera put them.

The poses come from sipfbm (``SIPFBM.full_coordinates``) and the 3-D points from
:func:`sipfbm.viz.frames.rig_points`, i.e. the five-bar kinematics; MuJoCo places the
bodies from the same ``rho`` through the exported MJCF. A segmentation render gives the
pixels of each geom; the centroid of the tip's sphere and of the universal joint's
sphere must sit on the projection of the kinematic points through the camera's
pinhole model: within 1.5 pixels for the tip (measured: up to 0.8; a sphere's image
is not centred exactly on its projected centre, and its edge pixels are antialiased),
and for the joint's sphere (drawn without the rod and links that meet there). One degree of tilt moves the tip
by about 3.5 pixels here, so a wrong joint or sign would show.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the [viz] extra (mujoco) is not installed")

import sipfbm  # noqa: E402
from sipfbm.export.mjcf import mjcf  # noqa: E402
from sipfbm.viz.deps import VizError  # noqa: E402
from sipfbm.viz.frames import rig_points  # noqa: E402
from sipfbm.viz.render import RigRenderer, choose_backend  # noqa: E402

MODEL = sipfbm.SIPFBM()
DOCS = Path(__file__).resolve().parents[2] / "docs"
#: Known states z = [q1, phi, theta, q2, rates] (deg for the angles): upright, tilted, and a moved base.
STATES_DEG = [(0, 0, 0, 90), (0, 12, -8, 90), (10, -20, 15, 70), (-12, 25, 25, 105), (5, 0, -30, 80)]


@pytest.fixture(scope="module")
def renderer():
    try:
        choose_backend()
    except VizError as exc:
        pytest.skip(f"no OpenGL back end for MuJoCo here: {exc}")
    with RigRenderer(width=640, height=480) as r:
        yield r


def _rho(deg) -> np.ndarray:
    z = np.r_[np.radians(deg), np.zeros(4)]
    return MODEL.full_coordinates(z)[:6]


@pytest.mark.parametrize("deg", STATES_DEG, ids=[str(s) for s in STATES_DEG])
def test_tip_and_base_pixels_match_the_kinematics(renderer, deg):
    rho = _rho(deg)
    pts = rig_points(rho, MODEL.params)
    seg = renderer.render(rho, segmentation=True)
    # the joint's sphere without the rod and the links that meet there, which may hide part of it
    # (a geom whose alpha is 0 is not drawn)
    rgba = renderer.model.geom_rgba.copy()
    for name in ("pendulum_geom", "link2_geom", "link3_geom"):
        renderer.model.geom_rgba[renderer.geom_id(name), 3] = 0
    seg_joint = renderer.render(rho, segmentation=True)
    renderer.model.geom_rgba[:] = rgba
    for geom, point, tol, image in (("pendulum_tip_geom", pts[6], 1.5, seg), ("ujoint_geom", pts[2], 1.5, seg_joint)):
        vs, us = np.nonzero(image == renderer.geom_id(geom))
        assert len(us) > 40, f"{geom} is not in view at {deg}"
        seen = np.array([us.mean() + 0.5, vs.mean() + 0.5])  # pixel i covers [i, i + 1)
        assert np.linalg.norm(seen - renderer.project(point)) < tol, (geom, seen, renderer.project(point))


def test_colour_frame_shows_the_rig(renderer):
    rho = _rho((0, 12, -8, 90))
    img = renderer.render(rho)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    u, v = np.round(renderer.project(rig_points(rho, MODEL.params)[6])).astype(int)
    assert img[v, u].max() < 90, f"the tip's pixel {img[v, u]} is not the dark tip"
    red = (img[..., 0] > 150) & (img[..., 1] < 90) & (img[..., 2] < 90)
    assert red.sum() > 500, "no red pendulum rod in the frame"
    if os.environ.get("SIPFBM_DOCS_SCREENSHOTS"):
        from PIL import Image

        Image.fromarray(img).save(DOCS / "viz-render.png", optimize=True)


def test_a_pose_moves_the_pixels(renderer):
    a = renderer.render(_rho((0, 0, 0, 90)))
    b = renderer.render(_rho((0, 20, 0, 90)))
    assert (np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 40).sum() > 300


def test_visual_export_has_the_same_physics():
    """Floor, cameras, light and colours add no mass, inertia or motion: a free fall is identical to the bit."""
    full, bare = (mujoco.MjModel.from_xml_string(mjcf(visual=v)) for v in (True, False))
    for name in ("body_mass", "body_inertia", "body_ipos", "body_pos", "jnt_axis", "dof_armature"):
        np.testing.assert_array_equal(getattr(full, name), getattr(bare, name), err_msg=name)
    runs = []
    for m in (full, bare):
        d = mujoco.MjData(m)
        d.qpos[m.joint("phi").qposadr[0]] = math.radians(5)
        for _ in range(300):
            mujoco.mj_step(m, d)
        runs.append(d.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_bad_size_and_camera_are_refused(renderer):
    with pytest.raises(ValueError, match="size"):
        RigRenderer(width=4000, height=480)
    with pytest.raises(ValueError, match="camera"):
        RigRenderer(camera="side")
