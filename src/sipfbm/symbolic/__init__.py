"""Symbolic derivation (SymPy). Never imported by the numeric side at run time.

Needs the ``[symbolic]`` extra: without SymPy, importing this package raises
:class:`~sipfbm.core.extras.MissingExtraError` saying ``pip install 'sipfbm[symbolic]'``.
"""

from sipfbm.core.extras import require

require("sympy", extra="symbolic", purpose="sipfbm.symbolic (the symbolic derivation)", dist="SymPy")
