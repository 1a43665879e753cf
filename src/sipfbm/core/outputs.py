"""Writing results so that nothing a user has is lost or left half-written.

Every file is written to a temporary file in its own directory and renamed into
place (a rename within one file system is atomic). The outputs of one command
are staged together and renamed only when all of them were written, so a run
that fails (a full disk, a bad figure) leaves the previous run's files intact
and consistent. Errors name the file.

The renames of several files are not one atomic step: a process killed between
two of them would leave a new ``trajectory.csv`` beside an old ``summary.json``.
A run's directory therefore carries a manifest (:data:`MANIFEST`): marked
"replacing" before the first rename, and written last with the SHA-256 of every
file of the run. :func:`check_manifest` (called by the readers that take two
files of a run together, e.g. ``identify``: the CSV and its summary's ``dt``)
refuses a file that does not belong to the run the manifest describes, or a
directory whose replacement was interrupted.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Callable, IO, Iterator

from sipfbm.core.files import kind_of
from sipfbm.core.errors import SipfbmError


class OutputError(SipfbmError):
    """An output could not be written; the message names the file and the reason."""


#: The manifest of a run's directory: which run its files belong to (see the module docstring).
MANIFEST = ".sipfbm-run.json"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_replaceable(target: str | Path) -> Path:
    """Refuse an output path that exists and is not a regular file (a directory, FIFO, device or socket).

    An output replaces only a regular file (or a symbolic link to one): renaming a new
    file over a device node would destroy it (``-o /dev/full`` run as root), and opening
    a FIFO would block until someone reads it.

    Parameters
    ----------
    target : str or Path
        The file about to be written.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    OutputError
        ``cannot write '...': it exists and is a FIFO (an output replaces only a regular file)``.
    """
    target = Path(target)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return target  # nothing there (or a parent that is a file: the write itself says so)
    except OSError as exc:
        raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
    if not stat.S_ISREG(mode):
        raise OutputError(f"cannot write {str(target)!r}: it exists and is {kind_of(mode)} "
                          "(an output replaces only a regular file)")
    return target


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
    manifest : bool
        The files are one run's: :meth:`commit` marks the directory's :data:`MANIFEST` "replacing"
        before the first rename and writes it last with every file's SHA-256.
    """

    def __init__(self, directory: str | Path, *, manifest: bool = False) -> None:
        self.directory = Path(directory)
        self.manifest = manifest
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
        target = check_replaceable(self.directory / name)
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
        for _, target in self._staged:
            check_replaceable(target)  # again: something may have been made there while the files were written
        hashes = {target.name: _sha256(tmp) for tmp, target in self._staged} if self.manifest else {}
        if self.manifest:
            self._write_manifest({"state": "replacing"})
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
        if self.manifest:
            self._write_manifest({"state": "complete", "files": hashes})
        return targets

    def _write_manifest(self, content: dict) -> None:
        target = check_replaceable(self.directory / MANIFEST)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f"{MANIFEST}.", suffix=".tmp", dir=self.directory)
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(json.dumps(content, indent=1) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None

    def discard(self) -> None:
        """Remove the temporary files that were not committed."""
        for tmp, _ in self._staged:
            try:
                tmp.unlink()
            except OSError:
                pass
        self._staged.clear()


def check_manifest(path: str | Path, error: type[SipfbmError]) -> None:
    """Refuse ``path`` if its directory's :data:`MANIFEST` says it is not the run's file.

    A directory without a manifest (written by something else, or by an older sipfbm) is
    taken as it is.

    Parameters
    ----------
    path : str or Path
        A file of a run's directory (e.g. ``trajectory.csv``).
    error : type
        What to raise (the reader's own error class, e.g. StateError).

    Raises
    ------
    error
        The directory's files were being replaced when the writer stopped, or ``path`` differs from
        the file the manifest lists (files of two runs side by side).
    """
    path = Path(path)
    manifest = path.with_name(MANIFEST)
    try:
        if os.stat(manifest).st_size > (1 << 20):
            raise error(f"{str(manifest)!r} is not a sipfbm manifest (over 1 MiB)")
        content = json.loads(manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return
    except (OSError, ValueError) as exc:
        raise error(f"{str(manifest)!r} cannot be read ({exc}); run the command that wrote "
                    f"{str(path.parent)!r} again") from None
    if not isinstance(content, dict) or content.get("state") != "complete":
        raise error(f"{str(path)!r}: the run that wrote {str(path.parent)!r} stopped while replacing its files, so "
                    "they may belong to two runs; run it again")
    files = content.get("files")
    expected = files.get(path.name) if isinstance(files, dict) else None
    if expected is not None and _sha256(path) != expected:
        raise error(f"{str(path)!r} is not the file of the run that wrote {str(path.parent)!r} (its manifest, "
                    f"{MANIFEST}, lists another): the files there are of two runs; run it again")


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


@contextlib.contextmanager
def staged_path(target: str | Path, suffix: str) -> Iterator[Path]:
    """A temporary path beside ``target``, renamed to ``target`` if the ``with`` block succeeds.

    For writers that take a file name rather than an open file (an encoder writing a
    video, a tool choosing the format by the suffix).

    Parameters
    ----------
    target : str or Path
        The file to write (refused if it exists and is not a regular file).
    suffix : str
        Suffix of the temporary file (tools choose the format by it, e.g. ``".mp4"``).

    Yields
    ------
    Path
        Write the file here.

    Raises
    ------
    OutputError
        ``target`` is not a regular file, the directory cannot be written, or the rename fails (naming ``target``).
    """
    target = check_replaceable(target)
    directory = prepare_directory(target.parent if str(target.parent) else ".")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=directory)
    except OSError as exc:
        raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; an output gets the usual mode
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        check_replaceable(target)
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(f"cannot write {str(target)!r}: {_reason(exc)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
