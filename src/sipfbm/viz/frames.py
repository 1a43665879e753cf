"""A run resampled for display: the poses, signals, knocks and stop event at each frame.

Frame ``k`` shows the run at time ``t0 + k speed / fps`` (real time for ``speed = 1``),
the last recorded sample at or before that time (a 1 kHz run shown at 30 frames/s is
never more than one sample, 1 ms, off; no interpolation, so every pose shown is a
state of the run). After the end the last frame is held for ``hold`` seconds of video,
so a stop (a fall, a singularity) stays on screen.

Points of the rig (:func:`rig_points`), in the base frame Sigma_0 (m, z up, the links
in the plane z = 0):

=====  ========  ==================================================
index  name      what
=====  ========  ==================================================
0      A         joint of link 1 (motor 1), (0, 0, 0)
1      C1        elbow of the left leg (tip of link 1)
2      B         pendulum base (tip of link 2)
3      C2        elbow of the right leg (tip of link 4)
4      D         joint of link 4 (motor 2), (2 L, 0, 0)
5      B3        tip of link 3 (equals B when the loop is closed)
6      P         pendulum tip, ``B + 2 lcp Rz(q1 + beta1) Rx(phi) Ry(theta) e_z``
=====  ========  ==================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.core.params import Parameters

#: Names of the rows of :func:`rig_points`.
POINT_NAMES = ("A", "C1", "B", "C2", "D", "B3", "P")
#: Fastest and slowest playback accepted (``speed``), times real time.
SPEED_MIN, SPEED_MAX = 1e-3, 1e3
#: Shortest time a knock is marked on a video, s of video.
KNOCK_SHOWN = 0.3
#: Most frames one animation may have (an hour at 30 frames/s).
MAX_FRAMES = 108_000


def rig_points(rho: np.ndarray, params: Parameters) -> np.ndarray:
    """The rig's joints and the pendulum tip in 3-D from the full coordinates (table above).

    Parameters
    ----------
    rho : numpy.ndarray, shape (6,) or (n, 6)
        Full coordinates ``[q1, beta1, phi, theta, q2, beta2]``, rad (see :mod:`sipfbm.core.state`).
    params : Parameters
        Uses ``L`` and ``lcp``, m.

    Returns
    -------
    numpy.ndarray, shape (7, 3) or (n, 7, 3)
        Points ``A, C1, B, C2, D, B3, P`` in Sigma_0, m.
    """
    rho = np.asarray(rho, dtype=float)
    q1, b1, phi, th, q2, b2 = (rho[..., i] for i in range(S.N_RHO))
    L, h = params.L, 2 * params.lcp
    zero = np.zeros_like(q1)
    a = q1 + b1
    c1 = np.stack([L * np.cos(q1), L * np.sin(q1), zero], -1)
    b = c1 + np.stack([L * np.cos(a), L * np.sin(a), zero], -1)
    d = np.stack([zero + 2 * L, zero, zero], -1)
    c2 = d + np.stack([L * np.cos(q2), L * np.sin(q2), zero], -1)
    b3 = c2 + np.stack([L * np.cos(q2 + b2), L * np.sin(q2 + b2), zero], -1)
    # Rz(a) Rx(phi) Ry(theta) e_z = Rz(a) (sin th, -sin phi cos th, cos phi cos th)
    ux, uy, uz = np.sin(th), -np.sin(phi) * np.cos(th), np.cos(phi) * np.cos(th)
    axis = np.stack([np.cos(a) * ux - np.sin(a) * uy, np.sin(a) * ux + np.cos(a) * uy, uz], -1)
    return np.stack([np.zeros_like(b), c1, b, c2, d, b3, b + h * axis], -2)


def _knocks(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The knocks of ``meta["knocks"]`` as dicts with t, duration, force (a malformed entry is an error)."""
    out = []
    for kn in meta.get("knocks") or []:
        try:
            t, dur = float(kn["t"]), float(kn["duration"])
            fx, fy = (float(f) for f in kn["force"])
        except (KeyError, TypeError, ValueError):
            raise StateError(f"the run's knocks are not (t, duration, force) entries: {kn!r}") from None
        out.append({"t": t, "duration": dur, "force": (fx, fy), "arm": kn.get("arm")})
    return out


def _forward_fill(rows: np.ndarray) -> np.ndarray:
    """Each row with a non-finite entry replaced by the last fully finite row before it (or the first after)."""
    ok = np.all(np.isfinite(rows), axis=1)
    if not ok.any():
        raise StateError("the run has no sample whose pose can be assembled (every row is NaN)")
    idx = np.where(ok, np.arange(len(rows)), 0)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(ok))
    idx[: first] = first
    return rows[idx]


