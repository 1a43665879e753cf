"""Excitation signals for identification in closed loop.

The pendulum is unstable, so identification data come from a balancing run: an
excitation torque is added to the controller's (:class:`Excited`), and the
regressor sees the whole applied torque. Two kinds, both seeded and functions of
time only (the same run twice gives the same signal):

* ``multisine``: a sum of cosines at the harmonics ``k / period`` inside the band,
  the two torque channels on interleaved harmonics (even and odd ``k``: their
  excitations are orthogonal over a period), Schroeder phases
  ``phi_k = -pi k (k - 1) / K`` (a low crest factor) or random phases from the
  seed; scaled so that each channel's peak over a period is ``amplitude``;
* ``prbs``: a pseudo-random binary sequence, ``+-amplitude`` held for
  ``1 / (2 f_high)`` s per bit (its power is flat to about ``0.44 / bit`` Hz), the
  bits drawn from the seed, independent per channel.

A spec is written ``KIND[,key=value...]`` (``sipfbm simulate --excite``), e.g.
``multisine,amplitude=0.02,band=0.2-6,period=10``; keys: ``amplitude`` (N m),
``band`` (Hz, ``low-high``), ``period`` (s, multisine), ``seed``, ``phases``
(``schroeder`` or ``random``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError
from sipfbm.core.state import N_INPUT

KINDS = ("multisine", "prbs")


@dataclass(frozen=True)
class ExcitationSpec:
    """What to excite with.

    Attributes
    ----------
    kind : {"multisine", "prbs"}
    amplitude : float
        Peak torque per channel, N m.
    band : tuple of float
        ``(low, high)`` frequencies, Hz (PRBS: only ``high`` sets the bit length).
    period : float
        Period of the multisine, s (its frequency resolution is ``1 / period``).
    seed : int
        Seed of the random phases or bits.
    phases : {"schroeder", "random"}
        Multisine phases.
    """

    kind: str = "multisine"
    amplitude: float = 0.02
    band: tuple[float, float] = (0.2, 6.0)
    period: float = 10.0
    seed: int = 0
    phases: str = "schroeder"

    def __post_init__(self) -> None:
        def bad(name, what, value):
            raise SettingsError(f"excitation {name} must be {what}, got {value!r}", ("excite",))
        if self.kind not in KINDS:
            bad("kind", "'multisine' or 'prbs'", self.kind)
        if not (is_real(self.amplitude) and 0 < self.amplitude <= 100):
            bad("amplitude", "in (0, 100] N m", self.amplitude)
        lo, hi = self.band
        if not (is_real(lo) and is_real(hi) and 0 < lo < hi <= 1e4):
            bad("band", "two frequencies 0 < low < high <= 1e4 Hz", self.band)
        if not (is_real(self.period) and 0 < self.period <= 1e5 and hi * self.period >= 2):
            bad("period", "a positive number of seconds with at least two harmonics below the band's top",
                self.period)
        if self.phases not in ("schroeder", "random"):
            bad("phases", "'schroeder' or 'random'", self.phases)
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**63):
            bad("seed", "an integer in [0, 2**63)", self.seed)

    def to_dict(self) -> dict:
        """The spec as a plain dict (for ``summary.json`` and run descriptions)."""
        d = asdict(self)
        d["band"] = list(self.band)
        return d


def parse_spec(text: str) -> ExcitationSpec:
    """Parse ``KIND[,key=value...]`` (see the module docstring).

    Parameters
    ----------
    text : str

    Returns
    -------
    ExcitationSpec

    Raises
    ------
    SettingsError
        On an unknown kind or key or a bad value (the message names it).
    """
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise SettingsError("excitation: empty spec (e.g. 'multisine,amplitude=0.02,band=0.2-6')", ("excite",))
    values: dict = {"kind": parts[0]}
    for part in parts[1:]:
        key, sep, value = part.partition("=")
        if sep and key not in ("band", "amplitude", "period", "seed", "phases"):
            raise SettingsError(f"excitation: unknown key {key!r} (known: amplitude, band, period, seed, "
                                "phases)", ("excite",))
        try:
            if not sep:
                raise ValueError
            if key == "band":
                lo, hi = value.split("-")
                values["band"] = (float(lo), float(hi))
            elif key in ("amplitude", "period"):
                values[key] = float(value)
            elif key == "seed":
                values[key] = int(value)
            else:
                values[key] = value
        except ValueError:
            raise SettingsError(f"excitation: cannot read {part!r} (e.g. band=0.2-6, amplitude=0.02)",
                                ("excite",)) from None
    return ExcitationSpec(**values)


class Excitation:
    """The signal of a spec, as a function of time: ``u = Excitation(spec)(t)``, shape (2,) or (n, 2), N m.

    Parameters
    ----------
    spec : ExcitationSpec
    """

    def __init__(self, spec: ExcitationSpec) -> None:
        self.spec = spec
        rng = np.random.default_rng(spec.seed)
        if spec.kind == "multisine":
            self._init_multisine(rng)
        else:
            self._bit = 1.0 / (2.0 * spec.band[1])
            self._rng_seed = spec.seed

    def _init_multisine(self, rng: np.random.Generator) -> None:
        s = self.spec
        k = np.arange(max(1, math.ceil(s.band[0] * s.period)), math.floor(s.band[1] * s.period) + 1)
        self._freq, self._phase, self._scale = [], [], []
        for c in range(N_INPUT):
            kc = k[k % N_INPUT == c] if len(k) >= 2 * N_INPUT else k
            n = len(kc)
            if s.phases == "schroeder":
                ph = -math.pi * np.arange(1, n + 1) * np.arange(n) / n
            else:
                ph = rng.uniform(-math.pi, math.pi, n)
            f = kc / s.period
            grid = np.linspace(0.0, s.period, 400 * int(s.band[1] * s.period) + 1000, endpoint=False)
            peak = np.max(np.abs(np.cos(2 * math.pi * np.outer(grid, f) + ph).sum(axis=1)))
            self._freq.append(f)
            self._phase.append(ph)
            self._scale.append(s.amplitude / peak)

    def _prbs_bits(self, index: np.ndarray) -> np.ndarray:
        # One bit per (channel, index), reproducible for any index: hashed from the seed.
        out = np.empty((len(index), N_INPUT))
        for c in range(N_INPUT):
            ss = np.random.SeedSequence([self._rng_seed, c])
            key = ss.generate_state(1, dtype=np.uint64)[0]
            x = (index.astype(np.uint64) + np.uint64(key)) * np.uint64(0x9E3779B97F4A7C15)
            x ^= x >> np.uint64(31)
            x *= np.uint64(0xBF58476D1CE4E5B9)
            x ^= x >> np.uint64(29)
            out[:, c] = np.where((x >> np.uint64(63)) == 1, 1.0, -1.0)
        return out

    def __call__(self, t):
        """The excitation torque at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Time, s.

        Returns
        -------
        numpy.ndarray, shape (2,) or (n, 2)
            ``[u1, u2]``, N m.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if self.spec.kind == "multisine":
            u = np.column_stack([sc * np.cos(2 * math.pi * np.outer(tt, f) + ph).sum(axis=1)
                                 for f, ph, sc in zip(self._freq, self._phase, self._scale)])
        else:
            with np.errstate(over="ignore"):
                u = self.spec.amplitude * self._prbs_bits(np.floor(tt / self._bit + 1e-9).astype(np.int64))
        return u[0] if np.ndim(t) == 0 else u


