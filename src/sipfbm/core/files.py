"""Opening a user's input file safely: a regular file of bounded size, or a one-line error.

A FIFO would block a reader forever and ``/dev/zero`` would fill the memory, so
both are refused before they are opened; so is a file larger than its kind
can be. A UTF-8 byte-order mark is accepted. The arrays of an ``.npz`` file are
read from its bytes without pickles and within a bound on their unpacked size
(:func:`npz_arrays`).

Every function takes ``error``: an exception class, or any callable that makes the
exception from the one-line message (``lambda m: SettingsError(m, ("plan",))``).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Largest TOML file (parameters, scenario, calibration), bytes.
MAX_TOML_BYTES = 1 << 20
#: Largest CSV file (a trajectory or a run log: an hour at 1 kHz is about 0.4 GB), bytes.
MAX_CSV_BYTES = 4 << 30
#: Most arrays in an ``.npz`` file the package reads (its own files hold at most a dozen).
MAX_NPZ_ARRAYS = 64

#: What raises: an exception class, or a callable ``message -> exception``.
ErrorFactory = Callable[[str], Exception]


#: What a path that is not a regular file is, by its mode (for messages).
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def kind_of(mode: int) -> str:
    """What a file of ``mode`` (``os.stat().st_mode``) is, in words: ``"a FIFO"``, ``"a directory"``, ...

    Parameters
    ----------
    mode : int
    """
    if stat.S_ISREG(mode):
        return "a regular file"
    return next((name for test, name in _KINDS if test(mode)), "a special file")


def check_regular(path: str | Path, max_bytes: int, error: ErrorFactory, what: str) -> Path:
    """``path`` if it names a regular file of at most ``max_bytes``; else ``error`` saying why.

    Parameters
    ----------
    path : str or Path
    max_bytes : int
        Largest size accepted, bytes.
    error : exception class or callable
        Raised (called) with a one-line message naming ``what`` and the path.
    what : str
        What the file is ("parameter file", "run log", ...).
    """
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise error(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise error(f"cannot read {what} {str(path)!r}: it is {kind_of(info.st_mode)}, not a regular file")
    if info.st_size > max_bytes:
        raise error(f"cannot read {what} {str(path)!r}: {info.st_size} bytes, more than such a file can be "
                    f"({max_bytes} bytes)")
    return path


def read_bytes(path: str | Path, max_bytes: int, error: ErrorFactory, what: str) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (read once: what was checked is what is returned).

    Parameters
    ----------
    path : str or Path
    max_bytes : int
    error : exception class or callable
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
    return data


def read_text(path: str | Path, max_bytes: int, error: ErrorFactory, what: str) -> str:
    """The UTF-8 text (a byte-order mark dropped) of a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : str or Path
    max_bytes : int
    error : exception class or callable
    what : str
        As for :func:`check_regular`.
    """
    data = read_bytes(path, max_bytes, error, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} {str(path)!r}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def npz_arrays(raw: bytes, max_bytes: int, error: ErrorFactory) -> dict[str, Any]:
    """The arrays of the ``.npz`` file whose bytes are ``raw``, by name; never unpickled.

    Refused, with ``error(reason)`` (the reason, e.g. ``"not an .npz file: BadZipFile: File is not
    a zip file"``, for the caller to place after the file's name): bytes that are not a zip file
    (empty, truncated, another format), more than :data:`MAX_NPZ_ARRAYS` members or a member that is
    not an ``.npy`` array, members of more than ``max_bytes`` in all once unpacked (a small compressed
    file can unpack to gigabytes), an array of Python objects (NumPy would unpickle it), or a
    member that does not decode (a bad CRC, a header that promises more data than there is).

    Parameters
    ----------
    raw : bytes
        The file's content (:func:`read_bytes`).
    max_bytes : int
        Largest unpacked size of all its arrays, bytes.
    error : exception class or callable
        Called with the reason.

    Returns
    -------
    dict of numpy.ndarray
    """
    import io
    import zipfile
    import zlib

    import numpy as np

    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            members = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise error(f"not an .npz file: {type(exc).__name__}: {exc}") from None
    strays = [m.filename for m in members if not m.filename.endswith(".npy")]
    if len(members) > MAX_NPZ_ARRAYS or strays:
        what = f"{len(members)} members" if not strays else f"the member {strays[0]!r}"
        raise error(f"not an .npz file of arrays: {what}")
    unpacked = sum(m.file_size for m in members)
    if unpacked > max_bytes:
        raise error(f"its arrays unpack to {unpacked} bytes, more than such a file can hold ({max_bytes} bytes)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, EOFError, KeyError, TypeError, RuntimeError,
            NotImplementedError, MemoryError) as exc:  # what NumPy and zipfile raise on bytes that lie
        raise error(f"not an .npz file of plain arrays: {type(exc).__name__}: {exc}") from None