@dataclass
class Animation:
    """A run at the frames of a video: what each frame shows.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Run time shown by each frame, s.
    rho : numpy.ndarray, shape (n, 6)
        Full coordinates of each frame, rad (the pose MuJoCo is given).
    tilt : numpy.ndarray, shape (n,)
        Pendulum tilt ``max(|phi|, |theta|)``, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques tau1, tau2, N m.
    base : numpy.ndarray, shape (n, 2)
        Pendulum base (xb, yb), m.
    params : Parameters
        The rig (link length, pendulum length).
    fps : float
        Frames per second of video.
    speed : float
        Run seconds per video second (1 = real time, 0.25 = four times slower).
    knocks : list of dict
        Knocks of the run: ``t``, ``duration`` (s), ``force`` (N), ``arm`` (m or None).
    status : str
        The run's status (``"completed"``, ``"fell"``, ...).
    message : str
        What stopped it, in words ("" if it completed).
    t_event : float or None
        Time of the stop event, s.
    t_run : numpy.ndarray
        The run's own time samples, s (for the plots of the whole run).
    signals : dict
        The whole run at its own samples: ``tilt`` (rad), ``tau`` (N m), ``base`` (m).
    """

    t: np.ndarray
    rho: np.ndarray
    tilt: np.ndarray
    tau: np.ndarray
    base: np.ndarray
    params: Parameters
    fps: float
    speed: float
    knocks: list = field(default_factory=list)
    status: str = "completed"
    message: str = ""
    t_event: float | None = None
    t_run: np.ndarray = field(default_factory=lambda: np.zeros(0))
    signals: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def points(self) -> np.ndarray:
        """:func:`rig_points` of every frame, shape (n, 7, 3), m."""
        return rig_points(self.rho, self.params)

    @property
    def duration(self) -> float:
        """Length of the video, s (frames / fps)."""
        return len(self.t) / self.fps

    def knock_at(self, k: int) -> dict | None:
        """The knock acting at frame ``k``, or None.

        Parameters
        ----------
        k : int
            Frame index.
        """
        t = self.t[k]
        for kn in self.knocks:
            # a knock (20 ms in the paper's experiment) is shown for at least KNOCK_SHOWN s of video
            if kn["t"] <= t < kn["t"] + max(kn["duration"], KNOCK_SHOWN * self.speed, self.speed / self.fps):
                return kn
        return None

    def stopped_at(self, k: int) -> bool:
        """Whether frame ``k`` is at or after the stop event.

        Parameters
        ----------
        k : int
            Frame index.
        """
        return self.t_event is not None and self.t[k] >= self.t_event - 0.5 * self.speed / self.fps

    @classmethod
    def from_trajectory(cls, traj, params: Parameters, *, fps: float = 30.0, speed: float = 1.0,
                        hold: float = 1.0) -> "Animation":
        """Resample a :class:`~sipfbm.sim.trajectory.Trajectory` at the frames of a video.

        Parameters
        ----------
        traj : Trajectory
            The run (``t``, ``z``, ``beta``, ``tau``, ``base``; ``meta["knocks"]``, ``t_event``).
        params : Parameters
            The rig it ran on.
        fps : float
            Frames per second of video (1 to 240).
        speed : float
            Run seconds per video second (1 = real time).
        hold : float
            Video seconds the last frame is held after the end (0 to 60).

        Returns
        -------
        Animation

        Raises
        ------
        SettingsError
            ``fps``, ``speed`` or ``hold`` out of range, or more than :data:`MAX_FRAMES` frames.
        StateError
            The run has fewer than one sample, or no sample whose pose can be assembled.
        """
        _check("fps", fps, 1.0, 240.0)
        check_speed(speed)
        _check("hold", hold, 0.0, 60.0)
        t_run = np.asarray(traj.t, dtype=float)
        if t_run.ndim != 1 or len(t_run) < 1 or not np.all(np.isfinite(t_run)):
            raise StateError("the run has no samples to show")
        span = float(t_run[-1] - t_run[0])
        n_play = int(math.floor(span * fps / speed + 1e-9)) + 1
        n_hold = int(round(hold * fps))
        if n_play + n_hold > MAX_FRAMES:
            raise SettingsError(f"the animation would have {n_play + n_hold} frames (at most {MAX_FRAMES}): "
                                "raise --speed or lower --fps", ("speed",))
        t_frames = t_run[0] + np.arange(n_play) * (speed / fps)
        t_frames = np.r_[t_frames, np.full(n_hold, t_run[-1])]  # the hold shows the last sample
        idx = np.clip(np.searchsorted(t_run, t_frames + 1e-12, side="right") - 1, 0, len(t_run) - 1)
        z = np.asarray(traj.z, dtype=float)
        rho = np.empty((len(t_run), S.N_RHO))
        rho[:, list(S.RHO_OF_Q)] = z[:, S.POS]
        rho[:, list(S.RHO_OF_BETA)] = np.asarray(traj.beta, dtype=float)
        rho = _forward_fill(rho)
        tilt, tau, base = np.asarray(traj.tilt, float), np.asarray(traj.tau, float), np.asarray(traj.base, float)
        t_event = None if traj.t_event is None else float(traj.t_event)
        return cls(t=t_frames, rho=rho[idx], tilt=tilt[idx], tau=tau[idx], base=base[idx], params=params,
                   fps=float(fps), speed=float(speed), knocks=_knocks(traj.meta), status=traj.status,
                   message=traj.message, t_event=t_event, t_run=t_run,
                   signals={"tilt": tilt, "tau": tau, "base": base})


def check_speed(speed: float) -> None:
    """Refuse a playback ``speed`` (times real time) that is not a number in [:data:`SPEED_MIN`, :data:`SPEED_MAX`].

    Parameters
    ----------
    speed : float

    Raises
    ------
    SettingsError
        Naming ``speed``.
    """
    _check("speed", speed, SPEED_MIN, SPEED_MAX)


def _check(name: str, value: float, lo: float, hi: float) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and lo <= value <= hi and (value > 0 or name == "hold")
    if not ok:
        raise SettingsError(f"{name} must be a number from {lo:g} to {hi:g}, got {value!r}", (name,))