class Excited:
    """A controller with an excitation added to its torque: ``tau = controller(t, y) + u(t)``.

    Follows the controller protocol (``reset()``, ``__call__(t, y) -> tau``), so
    :func:`sipfbm.simulate` and the real-time loop take it unchanged. The
    excitation is added after the controller's own saturation.

    Parameters
    ----------
    controller : object
        Any controller (``reset()`` optional).
    spec : ExcitationSpec
    """

    def __init__(self, controller, spec: ExcitationSpec) -> None:
        self.controller = controller
        self.spec = spec
        self.signal = Excitation(spec)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, t: float, y) -> np.ndarray:
        """Torque ``controller(t, y) + u(t)``, shape (2,), N m.

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state.

        Returns
        -------
        numpy.ndarray, shape (2,)
        """
        return np.asarray(self.controller(t, y), dtype=float) + self.signal(float(t))

    def __repr__(self) -> str:
        return f"Excited({self.controller!r}, {self.spec.kind}, amplitude={self.spec.amplitude:g} N m)"


class ExcitedLog:
    """A run log (``sipfbm run``'s) whose summary also records the excitation: ``excitation`` in ``LOG.json``.

    Every attribute but :meth:`finish` and :attr:`extra` is the wrapped log's.

    Parameters
    ----------
    log : object
        The run's log (a :class:`~sipfbm.realtime.controlled.SummaryLog` or a
        :class:`~sipfbm.realtime.log.LogWriter`).
    spec : ExcitationSpec
        The excitation added to the controller's torque.
    """

    def __init__(self, log, spec: ExcitationSpec) -> None:
        self._log, self.spec = log, spec

    def __getattr__(self, name: str):
        return getattr(self._log, name)

    @property
    def extra(self) -> dict:
        """The wrapped log's ``extra`` (if any) with ``excitation``."""
        return {**getattr(self._log, "extra", {}), "excitation": self.spec.to_dict()}

    def finish(self, summary) -> None:
        """Write ``summary`` with ``excitation`` (the spec's :meth:`ExcitationSpec.to_dict`).

        Parameters
        ----------
        summary : mapping
        """
        self._log.finish({**summary, "excitation": self.spec.to_dict()})
