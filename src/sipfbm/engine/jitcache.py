"""Numba's disk cache, kept fresh for the whole compiled chain (not only each function's own file).

Numba stamps a cached function with the modification time and size of the
file that defines it, and trusts the cache while that stamp holds. A kernel
compiled from several files (``kernels.dynamics_core`` inlines
``scalar_dynamics``, the generated ``generated.forward_terms_s`` and the closure rule of ``kinematics.py``; the
sampled loop, the events, the lockstep and the continuous loop call
``kernels``) would keep its old machine code after a regeneration of
``numeric_generated.py``, an edit of the closure rule, or an upgrade that changed
only those files.

:func:`njit` is ``numba.njit(cache=True, ...)`` whose stamp also carries the
SHA-256 of every file in :data:`KERNEL_SOURCES` (their contents, not their
times): any change to any of them makes every cached kernel of the package
stale at once, and numba compiles it again on its next call. If numba's
internals ever stop offering the stamp (a future numba), caching is turned off
for these kernels rather than risk a stale one (``tests/test_jitcache.py``
pins the mechanism on the numba this package is tested with).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Callable

import numba


def _defer_blas_probe() -> None:
    """Import numba's array functions without their import-time BLAS probe (SciPy's linalg, 0.26 s).

    ``numba.np.arraymath`` asks at import whether a BLAS is there by importing
    ``scipy.linalg.cython_blas``, which imports all of ``scipy.linalg``; every
    process that runs a compiled kernel pays that, although no kernel of this
    package calls BLAS. SciPy is a dependency of this package, so the answer is
    known: the probe is made to fail fast (the module is marked absent for the
    one import), and its answer is then set to what it would have been. Every
    numba feature that uses BLAS imports it itself when it is compiled
    (``numba.np.linalg.ensure_blas``), so nothing else changes (tested).
    Where SciPy's linalg or numba's array functions are already imported, nothing is done.
    """
    probe = "scipy.linalg.cython_blas"
    if "numba.np.arraymath" in sys.modules or probe in sys.modules:
        return
    sys.modules[probe] = None  # type: ignore[assignment]  # an import of it raises ImportError at once
    try:
        import numba.np.arraymath as arraymath
    finally:
        if sys.modules.get(probe, 0) is None:
            del sys.modules[probe]
    arraymath._HAVE_BLAS = True


_defer_blas_probe()

#: The package's files whose code or constants end up in compiled kernels.
#: Paths relative to the package's root.
KERNEL_SOURCES = ("model/numeric_generated.py", "model/kinematics.py", "core/stops.py", "engine/sincos.py",
                  "engine/scalar_dynamics.py", "engine/jitcache.py", "engine/kernels.py", "engine/events.py",
                  "engine/sensing.py", "engine/simloop.py", "engine/lockstep.py", "engine/continuous.py")

_HERE = Path(__file__).resolve().parent.parent
_digest: str | None = None


def sources_digest(paths=None) -> str:
    """SHA-256 of the contents of ``paths`` (default: :data:`KERNEL_SOURCES` in this package), in order.

    Parameters
    ----------
    paths : sequence of str or pathlib.Path, optional
        Files to hash; each contributes its name and its bytes (a missing file, its name only).

    Returns
    -------
    str
        The hex digest.
    """
    h = hashlib.sha256()
    for path in (paths if paths is not None else [_HERE / name for name in KERNEL_SOURCES]):
        path = Path(path)
        h.update(path.name.encode() + b"\0")
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"<missing>")
        h.update(b"\0")
    return h.hexdigest()


def _package_digest() -> str:
    global _digest
    if _digest is None:
        _digest = sources_digest()
    return _digest


def stamp_with(dispatcher, digest: str) -> bool:
    """Make ``dispatcher``'s disk cache valid only for ``digest``; False (caching off) if numba cannot.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        A function compiled with ``cache=True``, not yet called.
    digest : str
        What its cache must match besides numba's own stamp (the sources' digest).

    Returns
    -------
    bool
        True if the cache is kept with the extended stamp; False if this numba
        has no such stamp, in which case the dispatcher does not cache at all.
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        cache_file._source_stamp = (cache_file._source_stamp, digest)
        return True
    from numba.core.caching import NullCache

    dispatcher._cache = NullCache()
    return False


def njit(*, sources=None, **options) -> Callable:
    """``numba.njit(cache=True, **options)`` whose cache also depends on ``sources``' contents.

    Parameters
    ----------
    sources : sequence of str or pathlib.Path, optional
        The files the kernel is compiled from; default :data:`KERNEL_SOURCES` of this package.
    **options : dict
        Numba's options (``nogil``, ``error_model``, ``parallel``, ...).

    Returns
    -------
    callable
        A decorator, as ``numba.njit(...)``.
    """
    def decorate(func):
        dispatcher = numba.njit(cache=True, **options)(func)
        stamp_with(dispatcher, _package_digest() if sources is None else sources_digest(sources))
        return dispatcher

    return decorate
