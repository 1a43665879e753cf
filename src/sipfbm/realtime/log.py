"""Per-cycle logs of the real-time loop (CSV), flushed so that a crash loses at most 100 ms.

Beside each log ``LOG`` a small JSON file ``LOG.json`` describes the run: what
was started (plant, gains, scenario, knocks) as soon as the log is opened, and
the run's summary (stop reason, timing) when the loop ends. It is replaced
atomically, so it is never half-written; :func:`sipfbm.analysis.readers.read_log` uses it
to shade the knocks and mark the stop on the figures.

A disk that fills up during the run: the failing write raises ``OSError``
(the loop stops on it, saying so), the CSV keeps what reached the disk (its
last line may be cut; :func:`~sipfbm.analysis.readers.read_log` reads the complete
rows), and the summary still reaches ``LOG.json``: the space for it is taken
when the log is opened (:data:`SUMMARY_RESERVE` bytes beyond the description,
preallocated in ``LOG.json.tmp``) and the summary is written into that space
and renamed into place.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core.columns import LOG_COLUMNS, TRACKING_LOG_COLUMNS, sidecar_path
from sipfbm.core.outputs import check_replaceable, dumps

#: Rows between flushes (100 ms at 1 kHz).
FLUSH_EVERY = 100
#: Bytes set aside beside the log, beyond the run's description, for the summary written at the end.
SUMMARY_RESERVE = 16384


class LogWriter:
    """Writes :data:`~sipfbm.core.columns.LOG_COLUMNS` rows (:data:`~sipfbm.core.columns.TRACKING_LOG_COLUMNS` for a tracking run); flushes every
    :data:`FLUSH_EVERY` rows and on close.

    Parameters
    ----------
    path : str or Path
        The CSV log (created or truncated).
    info : mapping, optional
        What the run is (JSON-ready): written at once to :func:`~sipfbm.core.columns.sidecar_path`,
        e.g. ``{"plant": "sim", "gains": "paper", "knocks": [{"t": 6.0,
        "duration": 0.02, ...}]}`` (knock times in s on the log's clock).
    tracking : bool
        Keyword-only: a tracking run's log, with the :data:`~sipfbm.core.columns.REFERENCE_COLUMNS` after the others.

    Attributes
    ----------
    columns : tuple of str
        The header: :data:`~sipfbm.core.columns.LOG_COLUMNS` or :data:`~sipfbm.core.columns.TRACKING_LOG_COLUMNS`.
    error : OSError or None
        The first failure to write the CSV (None while all is well).
    """

    def __init__(self, path: str | Path, info: Mapping[str, Any] | None = None, *, tracking: bool = False) -> None:
        self.path = Path(path)
        self.info = dict(info or {})
        self.columns = TRACKING_LOG_COLUMNS if tracking else LOG_COLUMNS
        self.error: OSError | None = None
        for target in (self.path, sidecar_path(self.path)):  # a FIFO would block the run; a device be replaced
            check_replaceable(target)
        self._fh: io.TextIOWrapper = self.path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)
        self._w.writerow(self.columns)
        self._fh.flush()
        self._rows = 0
        description = self._write_sidecar({"run": self.info})
        self._reserved = self._reserve(len(description) + SUMMARY_RESERVE)

    def _tmp(self) -> Path:
        side = sidecar_path(self.path)
        return side.with_name(side.name + ".tmp")

    def _write_sidecar(self, content: dict) -> bytes:
        data = (dumps(content, indent=2, default=str) + "\n").encode("utf-8")
        tmp = self._tmp()
        try:
            tmp.write_bytes(data)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
        os.replace(tmp, sidecar_path(self.path))  # atomic: the file is the old one or the new one, never half
        return data

    def _reserve(self, size: int) -> bool:
        """Preallocate the summary's file; False where the file system cannot (then finish() writes anew)."""
        try:
            fd = os.open(self._tmp(), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError:
            return False
        try:
            os.posix_fallocate(fd, 0, size)
            return True
        except (OSError, AttributeError):
            return False
        finally:
            os.close(fd)

    def finish(self, summary: Mapping[str, Any]) -> None:
        """Record the run's summary in the sidecar, beside the run's info (atomically, in the reserved space).

        Parameters
        ----------
        summary : mapping
            JSON-ready (``stop_reason``, timing, ...); non-finite numbers are written as null.

        Raises
        ------
        OSError
            The summary could not be written (the description stays as it was).
        """
        content = {"run": self.info, "summary": dict(summary)}
        if not self._reserved:
            self._write_sidecar(content)
            return
        data = (dumps(content, indent=2, default=str) + "\n").encode("utf-8")
        tmp = self._tmp()
        try:
            with open(tmp, "r+b") as fh:  # into the space taken at the start: no new blocks on a full disk
                fh.write(data)
                fh.truncate(len(data))
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
        self._reserved = False
        os.replace(tmp, sidecar_path(self.path))

    def row(self, values) -> None:
        """Append one cycle.

        Parameters
        ----------
        values : sequence
            One value per column of :attr:`columns`, in that order.

        Raises
        ------
        OSError
            The CSV could not be written (e.g. ``ENOSPC``); kept in :attr:`error`.
        """
        try:
            self._w.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in values])
            self._rows += 1
            if self._rows % FLUSH_EVERY == 0:
                self._fh.flush()
        except OSError as exc:
            self.error = self.error or exc
            raise

    def close(self) -> None:
        """Flush and close the CSV (the sidecar is complete after each write); the file is closed whatever happens.

        Raises
        ------
        OSError
            The last rows could not be written, unless :attr:`error` already
            holds a failure (the rows after it are known to be lost).
        """
        if self._fh.closed:
            return
        try:
            self._fh.close()  # flushes; closes the file even when the flush fails
        except OSError as exc:
            if self.error is None:
                self.error = exc
                raise

    def release(self) -> None:
        """Give back the space set aside for the summary, if :meth:`finish` did not use it (nothing to do after it)."""
        if self._reserved:
            self._reserved = False
            self._tmp().unlink(missing_ok=True)

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.close()
        finally:
            self.release()
