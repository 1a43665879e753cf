"""The files of a benchmark in progress: its plan and one file per finished chunk, for ``--resume``.

``DIR/plan.json`` is the plan (:meth:`sipfbm.benchmark.plan.Plan.to_dict`);
``DIR/chunks/<key>.npz`` the records of each finished chunk, written atomically
(:class:`sipfbm.outputs.Staged`) as it finishes, so that an interrupted
benchmark loses at most the chunks in flight. A directory holding another
plan is refused, and nothing in it is touched.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..errors import SettingsError
from ..outputs import Staged, dumps
from .plan import Chunk, Plan
from .runs import RECORDS


class ResumeError(SettingsError):
    """A benchmark directory that holds another benchmark, or none where a resume was asked for.

    Parameters
    ----------
    message : str
        One line naming what is wrong.
    settings : tuple of str
        The settings at fault (as :class:`sipfbm.errors.SettingsError`).
    """


class ChunkStore:
    """The chunk files of one plan in ``directory``.

    Parameters
    ----------
    directory : str or Path
    plan : Plan
    resume : bool
        True: the directory must hold this plan (its chunks are reused). False: it must hold no
        benchmark yet (a new one is started there).

    Raises
    ------
    ResumeError
        The directory holds another plan (named: the first setting that differs), holds a benchmark
        when none was expected, or holds none on a resume.
    """

    def __init__(self, directory: str | Path, plan: Plan, *, resume: bool) -> None:
        self.directory = Path(directory)
        self.plan = plan
        path = self.directory / "plan.json"
        if path.exists():
            self._check_same(path, resume)
        elif resume:
            raise ResumeError(f"{str(self.directory)!r} holds no benchmark to resume (no plan.json)", ("resume",))
        else:
            with Staged(self.directory) as staged:
                staged.write_text("plan.json", dumps(plan.to_dict(), indent=2) + "\n")
                staged.commit()
        (self.directory / "chunks").mkdir(exist_ok=True)

    def _check_same(self, path: Path, resume: bool) -> None:
        if not resume:
            raise ResumeError(f"{str(self.directory)!r} already holds a benchmark; resume it with --resume or "
                              "choose another directory", ("output",))
        try:
            theirs = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResumeError(f"{str(path)!r} is not a benchmark plan: {exc}", ("resume",)) from None
        ours = json.loads(dumps(self.plan.to_dict()))
        if theirs != ours:
            keys = sorted(set(theirs) | set(ours)) if isinstance(theirs, dict) else ["plan"]
            diff = next((k for k in keys if not isinstance(theirs, dict) or theirs.get(k) != ours.get(k)), "plan")
            there = theirs.get(diff) if isinstance(theirs, dict) else theirs
            raise ResumeError(f"{str(self.directory)!r} holds another benchmark ({diff}: "
                              f"{_short(there, diff)} there, {_short(ours.get(diff), diff)} here)", ("resume",))

    def _path(self, chunk: Chunk) -> Path:
        return self.directory / "chunks" / f"{chunk.key}.npz"

    def load(self, chunk: Chunk) -> dict[str, np.ndarray] | None:
        """The records of a finished chunk, or None (not finished, or its file unreadable or of the wrong size).

        Parameters
        ----------
        chunk : Chunk
        """
        n = chunk.hi - chunk.lo
        try:
            with np.load(self._path(chunk)) as data:
                old = "goal_distance" not in data.files and self.plan.move is None  # written before moves existed
                rec = {name: np.full(n, np.nan) if old and name == "goal_distance" else data[name]
                       for name in RECORDS}
                if "summary" in data.files:
                    rec["summary"] = data["summary"]
        except (OSError, KeyError, ValueError):
            return None
        return rec if all(len(rec[name]) == n for name in RECORDS) else None

    def save(self, chunk: Chunk, rec: dict[str, np.ndarray]) -> None:
        """Write a chunk's records (atomically).

        Parameters
        ----------
        chunk : Chunk
        rec : dict of numpy.ndarray
        """
        buf = io.BytesIO()
        np.savez(buf, **{name: rec[name] for name in RECORDS},
                 **({"summary": rec["summary"]} if "summary" in rec else {}))
        with Staged(self.directory / "chunks") as staged:
            staged.write(f"{chunk.key}.npz", lambda fh: fh.write(buf.getvalue()), binary=True)
            staged.commit()


def _short(value, key: str) -> str:
    """A setting for a one-line message: a plan by its file and hash, anything else by its repr (cut)."""
    if key == "move" and isinstance(value, dict):
        return f"plan {value.get('file')!r} sha256 {str(value.get('sha256'))[:12]}"
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."
