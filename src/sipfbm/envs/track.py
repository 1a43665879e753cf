"""``sipfbm/Track-v0``: carry the balanced pendulum's base along a reference path (Gymnasium 1.x)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sipfbm.model import kinematics
from sipfbm.core import state as S
from sipfbm.control.lqr import PAPER_G, PAPER_Q
from sipfbm.core.errors import SettingsError
from sipfbm.tracking.references import Reference
from sipfbm.envs.balance import BRANCH, BalanceEnv
from sipfbm.envs.config import initial_state

#: Weight of the squared base-position error in the cost, 1/m^2 (a 30 mm error costs 0.9, about a 22 deg tilt).
TRACK_WEIGHT = 1000.0
#: Bound of the observed reference position (m) and velocity (m/s).
REF_POSITION_BOUND, REF_VELOCITY_BOUND = 1.0, 10.0
#: The scenario whose reference is the default.
DEFAULT_SCENARIO = "track-circle"


class TrackEnv(BalanceEnv):
    """Keep the pendulum upright while its base follows a reference path (:mod:`sipfbm.tracking.references`).

    Everything is as in :class:`BalanceEnv` except what follows.

    ## Observation space
    ``Box(low, high, (12,), float32)``: the measured state (indices 0-7, the table of
    :class:`BalanceEnv`), then the reference at the time of the observation:

    =====  =======  ====  ===  ===
    index  name     unit  min  max
    =====  =======  ====  ===  ===
    8      ``xr``   m     -1   1
    9      ``yr``   m     -1   1
    10     ``vxr``  m/s   -10  10
    11     ``vyr``  m/s   -10  10
    =====  =======  ====  ===  ===

    ## Reward
    ``1 - min(c / c_ref, 1)`` with ``c = e'Qe + tau'G tau + W |p - r|^2``: ``e`` is the state's
    tilt and rates (q1, q2 enter through the base position ``p`` instead), Q and G the
    paper's, ``W`` = :data:`TRACK_WEIGHT`, ``r`` the reference position after the step,
    ``c_ref`` as in :class:`BalanceEnv`.

    ## Starting state
    Upright with the base at the reference's first point (working mode "++"), phi and theta
    uniform in ``[-init_tilt, init_tilt]``.

    Parameters
    ----------
    render_mode : {"rgb_array"} or None
        As :class:`BalanceEnv`.
    reference : Reference, optional
        The path; default the scenario's ``[reference]`` (``scenario`` defaults to ``"track-circle"``).
    **kwargs : dict
        The settings of :class:`BalanceEnv`; ``time_limit`` defaults to the reference's end + 1 s.
    """

    def __init__(self, render_mode: str | None = None, reference: Reference | None = None, **kwargs: Any) -> None:
        if reference is None:
            from sipfbm.scenario.spec import load

            kwargs.setdefault("scenario", DEFAULT_SCENARIO)
            spec = load(kwargs["scenario"]).reference
            if spec is None:
                raise SettingsError(f"scenario {kwargs['scenario']!r} has no [reference]; pass reference=",
                                    ("reference",))
            reference = spec.reference
        if not isinstance(reference, Reference):
            raise SettingsError(f"reference must be a sipfbm.tracking.references.Reference, got {reference!r}", ("reference",))
        self.reference = reference
        end = getattr(reference, "end", None)
        kwargs.setdefault("time_limit", 5.0 if end is None else float(end) + 1.0)
        super().__init__(render_mode=render_mode, **kwargs)
        low, high = self._bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the 12 observed numbers."""
        low, high = self.config.observation_bounds()
        ref = np.array([REF_POSITION_BOUND] * 2 + [REF_VELOCITY_BOUND] * 2, dtype=np.float32)
        return np.concatenate([low, -ref]), np.concatenate([high, ref])

    def _initial_state(self) -> np.ndarray:
        """Upright at the reference's first point, with a random tilt."""
        q1, q2 = kinematics.inverse(*self.reference.evaluate(0.0).position, self.params)
        z = initial_state(self.config, self.np_random)
        z[S.Q1], z[S.Q2] = q1, q2
        return z

    def _reward(self, tau: np.ndarray) -> float:
        """The tracking reward of the class docstring."""
        e = self._z.copy()
        e[[S.Q1, S.Q2]] = 0.0
        p = np.array(kinematics.direct(self._z[S.Q1], self._z[S.Q2], self.params, BRANCH))
        r = self.reference.evaluate(self._t).position
        cost = e @ PAPER_Q @ e + tau @ PAPER_G @ tau + TRACK_WEIGHT * float(np.sum((p - r) ** 2))
        return float(1.0 - min(cost / self.config.cost_ref, 1.0)) if np.isfinite(cost) else 0.0

    def _observe(self, *, first: bool) -> np.ndarray:
        """The measured state and the reference's position and velocity now (float32, clipped)."""
        y = super()._observe(first=first)
        s = self.reference.evaluate(self._t)
        low, high = self._bounds()
        ref = np.concatenate([s.position, s.velocity])
        return np.concatenate([y, np.clip(ref, low[S.N_STATE:], high[S.N_STATE:]).astype(np.float32)])
