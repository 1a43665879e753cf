"""The benchmark's criteria: each a grid of conditions, and the setting of one run under a condition.

A run's :class:`Setting` says how its plant, sensors and actuator differ from
the ideal loop the controller was designed for (the nominal rig: Table 1 or the
plan's parameters, exact measurements, the torque applied as commanded). A
:class:`Criterion` changes one thing over a grid of values; every run starts at
the paper's equilibrium with phi and theta drawn uniform in ``[-tilt, tilt]``
(:data:`BASE_TILT` unless the criterion is the initial tilt).

The criteria that change the plant do it through :class:`sipfbm.Parameters`: a scaled
parameter (``mismatch``), or model extensions set to a level (``lag``: the plant's actuator
lag ``T_act``; ``friction``; ``rotor``), simulated by the plant's own extended model
(:func:`sipfbm.engine.simloop.advance_ext`'s rule: the lag exact over each held sample).

==============  ============================================================  ==========
criterion       the condition                                                 unit
==============  ============================================================  ==========
``mismatch``    one plant parameter scaled (link masses/inertias, pendulum)   factor
``encoder``     counts per revolution of all four encoders (rates estimated)  counts
``noise``       white noise on the four measured angles (rates estimated)     rad
``torque``      white noise added to each joint torque                        N m
``lag``         the plant's first-order actuator lag ``T_act``                s
``delay``       actuation delay                                               samples
``knock``       impulse at the tip (magnitude, direction)                     N s, deg
``tilt``        initial tilt bound                                            deg
``friction``    viscous friction at both base joints (``b_q1 = b_q2``)        N m s/rad
``rotor``       rotor inertia at both base joints (``Jr1 = Jr2``)             kg m^2
==============  ============================================================  ==========

The last two are not in a plan's default set (:data:`DEFAULT_CRITERIA`: the benchmark's
eight, whose scores and cost stay comparable); name them with ``--criteria``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from sipfbm.core.params import Parameters

#: Largest initial ``|phi|``, ``|theta|`` of a run of every criterion but ``tilt``, rad (1 deg).
BASE_TILT = math.radians(1.0)
#: The cutoff of the filtered-difference rate estimate where rates are estimated, Hz (the paper-experiment's).
CUTOFF_HZ = 20.0
#: When a knock starts and how long it lasts, s.
KNOCK_T, KNOCK_DURATION = 1.0, 0.02
#: The parameters the ``mismatch`` criterion scales, and the factors.
MISMATCH_FIELDS = ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4", "mp", "Ipx", "lcp")
MISMATCH_FACTORS = (0.5, 0.75, 1.25, 1.5, 2.0)
#: The levels of the ``friction`` criterion (``b_q1 = b_q2``), N m s/rad.
FRICTION_LEVELS = (0.03, 0.1, 0.15, 0.2, 0.25, 0.3)
#: The levels of the ``rotor`` criterion (``Jr1 = Jr2``), kg m^2.
ROTOR_LEVELS = (0.002, 0.005, 0.0065, 0.008, 0.01, 0.015)


@dataclass(frozen=True)
class Setting:
    """How one run's loop differs from the ideal one.

    Attributes
    ----------
    scale : tuple of (str, float)
        Plant parameters multiplied by a factor (the controller keeps its design).
    rig : tuple of (str, float)
        Plant parameters set to a value, SI units (after :attr:`scale`): model extensions such as
        ``T_act`` (the ``lag`` criterion), ``b_q1``, ``Jr1`` (the controller keeps its design).
    counts_per_rev : float or None
        Encoder resolution on all four angles (None: exact angles).
    noise_std : float
        White noise on the four measured angles, rad.
    velocity : {"true", "filtered"}
        True rates, or rates estimated by a filtered difference at :data:`CUTOFF_HZ`.
    torque_noise : float
        Standard deviation of white noise on each joint torque, N m.
    delay : int
        Actuation delay, samples.
    knock : tuple of 2 floats or None
        (impulse N s, direction deg in Sigma_0) of one knock at the tip at :data:`KNOCK_T`.
    tilt : float
        Initial phi, theta uniform in ``[-tilt, tilt]``, rad.
    """

    scale: tuple[tuple[str, float], ...] = ()
    rig: tuple[tuple[str, float], ...] = ()
    counts_per_rev: float | None = None
    noise_std: float = 0.0
    velocity: str = "true"
    torque_noise: float = 0.0
    delay: int = 0
    knock: tuple[float, float] | None = None
    tilt: float = BASE_TILT

    @property
    def ideal_loop(self) -> bool:
        """True when only the plant and the start differ (the lockstep sweep can run it)."""
        return (self.counts_per_rev is None and self.noise_std == 0 and self.velocity == "true"
                and self.torque_noise == 0 and self.delay == 0 and self.knock is None)

    def plant(self, params: Parameters) -> Parameters:
        """The plant of this run: ``params`` with :attr:`scale`, then :attr:`rig`, applied.

        Parameters
        ----------
        params : Parameters
            The nominal rig.

        Returns
        -------
        Parameters
            ``params`` itself when the setting changes no parameter.
        """
        if not (self.scale or self.rig):
            return params
        return params.replace(**{name: getattr(params, name) * f for name, f in self.scale}, **dict(self.rig))

    @property
    def plant_key(self) -> tuple:
        """What decides :meth:`plant` (the runs of a chunk with the same key share one plant)."""
        return (self.scale, self.rig)

    def knock_force(self) -> tuple[float, float]:
        """(Fx, Fy) of the knock, N (its impulse over :data:`KNOCK_DURATION`)."""
        if self.knock is None:
            return (0.0, 0.0)
        impulse, direction = self.knock
        a = math.radians(direction)
        return (impulse / KNOCK_DURATION * math.cos(a), impulse / KNOCK_DURATION * math.sin(a))


@dataclass(frozen=True)
class Criterion:
    """One criterion: a name, a grid of conditions, and the setting of each.

    Attributes
    ----------
    name : str
        Short name (a CLI and JSON key).
    label : str
        What it varies, for tables and figures.
    unit : str
        Unit of the condition values.
    conditions : tuple
        The grid (values or tuples of values).
    setting : callable ``condition -> Setting``
    """

    name: str
    label: str
    unit: str
    conditions: tuple
    setting: Callable[[object], Setting]

    def condition_label(self, i: int) -> str:
        """A short text of condition ``i``.

        Parameters
        ----------
        i : int
            Index into :attr:`conditions`.
        """
        c = self.conditions[i]
        return "/".join(f"{v:g}" if isinstance(v, (int, float)) else str(v) for v in c) \
            if isinstance(c, tuple) else f"{c:g}"


_EST = dict(velocity="filtered")
_BASE = Setting()


def _criteria() -> dict[str, Criterion]:
    mismatch = tuple((f, s) for f in MISMATCH_FIELDS for s in MISMATCH_FACTORS)
    knocks = tuple((j, d) for j in (0.004, 0.008, 0.012, 0.016, 0.02) for d in range(0, 360, 45))
    out = [
        Criterion("mismatch", "model mismatch", "factor", mismatch,
                  lambda c: replace(_BASE, scale=((c[0], c[1]),))),
        Criterion("encoder", "encoder resolution", "counts/rev", (256.0, 384.0, 512.0, 768.0, 1024.0, 4096.0),
                  lambda c: replace(_BASE, counts_per_rev=c, **_EST)),
        Criterion("noise", "measurement noise", "rad", (1e-4, 5e-4, 1e-3, 1.5e-3, 2e-3, 3e-3),
                  lambda c: replace(_BASE, noise_std=c, **_EST)),
        Criterion("torque", "torque noise", "N m", (0.01, 0.03, 0.1, 0.3, 1.0),
                  lambda c: replace(_BASE, torque_noise=c)),
        Criterion("lag", "actuator response", "s", (0.005, 0.01, 0.02, 0.05, 0.1, 0.2),
                  lambda c: replace(_BASE, rig=(("T_act", c),))),
        Criterion("delay", "time delay", "samples", (1, 5, 10, 20, 30, 40),
                  lambda c: replace(_BASE, delay=c)),
        Criterion("knock", "perturbations", "N s/deg", knocks, lambda c: replace(_BASE, knock=c)),
        Criterion("tilt", "initial tilt", "deg", (2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0),
                  lambda c: replace(_BASE, tilt=math.radians(c))),
        Criterion("friction", "joint friction", "N m s/rad", FRICTION_LEVELS,
                  lambda c: replace(_BASE, rig=(("b_q1", c), ("b_q2", c)))),
        Criterion("rotor", "rotor inertia", "kg m^2", ROTOR_LEVELS,
                  lambda c: replace(_BASE, rig=(("Jr1", c), ("Jr2", c)))),
    ]
    return {c.name: c for c in out}


#: The criteria, by name, in the benchmark's order.
CRITERIA: dict[str, Criterion] = _criteria()
#: The criteria of a plan that names none: the benchmark's eight (``friction`` and ``rotor`` on request).
DEFAULT_CRITERIA: tuple[str, ...] = ("mismatch", "encoder", "noise", "torque", "lag", "delay", "knock", "tilt")


def condition_of(run: int, runs: int, n_conditions: int) -> int:
    """The condition of run ``run`` of ``runs``: contiguous blocks, sizes within one of each other.

    Parameters
    ----------
    run, runs, n_conditions : int

    Returns
    -------
    int
        In ``[0, n_conditions)``.
    """
    return (run * n_conditions) // runs


def run_draws(seed: int, criterion: str, run: int) -> tuple[float, float, int, int]:
    """The random numbers of one run: initial (phi, theta) on [-1, 1] and two noise seeds.

    They depend on ``(seed, criterion, run)`` only, not on the controller (every controller
    meets the same runs), the chunking or the machine.

    Parameters
    ----------
    seed : int
        The benchmark's seed.
    criterion : str
        The criterion's name.
    run : int
        Index of the run within the criterion.

    Returns
    -------
    u_phi, u_theta : float
        Uniform on [-1, 1] (times the setting's tilt).
    sensor_seed, torque_seed : int
        Seeds of the sensor and torque noise.
    """
    key = int.from_bytes(criterion.encode()[:8].ljust(8, b"\0"), "little")
    rng = np.random.default_rng([seed, key, run])
    u = rng.uniform(-1.0, 1.0, 2)
    s = rng.integers(0, 2**62, 2)
    return float(u[0]), float(u[1]), int(s[0]), int(s[1])
