"""Numba's disk cache cannot go stale: every cached kernel's stamp carries the digest of the compiled chain."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba

import sipfbm
from sipfbm.engine import jitcache as _jitcache

PACKAGE = Path(sipfbm.__file__).resolve().parent
KERNEL_MODULES = ("kernels", "events", "sensing", "simloop", "lockstep", "continuous")  # of sipfbm.engine


def _cached_dispatchers(module):
    for name, obj in vars(module).items():
        if isinstance(obj, numba.core.registry.CPUDispatcher) and obj._cache.__class__.__name__ != "NullCache":
            if obj.__module__ == module.__name__:
                yield name, obj


def test_every_cached_kernel_is_stamped_with_the_sources_digest():
    import importlib

    digest = _jitcache.sources_digest()
    seen = set()
    for name in KERNEL_MODULES:
        module = importlib.import_module(f"sipfbm.engine.{name}")
        for fname, disp in _cached_dispatchers(module):
            stamp = disp._cache._cache_file._source_stamp
            assert isinstance(stamp, tuple) and stamp[1] == digest, f"{name}.{fname}"
            seen.add(f"{name}.{fname}")
    # The walk found the entry points (not a vacuous pass).
    assert {"kernels.dynamics_core", "kernels.forward_one", "kernels.observables_batch", "simloop.run_linear",
            "lockstep.step_lanes", "lockstep.sweep_linear", "continuous.run_lqr", "continuous._rhs"} <= seen


def test_no_module_caches_kernels_with_numbas_own_stamp():
    """A kernel module must decorate through _jitcache.njit, never numba.njit(cache=True)."""
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "cache=True" not in text or path.name == "jitcache.py", path


def test_the_digest_covers_every_package_module_the_kernel_modules_import():
    """A kernel compiled from a module outside KERNEL_SOURCES could go stale: the import graph is checked."""
    # What the kernels compile comes from these; the rest (errors, params, state) is Python-side only
    # (its own imports are not followed).
    python_only = {"core/errors.py", "core/params.py", "core/state.py"}
    modules = {str(p.relative_to(PACKAGE))[:-3].replace("/", "."): str(p.relative_to(PACKAGE))
               for p in PACKAGE.rglob("*.py") if p.name != "__init__.py"}
    todo, seen = [f"engine/{m}.py" for m in KERNEL_MODULES], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        if name in python_only:
            continue
        tree = ast.parse((PACKAGE / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sipfbm"):
                inner = node.module.removeprefix("sipfbm").lstrip(".")
                for alias in node.names:
                    target = f"{inner}.{alias.name}".lstrip(".")
                    target = target if target in modules else inner
                    if target in modules:
                        todo.append(modules[target])
    # The walk followed the imports (not a vacuous pass): the generated kernels are reached.
    assert "model/numeric_generated.py" in seen
    assert seen - python_only <= set(_jitcache.KERNEL_SOURCES), seen - python_only - set(_jitcache.KERNEL_SOURCES)


def test_editing_a_dependency_recompiles_a_cached_kernel(tmp_path):
    """In a fresh process: a kernel reads a constant from another file; after an edit of that file
    (not of the kernel's own), numba's plain cache returns the old value, _jitcache's the new one."""
    (tmp_path / "dep.py").write_text("VALUE = 1.0\n")
    (tmp_path / "kern.py").write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(PACKAGE.parent)!r})
        import numba
        from sipfbm.engine import jitcache as _jitcache
        import dep

        @numba.njit(cache=True)
        def plain():
            return dep.VALUE

        @_jitcache.njit(sources=[{str(tmp_path / 'dep.py')!r}, __file__])
        def stamped():
            return dep.VALUE

        print(plain(), stamped())
    """))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}

    def run():
        out = subprocess.run([sys.executable, str(tmp_path / "kern.py")], env=env, capture_output=True,
                             text=True, check=True)
        return out.stdout.split()

    assert run() == ["1.0", "1.0"]
    (tmp_path / "dep.py").write_text("VALUE = 2.0\n")
    assert run() == ["1.0", "2.0"]  # numba's own stamp sees only kern.py: stale


def _in_fresh_process(code: str) -> str:
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                          timeout=600).stdout


def test_numba_blas_probe_deferred_without_changing_what_numba_can_do():
    # The kernels' module loads numba's array functions without importing SciPy's linalg; numba still
    # knows BLAS is there (the probe's answer), and np.dot / np.correlate still compile and agree with NumPy.
    out = _in_fresh_process(
        "import sys, numpy as np\n"
        "import sipfbm.engine.jitcache\n"
        "import numba, numba.np.arraymath as am\n"
        "print('linalg' if 'scipy.linalg' in sys.modules else 'no-linalg', am._HAVE_BLAS)\n"
        "f = numba.njit(lambda a, b: (np.dot(a, b), np.correlate(a, b)))\n"
        "a, b = np.arange(5.0), np.linspace(-1, 2, 5)\n"
        "d, c = f(a, b)\n"
        "print(abs(d - np.dot(a, b)) < 1e-12, np.allclose(c, np.correlate(a, b), rtol=0, atol=1e-12))\n"
        "import scipy.linalg.cython_blas\n"
        "print('cython_blas', sys.modules['scipy.linalg.cython_blas'] is not None)\n")
    assert out.split() == ["no-linalg", "True", "True", "True", "cython_blas", "True"]


def test_the_main_job_does_not_import_scipy_linalg():
    # The paper's simulation with its printed gains needs no SciPy linear algebra (0.26 s of start-up).
    out = _in_fresh_process(
        "import sys\n"
        "from sipfbm import scenario as sc\n"
        "sc.run(sc.load('paper-simulation'), t_final=0.05).summary()\n"
        "print('scipy.linalg' in sys.modules)\n")
    assert out.split()[-1] == "False"
