"""The ``sipfbm`` command: one module per command group over the library."""

from sipfbm.cli.commands import main

__all__ = ["main"]
