"""Opening a user's input file safely: a regular file of bounded size, or a one-line error.

A FIFO would block a reader forever and ``/dev/zero`` would fill the memory, so
both are refused before they are opened; so is a file larger than its kind
can be. A UTF-8 byte-order mark is accepted.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

#: Largest TOML file (parameters, scenario, calibration), bytes.
MAX_TOML_BYTES = 1 << 20
#: Largest CSV file (a trajectory or a run log: an hour at 1 kHz is about 0.4 GB), bytes.
MAX_CSV_BYTES = 4 << 30


def check_regular(path: str | Path, max_bytes: int, error: type[Exception], what: str) -> Path:
    """``path`` if it names a regular file of at most ``max_bytes``; else ``error`` saying why.

    Parameters
    ----------
    path : str or Path
    max_bytes : int
        Largest size accepted, bytes.
    error : exception type
        Raised with a one-line message naming ``what`` and the path.
    what : str
        What the file is ("parameter file", "run log", ...).
    """
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise error(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a directory" if stat.S_ISDIR(info.st_mode) else "a FIFO" if stat.S_ISFIFO(info.st_mode) else \
            "a device or special file"
        raise error(f"cannot read {what} {str(path)!r}: it is {kind}, not a regular file")
    if info.st_size > max_bytes:
        raise error(f"cannot read {what} {str(path)!r}: {info.st_size} bytes, more than such a file can be "
                    f"({max_bytes} bytes)")
    return path


def read_text(path: str | Path, max_bytes: int, error: type[Exception], what: str) -> str:
    """The UTF-8 text (a byte-order mark dropped) of a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : str or Path
    max_bytes : int
    error : exception type
    what : str
        As for :func:`check_regular`.
    """
    path = check_regular(path, max_bytes, error, what)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"cannot read {what} {str(path)!r}: more than {max_bytes} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} {str(path)!r}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
