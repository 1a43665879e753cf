"""Per-cycle logs of the real-time loop (CSV), flushed so that a crash loses at most 100 ms.

Beside each log ``LOG`` a small JSON file ``LOG.json`` describes the run: what
was started (plant, gains, scenario, knocks) as soon as the log is opened, and
the run's summary (stop reason, timing) when the loop ends. It is replaced
atomically, so it is never half-written; :func:`sipfbm.readers.read_log` uses it
to shade the knocks and mark the stop on the figures.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import state as S
from ..outputs import dumps

#: Columns of a run log. ``t`` is the plant's clock (s since the drives were
#: enabled), the angles are the (quantized) readings, the rates the estimates;
#: ``tau1, tau2`` were sent, ``tau1_cmd, tau2_cmd`` were asked by the controller
#: (NaN if it did not return two numbers); ``tripped`` is 1 on the cycle at which
#: the supervisor stopped the run (zero torque sent; the reason is in ``LOG.json``).
LOG_COLUMNS = (("t",) + S.Q_NAMES + tuple(f"{n}_est" for n in S.STATE_NAMES[4:]) +
               ("tau1", "tau2", "tau1_cmd", "tau2_cmd", "t_loop", "period_us", "late_us", "compute_us",
                "lost", "tripped"))

#: Rows between flushes (100 ms at 1 kHz).
FLUSH_EVERY = 100


def sidecar_path(path: str | Path) -> Path:
    """The run description beside a log: ``LOG.json``.

    Parameters
    ----------
    path : str or Path
        The CSV log.
    """
    return Path(str(path) + ".json")


class LogWriter:
    """Writes :data:`LOG_COLUMNS` rows; flushes every :data:`FLUSH_EVERY` rows and on close.

    Parameters
    ----------
    path : str or Path
        The CSV log (created or truncated).
    info : mapping, optional
        What the run is (JSON-ready): written at once to :func:`sidecar_path`,
        e.g. ``{"plant": "sim", "gains": "paper", "knocks": [{"t": 6.0,
        "duration": 0.02, ...}]}`` (knock times in s on the log's clock).
    """

    def __init__(self, path: str | Path, info: Mapping[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.info = dict(info or {})
        self._fh: io.TextIOWrapper = self.path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)
        self._w.writerow(LOG_COLUMNS)
        self._fh.flush()
        self._rows = 0
        self._write_sidecar({"run": self.info})

    def _write_sidecar(self, content: dict) -> None:
        side = sidecar_path(self.path)
        tmp = side.with_name(side.name + ".tmp")
        tmp.write_text(dumps(content, indent=2, default=str) + "\n", encoding="utf-8")
        os.replace(tmp, side)  # atomic: the file is the old one or the new one, never half of either

    def finish(self, summary: Mapping[str, Any]) -> None:
        """Record the run's summary in the sidecar, beside the run's info.

        Parameters
        ----------
        summary : mapping
            JSON-ready (``stop_reason``, timing, ...); non-finite numbers are written as null.
        """
        self._write_sidecar({"run": self.info, "summary": dict(summary)})

    def row(self, values) -> None:
        """Append one cycle.

        Parameters
        ----------
        values : sequence
            One value per column of :data:`LOG_COLUMNS`, in that order.
        """
        self._w.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in values])
        self._rows += 1
        if self._rows % FLUSH_EVERY == 0:
            self._fh.flush()

    def close(self) -> None:
        """Flush and close the CSV (the sidecar is complete after each write)."""
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
