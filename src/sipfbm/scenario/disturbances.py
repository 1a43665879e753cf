"""Disturbances of a run: knocks, horizontal force pulses at a point of the pendulum.

Used alike by the offline simulator and by the simulated rig of the real-time
runtime (which is why they live here, below both). A knock is validated once,
when it is made; :meth:`Knock.to_dict` / :meth:`Knock.from_dict` are its one
JSON form (scenario files, run descriptions, the simulated rig's config).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError

#: Largest knock force per component, N, and lever arm, m: far past any hand on a rig of this size,
#: small enough that the arithmetic cannot overflow (Parameters bounds its fields the same way).
KNOCK_FORCE_MAX, KNOCK_ARM_MAX = 1e4, 1e2
#: Latest knock start, s: a knock no run can reach is a mistake (runs are at most hours long).
KNOCK_T_MAX = 1e6
_KEYS = ("t", "duration", "force", "arm")


def _time(value: Any, name: str, *, positive: bool) -> float:
    ok = is_real(value) and (value > 0 if positive else value >= 0) and value <= KNOCK_T_MAX
    if not ok:
        kind = "a positive" if positive else "a non-negative"
        raise SettingsError(f"knock {name} must be {kind} time of at most {KNOCK_T_MAX:g} s, got {value!r}",
                            (name,))
    return float(value)


@dataclass(frozen=True)
class Knock:
    """A horizontal force pulse on the pendulum.

    Attributes
    ----------
    t : float
        Start, s.
    duration : float
        Length of the pulse, s. Continuous control integrates it exactly; with
        sampled control each plant step holds the knock's mean force over that
        step, which gives the step the knock's exact impulse (see
        :func:`force_schedule`).
    force : tuple of 2 floats
        (Fx, Fy) in the base frame Sigma_0, N.
    arm : float or None
        Distance from the universal joint to the point of application along
        the pendulum, m. None: the tip, taken as ``2 lcp`` (see :func:`knock_arm`).

    Raises
    ------
    SettingsError
        A field of the wrong type or out of range; ``exc.settings`` names it.
    """

    t: float
    duration: float
    force: tuple[float, float]
    arm: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _time(self.t, "t", positive=False))
        object.__setattr__(self, "duration", _time(self.duration, "duration", positive=True))
        try:
            force = tuple(self.force)
        except TypeError:
            force = ()
        if len(force) != 2 or not all(is_real(f) and abs(f) <= KNOCK_FORCE_MAX for f in force):
            raise SettingsError(f"knock force must be (Fx, Fy), two finite numbers of at most "
                                f"{KNOCK_FORCE_MAX:g} N each, got {self.force!r}", ("force",))
        object.__setattr__(self, "force", (float(force[0]), float(force[1])))
        if self.arm is not None:
            if not (is_real(self.arm) and 0 < self.arm <= KNOCK_ARM_MAX):
                raise SettingsError(f"knock arm must be a positive distance of at most {KNOCK_ARM_MAX:g} m, "
                                    f"got {self.arm!r}", ("arm",))
            object.__setattr__(self, "arm", float(self.arm))

    def impulse(self) -> np.ndarray:
        """The applied impulse (Fx, Fy, 0) * duration, N s."""
        return np.array([*self.force, 0.0]) * self.duration

    def to_dict(self) -> dict[str, Any]:
        """The knock as JSON-ready data: ``{"t", "duration", "force": [Fx, Fy], "arm"}`` (arm may be None)."""
        return {"t": self.t, "duration": self.duration, "force": list(self.force), "arm": self.arm}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Knock":
        """The knock of :meth:`to_dict`'s form.

        Parameters
        ----------
        data : mapping
            Keys ``t``, ``duration``, ``force`` and optionally ``arm``.

        Raises
        ------
        SettingsError
            A missing or unknown key, or a bad value (``exc.settings`` names it).
        """
        if not isinstance(data, Mapping):
            raise SettingsError(f"a knock must be a table with keys t, duration, force (and arm), got {data!r}",
                                ("knocks",))
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            raise SettingsError(f"unknown knock key {unknown[0]!r} (known: {', '.join(_KEYS)})", (unknown[0],))
        missing = [k for k in _KEYS[:3] if k not in data]
        if missing:
            raise SettingsError(f"a knock needs the key {missing[0]!r}", (missing[0],))
        return cls(data["t"], data["duration"], data["force"], data.get("arm"))


def as_knocks(knocks: Any) -> tuple[Knock, ...]:
    """``knocks`` as a tuple of :class:`Knock`: each item a Knock or its :meth:`Knock.to_dict` form.

    Parameters
    ----------
    knocks : sequence of Knock or of mapping

    Raises
    ------
    SettingsError
        Not a sequence, or an item that is not a knock.
    """
    if isinstance(knocks, (str, bytes, Mapping)) or not isinstance(knocks, Sequence):
        raise SettingsError(f"knocks must be a sequence of Knock, got {knocks!r}", ("knocks",))
    return tuple(k if isinstance(k, Knock) else Knock.from_dict(k) for k in knocks)


def knock_arm(knocks: Sequence[Knock], lcp: float) -> float:
    """The one point at which the knocks of a run act, m from the universal joint.

    A knock without an arm acts at the tip, taken as ``2 lcp`` (Table 1 gives
    no pendulum length; 2 lcp is the tip of a uniform rod).

    Parameters
    ----------
    knocks : sequence of Knock
    lcp : float
        Distance from the universal joint to the pendulum's centre of mass, m.

    Raises
    ------
    SettingsError
        If the knocks act at different points (the compiled paths take one arm).
    """
    arms = {k.arm if k.arm is not None else 2.0 * lcp for k in knocks}
    if len(arms) > 1:
        raise SettingsError(f"all knocks of a run must act at the same point; got arms {sorted(arms)} m",
                            ("knocks",))
    return arms.pop() if arms else 2.0 * lcp


def force_schedule(knocks: Sequence[Knock], t: np.ndarray, dt: float | None = None) -> np.ndarray:
    """Total knock force (Fx, Fy, 0), N, shape (len(t), 3): at each time in ``t``, or averaged over steps.

    Parameters
    ----------
    knocks : sequence of Knock
    t : numpy.ndarray, shape (n,)
        Times, s.
    dt : float, optional
        With a step ``dt`` (s), the force held over ``[t_i, t_i + dt)`` is the
        knock's force times the fraction of the step it covers, so that each
        step receives exactly the knock's impulse over it, whatever the knock's
        alignment and length (a knock shorter than a step is not lost).
        Without, the force at the instant ``t_i``.
    """
    t = np.asarray(t, dtype=float)
    F = np.zeros((len(t), 3))
    for k in knocks:
        if dt is None:
            share = ((t >= k.t - 1e-12) & (t < k.t + k.duration - 1e-12)).astype(float)
        else:
            overlap = np.minimum(t + dt, k.t + k.duration) - np.maximum(t, k.t)
            share = np.clip(overlap / dt, 0.0, 1.0)
            # A knock edge that meets a step's edge up to rounding covers all or none of the step
            # (an aligned knock gives exactly its force, as the quantized loop is sensitive to 1e-16).
            share[share < 1e-9] = 0.0
            share[share > 1.0 - 1e-9] = 1.0
        F[:, 0] += k.force[0] * share
        F[:, 1] += k.force[1] * share
    return F


def edge_shares(knock: Knock, tick_s: float) -> tuple[int, int, float, float]:
    """The ticks of length ``tick_s`` that a knock touches, and the shares of the first and last.

    Ticks in between are covered whole; by :func:`force_schedule`'s rule, each
    tick holds ``share x force``, which gives it the knock's exact impulse.

    Parameters
    ----------
    knock : Knock
    tick_s : float
        Tick length, s; tick ``i`` is ``[i tick_s, (i + 1) tick_s)``.

    Returns
    -------
    first, last : int
        Indices of the first and last tick touched.
    share_first, share_last : float
        Fraction of each of those ticks the knock covers, in [0, 1].
    """
    first = int(math.floor(knock.t / tick_s))
    last = max(first, int(math.ceil((knock.t + knock.duration) / tick_s)) - 1)
    unit = Knock(knock.t, knock.duration, (1.0, 0.0))
    edges = force_schedule([unit], np.array([first, last]) * tick_s, tick_s)[:, 0]
    return first, last, float(edges[0]), float(edges[1])
