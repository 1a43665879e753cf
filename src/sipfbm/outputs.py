"""Writing results so that nothing a user has is lost or left half-written.

Every file is written to a temporary file in its own directory and renamed into
place (a rename within one file system is atomic). The outputs of one command
are staged together and renamed only when all of them were written, so a run
that fails (a full disk, a bad figure) leaves the previous run's files intact
and consistent. Errors name the file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, IO

from .errors import SipfbmError


class OutputError(SipfbmError):
    """An output could not be written; the message names the file and the reason."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, so that ``json.dumps`` writes valid JSON.

    Parameters
    ----------
    value : any JSON-like value (dicts, lists, tuples, floats, ...)

    Returns
    -------
    The same structure; NaN and +-inf become None (JSON null).
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` that never writes NaN or Infinity (they become null).

    Parameters
    ----------
    value : any JSON-like value
    **kwargs : dict
        Passed to :func:`json.dumps` (e.g. ``indent``).
    """
    return json.dumps(finite_json(value), allow_nan=False, **kwargs)


class Staged:
    """Files written under temporary names and renamed into place together by :meth:`commit`.

    Use as a context manager: leaving it without :meth:`commit` (an exception)
    removes the temporary files and leaves the targets as they were.

    Parameters
    ----------
    directory : str or Path
        Where the files go (created with its parents if missing).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self._staged: list[tuple[Path, Path]] = []  # (temporary, target)

    def __enter__(self) -> "Staged":
        prepare_directory(self.directory)
        return self

    def __exit__(self, kind, exc, tb) -> None:
        self.discard()

    def write(self, name: str, write: Callable[[IO], None], *, binary: bool = False) -> Path:
        """Stage ``name``: ``write(fh)`` fills a temporary file beside its target.

        Parameters
        ----------
        name : str
            File name in :attr:`directory`.
        write : callable
            Called with the open temporary file.
        binary : bool
            Open it in binary mode (else UTF-8 text).

        Returns
        -------
        Path
            The target path (written by :meth:`commit`).
        """
        target = self.directory / name
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=self.directory)
        except OSError as exc:
            raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
        self._staged.append((Path(tmp), target))
        try:
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; an output gets the usual mode
            with (os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="")) as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
        return target

    def write_text(self, name: str, text: str) -> Path:
        """Stage ``name`` with the content ``text`` (UTF-8).

        Parameters
        ----------
        name : str
            File name in :attr:`directory`.
        text : str
        """
        return self.write(name, lambda fh: fh.write(text))

    def commit(self, *, remove: tuple[str, ...] = ()) -> list[Path]:
        """Rename every staged file into place, then remove the old files named in ``remove``.

        Parameters
        ----------
        remove : tuple of str
            Names in :attr:`directory` that belong to an earlier run and not to this one
            (e.g. its figures when this run draws none).

        Returns
        -------
        list of Path
            The targets, in the order they were staged.
        """
        targets = []
        for tmp, target in self._staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
            targets.append(target)
        self._staged.clear()
        for name in remove:
            path = self.directory / name
            if path.is_file() and path not in targets:
                path.unlink()
        return targets

    def discard(self) -> None:
        """Remove the temporary files that were not committed."""
        for tmp, _ in self._staged:
            try:
                tmp.unlink()
            except OSError:
                pass
        self._staged.clear()


def prepare_directory(directory: str | Path) -> Path:
    """Create ``directory`` (with its parents) if missing and check that a file can be made in it.

    Parameters
    ----------
    directory : str or Path

    Raises
    ------
    OutputError
        ``cannot write to the directory '...': reason``.
    """
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write to the directory {str(directory)!r}: {_reason(exc)}") from None
    return directory


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    Parameters
    ----------
    path : str or Path
    text : str

    Raises
    ------
    OutputError
        Naming ``path``; the file there before is intact.
    """
    path = Path(path)
    with Staged(path.parent if str(path.parent) else ".") as staged:
        staged.write_text(path.name, text)
        staged.commit()
    return path
