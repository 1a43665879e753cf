"""Code generation: SymPy expressions of the SIP+FBM -> ``sipfbm/model/numeric_generated.py``.

The generated module holds plain-Python functions on ``math`` scalars, each
writing into a preallocated output array. They run as they are (used by the
linearization, so that ``sipfbm gains`` needs no JIT) and are compiled by numba
in :mod:`sipfbm.engine.kernels` for the fast paths.

Run ``sipfbm codegen`` to regenerate, ``sipfbm codegen --check`` to verify that
the committed file matches what the derivation produces now.
"""

from __future__ import annotations

import ast
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from sipfbm.core.params import EXTENSION_NAMES, PARAM_NAMES
from sipfbm.core.state import RHO_NAMES, RHO_OF_Q
from sipfbm.symbolic import extensions as ext
from sipfbm.symbolic import model as mdl

GENERATED_PATH = Path(__file__).resolve().parent.parent / "model" / "numeric_generated.py"
_SOURCES = (
    Path(__file__).resolve(),
    Path(mdl.__file__).resolve(),
    Path(mdl.cc.__file__).resolve(),
    Path(ext.__file__).resolve(),
)


@dataclass(frozen=True)
class Kernel:
    """One generated function ``name(args..., p, out...)`` filling each output array.

    ``build`` returns one matrix, or a tuple of matrices for several outputs
    (named by ``outputs``) that share common subexpressions.

    Attributes
    ----------
    name : str
        Name of the generated function.
    doc : str
        Its docstring (generated into ``numeric_generated.py``: part of the code, not
        of this module's documentation).
    args : tuple of str
        Its inputs before ``p``, among ``"rho"`` and ``"rhod"``.
    build : callable
        Returns the SymPy matrix (or tuple of matrices) to generate.
    outputs : tuple of str
        Names of the output arrays, one per matrix of ``build``.
    """

    name: str
    doc: str
    args: tuple[str, ...]  # among "rho", "rhod"
    build: Callable[[], sp.Matrix | tuple[sp.Matrix, ...]]
    outputs: tuple[str, ...] = ("out",)


def _forward_terms():
    """M, C rhod, g and Rdot qd together, so that they share sines and cosines."""
    qd = sp.Matrix([mdl.rhod[i] for i in RHO_OF_Q])
    return (mdl.mass_matrix(), mdl.coriolis_matrix() * mdl.rhod,
            mdl.gravity_vector(), mdl.projection_matrix_rate() * qd)


KERNELS: tuple[Kernel, ...] = (
    Kernel("forward_terms", "What forward dynamics needs besides R, in one pass: M (6, 6), "
           "C rhod (6,), g (6,) and Rdot qd (6,) with qd = rhod[[0, 2, 3, 4]] (rhod must be R qd).",
           ("rho", "rhod"), _forward_terms, ("M", "Crhod", "gvec", "Rdot_qd")),
    Kernel("mass_matrix", "M(rho), eq. (8); out shape (6, 6).", ("rho",), mdl.mass_matrix),
    Kernel("coriolis_matrix", "C(rho, rhod) by Christoffel symbols, eqs. (10)-(11); out (6, 6).",
           ("rho", "rhod"), mdl.coriolis_matrix),
    Kernel("gravity", "g(rho) = dU/drho, eq. (9); out (6,).", ("rho",), mdl.gravity_vector),
    Kernel("gravity_jacobian", "dg/drho (the Hessian of U); out (6, 6).", ("rho",),
           lambda: mdl.gravity_vector().jacobian(list(mdl.rho))),
    Kernel("constraint", "gamma(rho): tip of link 2 minus tip of link 3, m; out (2,).", ("rho",),
           mdl.constraints),
    Kernel("constraint_jacobian", "D(rho) = d gamma/d rho; out (2, 6).", ("rho",),
           mdl.constraint_jacobian),
    Kernel("constraint_bias", "Ddot(rho, rhod) rhod, the velocity term of the acceleration-level "
           "constraint D rhodd + Ddot rhod = 0; out (2,).", ("rho", "rhod"),
           lambda: mdl.cc.time_derivative(mdl.constraint_jacobian(), list(mdl.rho), list(mdl.rhod))
           * mdl.rhod),
    Kernel("projection", "R(rho): rhod = R qd; rows of q are I, rows of beta J_beta; out (6, 4).",
           ("rho",), mdl.projection_matrix),
    Kernel("projection_rate", "dR/dt(rho, rhod); out (6, 4).", ("rho", "rhod"),
           mdl.projection_matrix_rate),
    Kernel("energy", "[K, U]: kinetic and potential energy, J; out (2,).", ("rho", "rhod"),
           lambda: sp.Matrix([mdl.kinetic_energy(), mdl.potential_energy()])),
    Kernel("pendulum_axis_jacobians", "Jacobians d/drho of the pendulum base pb (Jb, (3, 6)) and of its "
           "unit axis Rp e_z (Jz, (3, 6)): a point at distance s along the pendulum has Jacobian Jb + s Jz.",
           ("rho",), lambda: (mdl.kinematics().pb.jacobian(list(mdl.rho)),
                              (mdl.kinematics().Rp * sp.Matrix([0, 0, 1])).jacobian(list(mdl.rho))),
           ("Jb", "Jz")),
    Kernel("pendulum_com", "Position of the pendulum's centre of mass in Sigma_0, m; out (3,).",
           ("rho",), lambda: mdl.kinematics().pp),
)


