"""Reading results back: a ``trajectory.csv`` of ``sipfbm simulate`` or a run log of ``sipfbm run``."""

from __future__ import annotations

from pathlib import Path

from .errors import StateError
from .trajectory import CSV_COLUMNS, Trajectory


def read_run(path: str | Path, params=None) -> Trajectory:
    """The run in ``path``, a ``trajectory.csv`` or a run log, told apart by the header.

    Parameters
    ----------
    path : str or Path
    params : Parameters, optional
        The rig's parameters for a run log that does not record its own.

    Raises
    ------
    StateError
        The file cannot be read, or is neither kind (the message names the line or the reason).
    """
    from .realtime.log import read_log

    from ._files import MAX_CSV_BYTES, check_regular

    path = check_regular(path, MAX_CSV_BYTES, StateError, "the run")
    try:
        with path.open(encoding="utf-8-sig") as fh:
            header = fh.readline().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise StateError(f"cannot read {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if header == ",".join(CSV_COLUMNS):
        return Trajectory.from_csv(path)
    return read_log(path, params=params)
