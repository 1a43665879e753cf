"""CasADi functions compiled to C once and cached on disk (the RTI's hot path).

CasADi's SX virtual machine runs about 10 ns per instruction here; the
linearization of a 30-interval horizon is some 1.4 million instructions
(13 ms). Its generated C, compiled with ``cc -O1`` (about 20 s, once), runs the
same in about 1 ms. The shared library is cached under
``$SIPFBM_CACHE_DIR`` (default ``$XDG_CACHE_HOME/sipfbm/casadi`` or
``~/.cache/sipfbm/casadi``), named by the SHA-256 of the generated C source
(which holds the parameters, the horizon and the period as constants), and
written under a temporary name and renamed into place, so concurrent processes
never load a half-written file. Without a C compiler (or if compiling fails)
the function is used as it is, on the virtual machine, and :func:`compiled`
says so.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from sipfbm.core.children import preexec
from sipfbm.optimal.deps import require_casadi


def cache_dir() -> Path:
    """Where compiled functions are kept (see the module docstring).

    Returns
    -------
    pathlib.Path
    """
    env = os.environ.get("SIPFBM_CACHE_DIR")
    if env:
        return Path(env) / "casadi"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sipfbm" / "casadi"


def _build(source: Path, target: Path, compiler: str) -> bool:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        proc = subprocess.run([compiler, "-O1", "-fPIC", "-shared", str(source), "-o", tmp, "-lm"],
                              capture_output=True, timeout=600, preexec_fn=preexec())
        if proc.returncode != 0:
            return False
        os.replace(tmp, target)
        return True
    except (OSError, subprocess.SubprocessError):
        return False
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def compiled(fn, *, enabled: bool = True):
    """``fn`` compiled to C (cached), or ``fn`` itself when that is not possible.

    Parameters
    ----------
    fn : casadi.Function
    enabled : bool
        False: return ``fn`` (the virtual machine).

    Returns
    -------
    (casadi.Function, bool)
        The function to call and whether it is the compiled one.
    """
    ca = require_casadi("NMPC")
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if not enabled or compiler is None:
        return fn, False
    with tempfile.TemporaryDirectory() as tmp:
        name = f"{fn.name()}.c"
        gen = ca.CodeGenerator(name, {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp) / name
        digest = hashlib.sha256(source.read_bytes() + compiler.encode()).hexdigest()[:24]
        target = cache_dir() / f"{fn.name()}-{digest}.so"
        if not target.exists():
            try:
                ok = _build(source, target, compiler)
            except OSError:
                ok = False
            if not ok:
                return fn, False
    return ca.external(fn.name(), str(target)), True