@dataclass(frozen=True)
class ScalarKernel:
    """A generated function on scalars that returns its results as one flat tuple.

    Its arguments are the sine and cosine of each coordinate of rho that the
    expressions use (``s_q1, c_q1, s_beta1, ...``: every ``sin``/``cos`` of a
    sum of coordinates is expanded by the angle-addition formulas), then the
    rates ``dq1, ...`` it uses, then ``p`` (any sequence of the 18 parameters).
    It calls no transcendental function, so that the lockstep loop of
    :mod:`sipfbm.engine.lockstep` can evaluate it for many runs at once in SIMD lanes.

    Attributes
    ----------
    name : str
        Name of the generated function.
    doc : str
        Its docstring (generated into ``numeric_generated.py``).
    build : callable
        Returns the SymPy matrix (or tuple of matrices) to generate; the flat
        result is their entries, row by row, one matrix after another.
    """

    name: str
    doc: str
    build: Callable[[], sp.Matrix | tuple[sp.Matrix, ...]]


SCALAR_KERNELS: tuple[ScalarKernel, ...] = (
    ScalarKernel("forward_terms_s", "forward_terms on sines and cosines: returns the 54 entries of M (6, 6), "
                 "C rhod (6,), g (6,) and Rdot qd (6,), in that order (rhod must be R qd).", _forward_terms),
    ScalarKernel("projection_s", "projection on sines and cosines: returns the 24 entries of R (6, 4), row by row.",
                 mdl.projection_matrix),
    ScalarKernel("pendulum_axis_jacobians_s", "pendulum_axis_jacobians on sines and cosines: returns the 18 "
                 "entries of Jb (3, 6) then the 18 of Jz (3, 6), row by row.",
                 lambda: (mdl.kinematics().pb.jacobian(list(mdl.rho)),
                          (mdl.kinematics().Rp * sp.Matrix([0, 0, 1])).jacobian(list(mdl.rho)))),
)


def code_of(source: str) -> str:
    """The code of a Python source text without its docstrings and comments, as a canonical dump.

    The source is parsed; the docstring of the module and of every class and
    function is removed (a body left empty gets ``pass``) and the tree is
    dumped with :func:`ast.dump` (no line numbers). Comments, blank lines,
    formatting and docstrings thus leave it unchanged; any change to the code,
    a constant or a string that is not a docstring (the ``doc`` of a
    :class:`Kernel`, which is generated into ``numeric_generated.py``) changes it.

    Parameters
    ----------
    source : str
        Python source text.

    Returns
    -------
    str
    """
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, annotate_fields=True, include_attributes=False)


def source_hash(sources: tuple[Path, ...] = _SOURCES) -> str:
    """SHA-256 of the generated module's inputs: the code of the derivation's source files
    (:func:`code_of`: docstrings and comments do not count) and the orders of the
    parameters and coordinates it is written in.

    Parameters
    ----------
    sources : tuple of pathlib.Path
        The derivation's files (default this module, :mod:`.model` and
        :mod:`.constrained`); each counts by its name and its code.

    Returns
    -------
    str
        Hexadecimal digest, as in the ``source-sha256`` line of the header.
    """
    h = hashlib.sha256()
    for path in sources:
        h.update(path.name.encode())
        h.update(code_of(path.read_text(encoding="utf-8")).encode())
    h.update(repr((PARAM_NAMES, RHO_NAMES, RHO_OF_Q)).encode())
    h.update(repr(EXTENSION_NAMES).encode())
    return h.hexdigest()


class _Printer(PythonCodePrinter):
    def _print_Symbol(self, expr):  # plain local names
        return expr.name

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self._print(base) if base.is_Atom else f"({self._print(base)})"
            return "*".join([b] * int(exp))
        if exp == -1:
            return f"1.0/({self._print(base)})"
        return super()._print_Pow(expr, rational=rational)


