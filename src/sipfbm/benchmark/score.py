"""Scores of a benchmark: the success fraction of each controller on each criterion and condition.

A criterion's score is the fraction of its runs that succeeded
(:func:`sipfbm.benchmark.runs.success`); the runs are spread evenly over its
conditions, so it is also (within one run per condition) the mean of the
conditions' fractions. The overall score of a controller is the mean of its
criteria's scores.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from sipfbm.benchmark.criteria import CRITERIA, condition_of
from sipfbm.benchmark.plan import Plan
from sipfbm.benchmark.runs import RECORDS, merge_summaries, success


@dataclass(frozen=True)
class BenchmarkResult:
    """The records and scores of a benchmark.

    Attributes
    ----------
    plan : Plan
    records : dict
        ``{(controller, criterion): {record: array (runs_per_criterion,)}}`` (:data:`~sipfbm.benchmark.runs.RECORDS`).
    wall_time_s : float
        Wall-clock time of the runs (those read back on a resume cost nothing), s.
    executor : str
        Where the runs ran.
    summaries : dict
        ``{(controller, criterion): summary}`` where the controller has a ``summary()`` and ran on the
        Python path: its runs' summaries merged (:func:`sipfbm.benchmark.runs.merge_summaries`).
    """

    plan: Plan
    records: dict
    wall_time_s: float
    executor: str
    summaries: dict = field(default_factory=dict)

    def success(self, controller: str, criterion: str) -> np.ndarray:
        """Per-run success, shape (runs_per_criterion,).

        Parameters
        ----------
        controller, criterion : str
        """
        return success(self.plan, self.records[(controller, criterion)])

    def score(self, controller: str, criterion: str | None = None) -> float:
        """Success fraction of a controller on a criterion, or (None) the mean over the criteria.

        Parameters
        ----------
        controller : str
        criterion : str, optional
        """
        if criterion is None:
            return float(np.mean([self.score(controller, c) for c in self.plan.criteria]))
        return float(self.success(controller, criterion).mean())

    def condition_scores(self, controller: str, criterion: str) -> list[float]:
        """Success fraction of each condition of the criterion, in the criterion's order (NaN: no runs).

        Parameters
        ----------
        controller, criterion : str
        """
        ok = self.success(controller, criterion)
        n = len(ok)
        cond = np.array([condition_of(j, n, len(CRITERIA[criterion].conditions)) for j in range(n)])
        return [float(ok[cond == i].mean()) if np.any(cond == i) else float("nan")
                for i in range(len(CRITERIA[criterion].conditions))]

    def leaderboard(self) -> list[tuple[str, float]]:
        """``(controller, overall score)``, best first."""
        return sorted(((c, self.score(c)) for c in self.plan.controllers), key=lambda cs: -cs[1])

    def to_dict(self) -> dict:
        """JSON-ready: the plan, each controller's scores (overall, per criterion, per condition), timing."""
        plan = self.plan.to_dict()
        if self.plan.move is not None:
            from sipfbm.benchmark.move import describe

            plan["move"] = describe(self.plan.move)  # its file, hash, start, goal and duration; not its bytes
        out = {"plan": plan, "runs": self.plan.total_runs, "wall_time_s": self.wall_time_s,
               "executor": self.executor, "controllers": {}}
        for c in self.plan.controllers:
            crit = {}
            for k in self.plan.criteria:
                C = CRITERIA[k]
                crit[k] = {"label": C.label, "unit": C.unit, "score": self.score(c, k),
                           "conditions": [C.condition_label(i) for i in range(len(C.conditions))],
                           "condition_scores": self.condition_scores(c, k)}
                if (c, k) in self.summaries:
                    crit[k]["summary"] = self.summaries[(c, k)]
            out["controllers"][c] = {"overall": self.score(c), "criteria": crit}
        return out

    def table(self) -> str:
        """A text table: one row per controller, one column per criterion, and the overall score."""
        crit = list(self.plan.criteria)
        width = max(10, *(len(c) for c in self.plan.controllers))
        head = f"{'controller':<{width}}  " + "  ".join(f"{k:>8}" for k in crit) + f"  {'overall':>8}"
        lines = [head, "-" * len(head)]
        for c, overall in self.leaderboard():
            lines.append(f"{c:<{width}}  " + "  ".join(f"{self.score(c, k):8.3f}" for k in crit)
                         + f"  {overall:8.3f}")
        return "\n".join(lines)


def assemble(plan: Plan, chunks: dict, wall_time_s: float, executor: str) -> BenchmarkResult:
    """The :class:`BenchmarkResult` of a plan from its chunks' records (:func:`sipfbm.benchmark.engine.run_plan`).

    Parameters
    ----------
    plan : Plan
    chunks : dict
        ``{chunk key: records}`` for every chunk.
    wall_time_s : float
    executor : str

    Returns
    -------
    BenchmarkResult
    """
    records, summaries = {}, {}
    for ci, c in enumerate(plan.controllers):
        for ki, k in enumerate(plan.criteria):
            mine = [ch for ch in plan.chunks() if ch.controller == ci and ch.criterion == ki]
            records[(c, k)] = {name: np.concatenate([chunks[ch.key][name] for ch in mine]) for name in RECORDS}
            own = [json.loads(str(chunks[ch.key]["summary"])) for ch in mine if "summary" in chunks[ch.key]]
            if own:
                summaries[(c, k)] = merge_summaries(own)
    return BenchmarkResult(plan, records, wall_time_s, executor, summaries)
