"""sipfbm.viz.frames: the rig's points against the five-bar kinematics, and the frame times of a video."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.sim.trajectory import Trajectory
from sipfbm.viz.frames import KNOCK_SHOWN, Animation, rig_points

MODEL = sipfbm.SIPFBM()
P = MODEL.params


def _states(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = np.zeros((n, 8))
    z[:, 0] = rng.uniform(-0.3, 0.3, n)
    z[:, 3] = np.pi / 2 + rng.uniform(-0.3, 0.3, n)
    z[:, 1:3] = rng.uniform(-0.5, 0.5, (n, 2))
    return z


def test_points_follow_the_kinematics():
    z = _states(50)
    rho = MODEL.full_coordinates(z)[:, :6]
    pts = rig_points(rho, P)
    xb, yb = kinematics.direct(z[:, 0], z[:, 3], P)
    np.testing.assert_allclose(pts[:, 2, :2], np.c_[xb, yb], atol=1e-12)   # B: the pendulum base
    np.testing.assert_allclose(pts[:, 5], pts[:, 2], atol=1e-12)           # the loop is closed: B3 = B
    np.testing.assert_allclose(pts[:, 4], [[2 * P.L, 0, 0]] * 50, atol=0)  # D
    for a, b in ((0, 1), (1, 2), (4, 3), (3, 5)):
        np.testing.assert_allclose(np.linalg.norm(pts[:, b] - pts[:, a], axis=1), P.L, rtol=1e-12)
    axis = pts[:, 6] - pts[:, 2]
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 2 * P.lcp, rtol=1e-12)
    # the tilt about the vertical: cos = cos(phi) cos(theta) (the pendulum frame Rz Rx(phi) Ry(theta))
    np.testing.assert_allclose(axis[:, 2] / (2 * P.lcp), np.cos(z[:, 1]) * np.cos(z[:, 2]), rtol=1e-12)


def _traj(t_final=2.0, dt=1e-3, **kw) -> Trajectory:
    t = np.arange(0, t_final + dt / 2, dt)
    z = np.tile([0.0, 0.01, 0.0, np.pi / 2, 0, 0, 0, 0], (len(t), 1))
    return Trajectory(t=t, z=z, tau=np.zeros((len(t), 2)), model=MODEL, **kw)


@pytest.mark.parametrize("fps, speed, hold, expected", [(30, 1.0, 0.0, 61), (30, 0.5, 0.0, 121),
                                                        (25, 2.0, 1.0, 26 + 25), (30, 1.0, 1.0, 91)])
def test_frame_count_and_times(fps, speed, hold, expected):
    anim = Animation.from_trajectory(_traj(), P, fps=fps, speed=speed, hold=hold)
    assert len(anim) == expected
    n_play = expected - round(hold * fps)
    np.testing.assert_allclose(anim.t[:n_play], np.arange(n_play) * speed / fps, atol=1e-12)
    assert np.all(anim.t[n_play:] == 2.0)  # the hold shows the last sample
    assert anim.duration == pytest.approx(expected / fps)


def test_knocks_and_stop_event_are_marked():
    meta = {"knocks": [{"t": 0.5, "duration": 0.02, "force": [0.3, 0.0], "arm": None}]}
    anim = Animation.from_trajectory(_traj(t_final=1.0, status="fell", t_event=1.0, meta=meta), P, fps=30,
                                     hold=0.0)
    marked = [k for k in range(len(anim)) if anim.knock_at(k)]
    assert anim.t[marked[0]] >= 0.5 and abs(anim.t[marked[0]] - 0.5) < 1 / 30
    assert len(marked) == pytest.approx(KNOCK_SHOWN * 30, abs=1)  # a 20 ms knock stays on screen 0.3 s
    assert [anim.stopped_at(k) for k in range(len(anim))].index(True) == len(anim) - 1


def test_rows_that_cannot_be_assembled_keep_the_last_pose():
    traj = _traj(t_final=0.01)
    beta = traj.beta.copy()
    beta[3:6] = np.nan
    traj = Trajectory(t=traj.t, z=traj.z, tau=traj.tau, beta=beta, base=traj.base, energy=traj.energy,
                      closure=traj.closure)
    anim = Animation.from_trajectory(traj, P, fps=200, hold=0)  # frames at samples 0, 5, 10
    assert np.all(np.isfinite(anim.rho))
    np.testing.assert_array_equal(anim.rho[1, [1, 5]], traj.beta[2])  # sample 5 shows sample 2's pose


@pytest.mark.parametrize("kw", [{"fps": 0}, {"fps": math.nan}, {"speed": 0.0}, {"speed": -1}, {"hold": -1},
                                {"speed": 1e-3, "fps": 240}])
def test_bad_settings_are_refused(kw):
    with pytest.raises(SettingsError):
        Animation.from_trajectory(_traj(t_final=1000.0, dt=1.0), P, **kw)


def test_no_pose_at_all_is_refused():
    traj = _traj(t_final=0.005)
    traj = Trajectory(t=traj.t, z=traj.z, tau=traj.tau, beta=traj.beta * np.nan, base=traj.base,
                      energy=traj.energy, closure=traj.closure)
    with pytest.raises(StateError, match="no sample"):
        Animation.from_trajectory(traj, P)


def test_importing_sipfbm_and_viz_imports_no_heavy_package():
    code = ("import sys, sipfbm, sipfbm.viz, sipfbm.viz.animate, sipfbm.viz.viewer, sipfbm.viz.frames\n"
            "heavy = [m for m in ('mujoco', 'matplotlib', 'imageio_ffmpeg', 'imageio', 'PIL') if m in sys.modules]\n"
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)
