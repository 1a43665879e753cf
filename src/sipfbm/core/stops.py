"""Why a run (or one evaluation of the model) stopped: one code, its word and its message.

The compiled kernels return these codes as plain integers (numba accepts an
``IntEnum``); the simulator, the sweep, the model's error translation and the
real-time supervisor all read them through :class:`StopCode`.

=====  ==================  ===============  ================================================
code   member              word             meaning
=====  ==================  ===============  ================================================
0      ``OK``              ``completed``    nothing stopped the run
1      ``NONFINITE``       ``non-finite``   the state (or the input) became NaN or infinite
2      ``UNREACHABLE``     ``unreachable``  the five-bar cannot assemble at (q1, q2)
3      ``SINGULAR``        ``singular``     links 2 and 3 collinear (parallel singularity)
4      ``NOT_PD``          ``singular``     the reduced inertia matrix is not positive definite
10     ``FELL``            ``fell``         the tilt passed the fall limit
11     ``NEAR_SINGULAR``   ``singular``     within the singularity limit of a parallel singularity
12     ``STIFF``           ``stiff``        the closed loop is too stiff to integrate
=====  ==================  ===============  ================================================
"""

from __future__ import annotations

import math
from enum import IntEnum

#: Default fall limit of a simulated run on ``|phi|`` and ``|theta|``, rad (30 deg).
FALL_LIMIT = math.radians(30.0)
#: Smallest fall limit, rad (0.0057 deg, below a 4096-count encoder's step): a smaller one means nothing.
MIN_FALL_LIMIT = 1e-4
#: Default limit of a simulated run on the parallel-singularity measure ``|sin(psi2 - psi1)|``.
SINGULARITY_LIMIT = 0.02


class StopCode(IntEnum):
    """Why a run or an evaluation stopped (see the module docstring for the table)."""

    OK = 0
    NONFINITE = 1
    UNREACHABLE = 2
    SINGULAR = 3
    NOT_PD = 4
    FELL = 10
    NEAR_SINGULAR = 11
    STIFF = 12

    @property
    def word(self) -> str:
        """The run's status word: ``completed``, ``fell``, ``singular``, ``unreachable``, ..."""
        return _WORDS[self]

    @property
    def meaning(self) -> str:
        """What the stop means, in a few words (the module docstring's table): for a report's legend."""
        return _MEANINGS[self]

    @property
    def is_event(self) -> bool:
        """True for a stop decided on a state that was reached (fell, near a singularity, stiff),
        False for a failure of the step that would have produced the next state."""
        return self >= StopCode.FELL

    def message(self, t: float, *, fall_limit: float = math.nan, singularity_limit: float = math.nan,
                evals_per_second: int | None = None) -> str:
        """One line saying what happened at time ``t``.

        Parameters
        ----------
        t : float
            When it happened, s.
        fall_limit : float
            The tilt limit of the run, rad (named by :attr:`FELL`).
        singularity_limit : float
            The limit on ``|sin(psi2 - psi1)|`` (named by :attr:`NEAR_SINGULAR`).
        evals_per_second : int, optional
            The evaluation budget per simulated second (named by :attr:`STIFF`).

        Returns
        -------
        str
        """
        at = f"at t = {t:.4f} s"
        if self is StopCode.OK:
            return f"completed {t:.4f} s"
        if self is StopCode.FELL:
            return f"the pendulum fell past {math.degrees(fall_limit):g} deg {at}"
        if self is StopCode.NEAR_SINGULAR:
            return (f"the five-bar came within |sin(psi2 - psi1)| < {singularity_limit:g} of a parallel "
                    f"singularity {at}")
        if self is StopCode.UNREACHABLE:
            return f"the five-bar left its workspace {at}"
        if self in (StopCode.SINGULAR, StopCode.NOT_PD):
            return f"the five-bar reached a singular configuration {at}"
        if self is StopCode.NONFINITE:
            return f"the state became non-finite {at}"
        budget = "" if evals_per_second is None else f" (more than {evals_per_second} evaluations per simulated second)"
        return f"the closed loop is too stiff to integrate{budget} {at}"


_WORDS = {
    StopCode.OK: "completed",
    StopCode.NONFINITE: "non-finite",
    StopCode.UNREACHABLE: "unreachable",
    StopCode.SINGULAR: "singular",
    StopCode.NOT_PD: "singular",
    StopCode.FELL: "fell",
    StopCode.NEAR_SINGULAR: "singular",
    StopCode.STIFF: "stiff",
}

_MEANINGS = {
    StopCode.OK: "nothing stopped the run",
    StopCode.NONFINITE: "the state (or the input) became NaN or infinite",
    StopCode.UNREACHABLE: "the five-bar cannot assemble at (q1, q2)",
    StopCode.SINGULAR: "links 2 and 3 collinear (parallel singularity)",
    StopCode.NOT_PD: "the reduced inertia matrix is not positive definite",
    StopCode.FELL: "the tilt passed the fall limit",
    StopCode.NEAR_SINGULAR: "within the singularity limit of a parallel singularity",
    StopCode.STIFF: "the closed loop is too stiff to integrate",
}