class _ScalarPrinter(_Printer):
    """As :class:`_Printer`, with each power written out as a product kept in parentheses.

    ``a/b**2`` would otherwise print as ``a/b*b`` (the quotient's printer
    does not bracket a power, which the written-out form needs).
    """

    def _print_Pow(self, expr, rational=False):
        text = super()._print_Pow(expr, rational=rational)
        exp = expr.as_base_exp()[1]
        return f"({text})" if exp.is_Integer and 2 <= int(exp) <= 4 else text


def _kernel_source(kernel: Kernel) -> str:
    built = kernel.build()
    mats = [sp.Matrix(m) for m in (built if isinstance(built, tuple) else (built,))]
    assert len(mats) == len(kernel.outputs), kernel.name
    printer = _Printer({"fully_qualified_modules": True, "standard": "python3"})
    flat = [e for m in mats for e in m]
    subexprs, (reduced,) = sp.cse(sp.Matrix(flat), symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = set().union(*(e.free_symbols for e in flat)) if flat else set()
    lines = [f"def {kernel.name}({', '.join(kernel.args + ('p',) + kernel.outputs)}):", f'    """{kernel.doc}"""']
    names = {"rho": RHO_NAMES, "rhod": tuple("d" + n for n in RHO_NAMES)}
    for arg in kernel.args:
        for i, n in enumerate(names[arg]):
            if sp.Symbol(n, real=True) in used:
                lines.append(f"    {n} = {arg}[{i}]")
    for i, n in enumerate(PARAM_NAMES):
        if sp.Symbol(n, positive=True) in used:
            lines.append(f"    {n} = p[{i}]")
    for sym, sub in subexprs:
        lines.append(f"    {sym} = {printer.doprint(sub)}")
    idx = 0
    for name, m in zip(kernel.outputs, mats):
        vector = m.shape[1] == 1
        for k in range(len(m)):
            e = reduced[idx]
            idx += 1
            r, c = divmod(k, m.shape[1])
            target = f"{name}[{r}]" if vector else f"{name}[{r}, {c}]"
            value = repr(float(e)) if e.is_Number else printer.doprint(e)
            lines.append(f"    {target} = {value}")
    return "\n".join(lines) + "\n"


def _trig_atoms(flat: list) -> tuple[list, list]:
    """``flat`` with every sin/cos expanded into sines and cosines of single coordinates, replaced
    by symbols ``s_<name>``, ``c_<name>``; and the argument names those expressions use, in order."""
    subs = {}
    for n in RHO_NAMES:
        q = sp.Symbol(n, real=True)
        subs[sp.sin(q)] = sp.Symbol("s_" + n, real=True)
        subs[sp.cos(q)] = sp.Symbol("c_" + n, real=True)
    out = [sp.expand_trig(e).xreplace(subs) for e in flat]
    left = set().union(*(e.atoms(sp.sin, sp.cos) for e in out))
    assert not left, left
    used = set().union(*(e.free_symbols for e in out))
    candidates = ([f"{k}_{n}" for n in RHO_NAMES for k in ("s", "c")] + list(RHO_NAMES)
                  + ["d" + n for n in RHO_NAMES])
    args = [n for n in candidates if sp.Symbol(n, real=True) in used]
    return out, args


def _scalar_source(kernel: ScalarKernel) -> str:
    built = kernel.build()
    mats = [sp.Matrix(m) for m in (built if isinstance(built, tuple) else (built,))]
    flat, args = _trig_atoms([e for m in mats for e in m])
    printer = _ScalarPrinter({"fully_qualified_modules": True, "standard": "python3"})
    subexprs, (reduced,) = sp.cse(sp.Matrix(flat), symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = set().union(*(e.free_symbols for e in flat)) if flat else set()
    lines = [f"def {kernel.name}({', '.join(args + ['p'])}):", f'    """{kernel.doc}"""']
    for i, n in enumerate(PARAM_NAMES):
        if sp.Symbol(n, positive=True) in used:
            lines.append(f"    {n} = p[{i}]")
    for sym, sub in subexprs:
        lines.append(f"    {sym} = {printer.doprint(sub)}")
    values = [repr(float(e)) if e.is_Number else printer.doprint(e) for e in reduced]
    lines.append("    return (")
    lines.extend(f"        {v}," for v in values)
    lines.append("    )")
    return "\n".join(lines) + "\n"


def _extension_source() -> str:
    """``extension_terms_s(rates..., x)``: the friction force (6) and M's diagonal additions (6) of
    :func:`.extensions.extension_terms`, on the rates and ``x = Parameters.extensions()``."""
    force, diag = ext.extension_terms()
    flat = list(force) + list(diag)
    printer = _ScalarPrinter({"fully_qualified_modules": True, "standard": "python3"})
    used = set().union(*(e.free_symbols for e in flat))
    rates = [r.name for r in mdl.rhod if r in used]
    names = EXTENSION_NAMES + ("v_s",)
    lines = [f"def extension_terms_s({', '.join(rates + ['x'])}):",
             '    """The model extensions at rho: returns the friction force f (6,), N m, then the diagonal '
             'of the rotors\' part of M (6,), kg m^2; x is Parameters.extensions()."""']
    for i, sym in enumerate(ext.ext):
        if sym in used:
            lines.append(f"    {names[i]} = x[{i}]")
    values = [repr(float(e)) if e.is_Number else printer.doprint(e) for e in flat]
    lines.append("    return (")
    lines.extend(f"        {v}," for v in values)
    lines.append("    )")
    return "\n".join(lines) + "\n"


def generate() -> str:
    """The full text of ``numeric_generated.py``."""
    body = "\n\n".join([_kernel_source(k) for k in KERNELS] + [_scalar_source(k) for k in SCALAR_KERNELS]
                        + [_extension_source()])
    body_hash = hashlib.sha256(body.encode()).hexdigest()
    header = f'''# GENERATED by `sipfbm codegen` from the SymPy derivation in sipfbm/symbolic/.
# Do not edit: change the derivation and regenerate.
#
# source-sha256: {source_hash()}
# body-sha256: {body_hash}
# sympy: {sp.__version__}
#
# Arguments of every function, in this order:
#   rho  (6,)  full coordinates  {list(RHO_NAMES)}, rad
#   rhod (6,)  their rates, rad/s (only where the function takes it)
#   p    (18,) parameters {list(PARAM_NAMES)}, SI units
#              (sipfbm.Parameters.as_array())
#   out  preallocated float array that receives the result (shape in each docstring)
# except the *_s functions: scalar sines/cosines s_<name>, c_<name> of the coordinates, the rates
# d<name> they use, then p; they return a flat tuple and call no transcendental function.
"""Generated numeric kernels of the SIP+FBM (see the header; do not edit)."""

import math

'''
    return header + body


def write_generated(path: Path, text: str) -> Path:
    """Write a generated module through a temporary file and a rename (never half-written).

    Parameters
    ----------
    path : pathlib.Path
        The module.
    text : str
        Its source.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from sipfbm.core.outputs import write_text

    return write_text(path, text)


def check_generated(path: Path, *, source_sha256: str, body_mark: str,
                    generate: Callable[[], str] | None = None) -> tuple[bool, str]:
    """Whether a generated module (header as :func:`generate` writes it) is current: the check of every generator.

    Parameters
    ----------
    path : pathlib.Path
        The generated module.
    source_sha256 : str
        The hash of the sources it must have been generated from (the generator's ``source_hash()``).
    body_mark : str
        The text after which its body (the part the header's ``body-sha256`` covers) begins.
    generate : callable, optional
        Regenerates the module's text, to compare with the file; None: compare the hashes only.

    Returns
    -------
    (ok, message)
        ``ok`` is False when the file is missing or unreadable, was generated from other sources, was
        edited by hand, or differs from a fresh generation.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        return False, f"{path} cannot be read ({exc.strerror or exc}); run `sipfbm codegen`"
    header = dict(
        line[2:].split(": ", 1) for line in text.splitlines()[:8] if line.startswith("# ") and ": " in line
    )
    if header.get("source-sha256") != source_sha256:
        return False, f"{path.name} is stale: the derivation changed since it was generated; run `sipfbm codegen`"
    body = text.split(body_mark, 1)[-1]
    if header.get("body-sha256") != hashlib.sha256(body.encode()).hexdigest():
        return False, f"{path.name} was edited by hand; run `sipfbm codegen`"
    if generate is not None and generate() != text:
        if header.get("sympy") != sp.__version__:
            return False, (f"{path.name} differs from a fresh generation (it was generated with SymPy "
                           f"{header.get('sympy')}, this is {sp.__version__}); run `sipfbm codegen`")
        return False, f"{path.name} differs from a fresh generation; run `sipfbm codegen`"
    return True, f"{path.name} is up to date"


def write(path: Path = GENERATED_PATH) -> Path:
    """Regenerate ``numeric_generated.py``.

    Parameters
    ----------
    path : pathlib.Path
        Where to write it (default the package's ``numeric_generated.py``).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_generated(path, generate())


def check(path: Path = GENERATED_PATH) -> tuple[bool, str]:
    """Whether the committed generated module is up to date.

    Parameters
    ----------
    path : pathlib.Path
        The generated module to check (default the package's ``numeric_generated.py``).

    Returns
    -------
    (ok, message)
        ``ok`` is False when the file is missing, was edited by hand, was
        generated from other sources, or differs from a fresh generation.
    """
    return check_generated(path, source_sha256=source_hash(), body_mark="\nimport math\n\n", generate=generate)
