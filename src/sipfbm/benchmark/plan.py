"""What a benchmark runs: controllers x criteria x runs, its settings, and its chunks.

A :class:`Plan` is plain data (JSON round trip), so that a chunk can be run
anywhere (a thread, a Dask worker) from the plan and the chunk's
:class:`Chunk`, and so that ``--resume`` can tell whether a directory holds
this benchmark.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field

from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.benchmark.criteria import CRITERIA, DEFAULT_CRITERIA

#: Runs per chunk (the unit of work, of progress and of the resume files).
CHUNK_RUNS = 128
#: Most runs per criterion.
MAX_RUNS_PER_CRITERION = 1_000_000


@dataclass(frozen=True)
class Chunk:
    """Runs ``[lo, hi)`` of criterion ``criterion`` for controller ``controller`` (indices into the plan).

    Attributes
    ----------
    controller, criterion : int
        Indices into the plan's controllers and criteria.
    lo, hi : int
        The runs ``[lo, hi)`` of that criterion.
    """

    controller: int
    criterion: int
    lo: int
    hi: int

    @property
    def key(self) -> str:
        """The chunk's file stem, e.g. ``c0-k3-0000128``."""
        return f"c{self.controller}-k{self.criterion}-{self.lo:07d}"


@dataclass(frozen=True)
class Plan:
    """The whole benchmark, as data.

    Attributes
    ----------
    controllers : tuple of str
        Built-in names or ``module:factory`` (:mod:`sipfbm.scenario.controllers`).
    criteria : tuple of str
        Names in :data:`sipfbm.benchmark.criteria.CRITERIA`; default
        :data:`~sipfbm.benchmark.criteria.DEFAULT_CRITERIA`.
    runs_per_criterion : int
        Runs of each criterion for each controller, spread evenly over its conditions.
    seed : int
        Seed of every run's draws (:func:`sipfbm.benchmark.criteria.run_draws`).
    t_final, dt : float
        Duration of a run and the sample period, s.
    tilt_limit : float
        A run fails when ``|phi|`` or ``|theta|`` passes this, rad.
    end_band : float
        ... and unless its tilt ends within this, rad ("balanced to the end").
    tau_max : float
        ... and unless every commanded ``|tau_i|`` is within this, N m.
    params : dict
        The nominal rig (the controllers' design, and every run's plant before its criterion changes
        it), :class:`sipfbm.Parameters` fields, model extensions (friction, rotor inertia, actuator
        lag) included: an identified rig.
    move : dict or None
        A planned move (:func:`sipfbm.benchmark.move.move_data`): every run starts at its start and must end
        at its goal; ``t_final`` must outlast it. None: runs balance at the paper's equilibrium.
    """

    controllers: tuple[str, ...] = ("lqr", "dlqr")
    criteria: tuple[str, ...] = DEFAULT_CRITERIA
    runs_per_criterion: int = 640
    seed: int = 0
    t_final: float = 5.0
    dt: float = 1e-3
    tilt_limit: float = math.radians(20.0)
    end_band: float = math.radians(2.0)
    tau_max: float = 1.0
    params: dict = field(default_factory=lambda: asdict(Parameters()))
    move: dict | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "controllers", tuple(self.controllers))
        object.__setattr__(self, "criteria", tuple(self.criteria))
        _check(len(self.controllers) >= 1 and all(isinstance(c, str) and c for c in self.controllers),
               "controllers", "at least one controller name", self.controllers)
        bad = [c for c in self.criteria if c not in CRITERIA]
        _check(len(self.criteria) >= 1 and not bad and len(set(self.criteria)) == len(self.criteria),
               "criteria", f"distinct names among {', '.join(CRITERIA)}", self.criteria)
        _check(_is_int(self.runs_per_criterion) and 1 <= self.runs_per_criterion <= MAX_RUNS_PER_CRITERION,
               "runs_per_criterion", f"an integer in [1, {MAX_RUNS_PER_CRITERION}]", self.runs_per_criterion)
        _check(_is_int(self.seed) and 0 <= self.seed < 2**63, "seed", "an integer in [0, 2**63)", self.seed)
        _check(is_real(self.dt) and 0 < self.dt <= 0.1, "dt", "a sample period in (0, 0.1] s", self.dt)
        _check(is_real(self.t_final) and self.dt <= self.t_final <= 3600, "t_final", "a duration in [dt, 3600] s",
               self.t_final)
        _check(is_real(self.tilt_limit) and 0 < self.tilt_limit <= math.pi / 2, "tilt_limit",
               "a tilt in (0, pi/2] rad", self.tilt_limit)
        _check(is_real(self.end_band) and 0 < self.end_band <= self.tilt_limit, "end_band",
               "a tilt in (0, tilt_limit] rad", self.end_band)
        _check(is_real(self.tau_max) and self.tau_max > 0 or self.tau_max == math.inf, "tau_max",
               "a positive torque (N m) or inf", self.tau_max)
        Parameters.from_dict(self.params, source="benchmark parameters")  # any rig, model extensions included
        if self.move is not None:
            self._check_move()

    def _check_move(self) -> None:
        from sipfbm.benchmark.move import decode

        duration = decode(self.move).duration
        _check(self.t_final > duration, "t_final", f"longer than the plan's {duration:g} s", self.t_final)

    @property
    def samples(self) -> int:
        """Samples per run."""
        return int(round(self.t_final / self.dt))

    def parameters(self) -> Parameters:
        """The nominal rig."""
        return Parameters.from_dict(self.params)

    def chunks(self) -> list[Chunk]:
        """Every chunk of the benchmark, controller by controller, criterion by criterion."""
        n = self.runs_per_criterion
        return [Chunk(c, k, lo, min(n, lo + CHUNK_RUNS)) for c in range(len(self.controllers))
                for k in range(len(self.criteria)) for lo in range(0, n, CHUNK_RUNS)]

    @property
    def total_runs(self) -> int:
        """Runs of the whole benchmark."""
        return len(self.controllers) * len(self.criteria) * self.runs_per_criterion

    def to_dict(self) -> dict:
        """JSON-ready form (lists for tuples)."""
        d = asdict(self)
        d["controllers"], d["criteria"] = list(self.controllers), list(self.criteria)
        if d["move"] is None:  # a benchmark without a plan keeps the form it had before plans existed
            del d["move"]
        return d

    @classmethod
    def from_dict(cls, data: dict) -> "Plan":
        """The plan of :meth:`to_dict`'s form.

        Parameters
        ----------
        data : dict

        Raises
        ------
        SettingsError
            Unknown keys or bad values.
        """
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise SettingsError(f"unknown benchmark setting {unknown[0]!r}", (unknown[0],))
        return cls(**data)


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _check(ok: bool, name: str, what: str, value) -> None:
    if not ok:
        text = repr(value)
        raise SettingsError(f"{name} must be {what}, got {text if len(text) <= 80 else text[:77] + '...'}", (name,))
