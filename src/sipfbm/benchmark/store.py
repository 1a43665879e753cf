"""The files of a benchmark in progress: its plan and one file per finished chunk, for ``--resume``.

``DIR/plan.json`` is the plan (:meth:`sipfbm.benchmark.plan.Plan.to_dict`);
``DIR/chunks/<key>.npz`` the records of each finished chunk and their SHA-256
(:func:`chunk_digest`: over the plan, the chunk's key and its arrays, so that a
file of another chunk or another benchmark does not pass either), written
atomically (:class:`sipfbm.core.outputs.Staged`) as it finishes, so that an
interrupted benchmark loses at most the chunks in flight. A directory holding
another plan, or a ``plan.json`` that is not one (empty, cut, not JSON, nested
too deeply, a FIFO, a device, a directory), is refused, and nothing in it is touched.

On a resume every chunk file of the plan is read and checked when the store is
opened. One that cannot be read (a FIFO, a directory, a device, too large), is
not an ``.npz`` of plain arrays, does not match its checksum (or has none) or
holds records no run can have (:func:`sipfbm.benchmark.runs.check_records`) is
damaged: its chunk runs again, and :attr:`ChunkStore.damaged` says which and why.
A damaged regular file is replaced by the new chunk; anything else (a FIFO, a
directory) is left as it is and the chunk is not stored.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from sipfbm.core.files import npz_arrays, read_bytes, read_text
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.optimal.planio import MAX_PLAN_BYTES
from sipfbm.core.outputs import Staged, dumps, prepare_directory
from sipfbm.benchmark.plan import CHUNK_RUNS, Chunk, Plan
from sipfbm.benchmark.runs import RECORDS, check_records

#: Largest chunk file, bytes (the records of 128 runs are about 7 kB; a controller's summary adds its JSON).
MAX_CHUNK_BYTES = 16 << 20
#: Largest ``plan.json``, bytes: the settings and a plan file as base64.
MAX_PLAN_JSON_BYTES = 4 * MAX_PLAN_BYTES // 3 + (1 << 20)
#: Tag of the chunk files' form, hashed with their arrays. 3: the ``lag`` criterion's lag is the plant's
#: ``T_act`` and the Python path records a near-singular stop as NEAR_SINGULAR (the chunk files of 2 are
#: run again on a resume rather than mixed with these).
CHUNK_FORMAT = "sipfbm-chunk-3"
#: The entry of a chunk file that holds its checksum.
CHECKSUM = "sha256"


class ResumeError(SettingsError):
    """A benchmark directory that holds another benchmark, or none where a resume was asked for.

    Parameters
    ----------
    message : str
        One line naming what is wrong.
    settings : tuple of str
        The settings at fault (as :class:`sipfbm.core.errors.SettingsError`).
    """


class _Damaged(Exception):
    """Why a chunk file cannot be read back (internal: its chunk is run again)."""


def _not_a_plan(message: str) -> ResumeError:
    return ResumeError(message, ("resume",))


def plan_id(plan: Plan) -> str:
    """The SHA-256 of the plan's JSON form (keys sorted): what a chunk file is bound to.

    Parameters
    ----------
    plan : Plan
    """
    return hashlib.sha256(dumps(plan.to_dict(), sort_keys=True).encode()).hexdigest()


def chunk_digest(plan_sha256: str, key: str, arrays: dict[str, np.ndarray]) -> str:
    """The SHA-256 of a chunk's arrays (name, dtype, shape and bytes of each, by name), its key and its plan.

    Parameters
    ----------
    plan_sha256 : str
        :func:`plan_id`.
    key : str
        :attr:`sipfbm.benchmark.plan.Chunk.key`.
    arrays : dict of numpy.ndarray
        The records (and ``"summary"``), without the checksum.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256(f"{CHUNK_FORMAT}\n{plan_sha256}\n{key}\n".encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\n{a.dtype.str}\n{a.shape}\n".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class ChunkStore:
    """The chunk files of one plan in ``directory``.

    Parameters
    ----------
    directory : str or Path
    plan : Plan
    resume : bool
        True: the directory must hold this plan (its sound chunks are read back now). False: it must
        hold no benchmark yet (a new one is started there).

    Attributes
    ----------
    damaged : list of str
        One line for each chunk file of a resume that was damaged (which chunk, which file, why), in the
        plan's order: those chunks run again.

    Raises
    ------
    ResumeError
        The directory holds another plan (named: the first setting that differs), a ``plan.json`` that
        is not a benchmark plan, a benchmark when none was expected, or none on a resume.
    sipfbm.core.outputs.OutputError
        ``DIR/chunks`` cannot be made a directory to write in.
    """

    def __init__(self, directory: str | Path, plan: Plan, *, resume: bool) -> None:
        self.directory = Path(directory)
        self.plan = plan
        self.damaged: list[str] = []
        self._plan_sha256 = plan_id(plan)
        self._found: dict[str, dict[str, np.ndarray]] = {}
        self._blocked: set[str] = set()  # chunks whose path is not a regular file: run, not stored
        path = self.directory / "plan.json"
        if path.exists():
            self._check_same(path, resume)
        elif resume:
            raise ResumeError(f"{str(self.directory)!r} holds no benchmark to resume (no plan.json)", ("resume",))
        else:
            with Staged(self.directory) as staged:
                staged.write_text("plan.json", dumps(plan.to_dict(), indent=2) + "\n")
                staged.commit()
        prepare_directory(self.directory / "chunks")
        if resume:
            self._read_back()

    def _check_same(self, path: Path, resume: bool) -> None:
        if not resume:
            raise ResumeError(f"{str(self.directory)!r} already holds a benchmark; resume it with --resume or "
                              "choose another directory", ("output",))
        text = read_text(path, MAX_PLAN_JSON_BYTES, _not_a_plan, "the benchmark plan")
        try:
            theirs = json.loads(text)
            diff = _first_difference(theirs, json.loads(dumps(self.plan.to_dict())))
        except ValueError as exc:
            raise ResumeError(f"{str(path)!r} is not a benchmark plan: {exc}", ("resume",)) from None
        except RecursionError:
            raise ResumeError(f"{str(path)!r} is not a benchmark plan: it is nested too deeply", ("resume",)) from None
        if not isinstance(theirs, dict):
            raise ResumeError(f"{str(path)!r} is not a benchmark plan: JSON of a {type(theirs).__name__}, not of an "
                              "object", ("resume",))
        if diff is not None:
            raise ResumeError(f"{str(self.directory)!r} holds another benchmark ({diff})", ("resume",))

    def _path(self, chunk: Chunk) -> Path:
        return self.directory / "chunks" / f"{chunk.key}.npz"

    def _read_back(self) -> None:
        """Read every chunk file of the plan; keep the sound ones, say why each other one is damaged."""
        for chunk in self.plan.chunks():
            path = self._path(chunk)
            if not os.path.lexists(path):
                continue
            try:
                self._found[chunk.key] = self._read(chunk, path)
            except _Damaged as exc:
                if os.path.exists(path) and not os.path.isfile(path):
                    self._blocked.add(chunk.key)
                self.damaged.append(self._damage(chunk, str(exc)))

    def _read(self, chunk: Chunk, path: Path) -> dict[str, np.ndarray]:
        """The records of a chunk file that passes every check, else :class:`_Damaged` saying why."""
        raw = read_bytes(path, MAX_CHUNK_BYTES, _Damaged, "the chunk file")
        arrays = npz_arrays(raw, MAX_CHUNK_BYTES, lambda reason: _Damaged(f"{str(path)!r}: {reason}"))
        digest = arrays.pop(CHECKSUM, None)
        if digest is None:
            raise _Damaged(f"{str(path)!r} carries no checksum (an older sipfbm wrote it)")
        if digest.shape != () or digest.dtype.kind != "U" or str(digest) != chunk_digest(
                self._plan_sha256, chunk.key, arrays):
            raise _Damaged(f"{str(path)!r} does not match its checksum")
        try:
            check_records(self.plan, chunk, arrays)
        except StateError as exc:
            raise _Damaged(f"{str(path)!r}: {exc}") from None
        return arrays

    def _damage(self, chunk: Chunk, reason: str) -> str:
        """The line that says a chunk is damaged and runs again."""
        where = (f"chunk {chunk.lo // CHUNK_RUNS + 1} of {self.plan.controllers[chunk.controller]}/"
                 f"{self.plan.criteria[chunk.criterion]} (runs {chunk.lo}-{chunk.hi - 1})")
        stored = ("; it is not stored while that is there" if chunk.key in self._blocked else "")
        return f"{where} is damaged ({reason}); recomputing it{stored}"

    def load(self, chunk: Chunk) -> dict[str, np.ndarray] | None:
        """The records of a chunk finished before (read and checked when the store was opened), or None.

        Parameters
        ----------
        chunk : Chunk

        Returns
        -------
        dict of numpy.ndarray or None
            None: not finished, or its file was damaged (:attr:`damaged`).
        """
        return self._found.get(chunk.key)

    def save(self, chunk: Chunk, rec: dict[str, np.ndarray]) -> None:
        """Write a chunk's records with their checksum (atomically); not where a damaged FIFO or directory is.

        Parameters
        ----------
        chunk : Chunk
        rec : dict of numpy.ndarray
        """
        if chunk.key in self._blocked:
            return
        arrays = {name: np.asarray(rec[name]) for name in RECORDS}
        if "summary" in rec:
            arrays["summary"] = np.asarray(rec["summary"])
        buf = io.BytesIO()
        np.savez(buf, **arrays, **{CHECKSUM: np.array(chunk_digest(self._plan_sha256, chunk.key, arrays))})
        with Staged(self.directory / "chunks") as staged:
            staged.write(f"{chunk.key}.npz", lambda fh: fh.write(buf.getvalue()), binary=True)
            staged.commit()


def _first_difference(theirs, ours: dict) -> str | None:
    """``"KEY: THEIRS there, OURS here"`` for the first setting where two plans differ; None if they agree
    (or ``theirs`` is no plan at all: the caller says so)."""
    if not isinstance(theirs, dict) or theirs == ours:
        return None
    diff = next(k for k in sorted(set(theirs) | set(ours)) if theirs.get(k) != ours.get(k))
    return f"{diff}: {_short(theirs.get(diff), diff)} there, {_short(ours.get(diff), diff)} here"


def _short(value, key: str) -> str:
    """A setting for a one-line message: a plan by its file and hash, anything else by its repr (cut)."""
    if key == "move" and isinstance(value, dict):
        return f"plan {value.get('file')!r} sha256 {str(value.get('sha256'))[:12]}"
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."
