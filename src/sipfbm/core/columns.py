"""The columns of the files sipfbm writes, and where a run log's description sits: one place for writers and readers.

A simulated trajectory's CSV (:meth:`sipfbm.sim.trajectory.Trajectory.to_csv`) and a 1 kHz run's log
(:class:`sipfbm.realtime.log.LogWriter`) are read back by :mod:`sipfbm.analysis.readers`; all three take
their headers from here.
"""

from __future__ import annotations

from pathlib import Path

from sipfbm.core import state as S

#: Header of the CSV written by :meth:`~sipfbm.sim.trajectory.Trajectory.to_csv`.
CSV_COLUMNS = ("t",) + S.STATE_NAMES + ("beta1", "beta2", "tau1", "tau2", "xb", "yb")
#: The columns a tracking run adds, to a trajectory's CSV and to a run log: where the reference put the
#: base at ``t``, m (what the supervisor measured the base against).
REFERENCE_COLUMNS = ("xb_ref", "yb_ref")
#: Header of the CSV of a tracking run (a trajectory with a ``reference``).
TRACKING_CSV_COLUMNS = CSV_COLUMNS + REFERENCE_COLUMNS

#: Columns of a run log. ``t`` is the plant's clock (s since the drives were
#: enabled), the angles are the (quantized) readings, the rates the estimates;
#: ``tau1, tau2`` were sent, ``tau1_cmd, tau2_cmd`` were asked by the controller
#: (NaN if it did not return two numbers); ``tripped`` is 1 on the cycle at which
#: the supervisor stopped the run (zero torque sent; the reason is in ``LOG.json``).
LOG_COLUMNS = (("t",) + S.Q_NAMES + tuple(f"{n}_est" for n in S.STATE_NAMES[4:]) +
               ("tau1", "tau2", "tau1_cmd", "tau2_cmd", "t_loop", "period_us", "late_us", "compute_us",
                "lost", "tripped"))
#: Columns of a tracking run's log.
TRACKING_LOG_COLUMNS = LOG_COLUMNS + REFERENCE_COLUMNS


def sidecar_path(path: str | Path) -> Path:
    """The run description beside a log: ``LOG.json``.

    Parameters
    ----------
    path : str or Path
        The CSV log.

    Returns
    -------
    pathlib.Path
        ``path`` with ``.json`` appended.
    """
    return Path(str(path) + ".json")
