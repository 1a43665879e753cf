"""Reading the project's TOML files (parameters, scenarios, calibrations) with one set of errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """Parse the TOML file at ``path``; any failure raises ``error`` naming ``what`` and the path.

    Parameters
    ----------
    path : str or Path
    error : exception type
        Raised (with a one-line message) when the file cannot be read or parsed.
    what : str
        What the file is, for the message ("parameter file", ...).
    """
    from sipfbm.core.files import MAX_TOML_BYTES, read_text

    text = read_text(path, MAX_TOML_BYTES, error, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{what} {str(path)!r} is not valid TOML for sipfbm: its arrays or tables are nested too "
                    "deeply") from None
