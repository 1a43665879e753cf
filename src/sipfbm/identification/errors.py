"""The identification's error: the logs cannot determine the parameters asked for, or a fit cannot be used."""

from __future__ import annotations

from sipfbm.core.errors import SipfbmError


class IdentificationError(SipfbmError, ValueError):
    """The logs cannot determine the parameters asked for ("not identifiable: ..."), or a fit cannot be used."""
