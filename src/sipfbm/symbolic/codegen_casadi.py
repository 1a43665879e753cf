"""Code generation, CasADi target: SymPy expressions of the SIP+FBM -> ``sipfbm/model/casadi_generated.py``.

The generated module holds plain-Python functions that build CasADi expressions
(``casadi.SX`` or ``casadi.MX``) from the same SymPy derivation as the numeric
kernels of ``numeric_generated.py`` (:mod:`sipfbm.symbolic.model`): the inertia
matrix, the Coriolis and gravity terms, the projection matrix R and its rate,
the energies and the base position. Nothing is transcribed: each expression is
printed from SymPy after common-subexpression elimination, with ``casadi.sin``
for ``math.sin`` and so on.

The closed chain: the reduced model's passive angles ``beta1, beta2`` are
closed-form functions of ``(q1, q2)`` on an assembly branch (the intersection
of two circles of radius ``L`` about the elbows), derived here in SymPy from the
model's own elbow positions and generated into the module as well
(:func:`passive_angle_expressions`). So the CasADi model is an explicit ODE in
the same state ``z`` as the numeric model, differentiable by CasADi's AD through
the passive angles, with no algebraic loop-closure equations for the optimizer
to satisfy (a constrained, DAE formulation would add two coordinates, two
multipliers and a drift to every shooting interval).

Run ``sipfbm codegen`` to regenerate (it writes both generated modules),
``sipfbm codegen --check`` to verify both. Generation needs SymPy only.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from sipfbm.core.params import EXTENSION_NAMES, PARAM_NAMES
from sipfbm.core.state import RHO_NAMES, RHO_OF_Q
from sipfbm.symbolic import extensions as ext
from sipfbm.symbolic import model as mdl
from sipfbm.symbolic.codegen import check_generated, code_of, write_generated

GENERATED_PATH = Path(__file__).resolve().parent.parent / "model" / "casadi_generated.py"
_SOURCES = (
    Path(__file__).resolve(),
    Path(mdl.__file__).resolve(),
    Path(mdl.cc.__file__).resolve(),
    Path(ext.__file__).resolve(),
)
#: The assembly-branch symbol of the passive angles (+1 or -1, the sign of sin(psi2 - psi1)).
BRANCH = sp.Symbol("branch", real=True)
_BODY_MARK = "\nimport casadi as ca\n\n"


def passive_angle_expressions() -> tuple[sp.Expr, sp.Expr]:
    """beta1, beta2 as closed-form functions of q1, q2, the parameters and :data:`BRANCH`.

    The elbows come from the model's own centres of mass of links 1 and 4
    (``C1 = p1 L / lc1``, ``C2 = (2L, 0) + (p4 - (2L, 0)) L / lc4``); the tip is
    the intersection of the circles of radius ``L`` about them on the side
    ``branch`` of ``C1 -> C2``; each passive angle is the ``atan2`` of the
    cross and dot products of its two links' unit vectors.

    Returns
    -------
    beta1, beta2 : sympy.Expr
        Passive angles, rad, in (-pi, pi].
    """
    k = mdl.kinematics()
    L = mdl.L
    base2 = sp.Matrix([2 * L, 0])
    C1 = sp.Matrix(k.p1[:2]) * L / mdl.P["lc1"]
    C2 = base2 + (sp.Matrix(k.p4[:2]) - base2) * L / mdl.P["lc4"]
    d = C2 - C1
    w = (d.T * d)[0, 0] / L**2  # |C2 - C1|^2 / L^2
    normal = sp.Matrix([-d[1], d[0]])
    tip = C1 + d / 2 + BRANCH * sp.sqrt(1 - w / 4) / sp.sqrt(w) * normal
    angles = []
    for q, C in ((mdl.q1, C1), (mdl.q2, C2)):
        e = sp.Matrix([sp.cos(q), sp.sin(q)])
        u = (tip - C) / L
        angles.append(sp.atan2(e[0] * u[1] - e[1] * u[0], e[0] * u[0] + e[1] * u[1]))
    return angles[0], angles[1]


def _forward_terms():
    qd = sp.Matrix([mdl.rhod[i] for i in RHO_OF_Q])
    return (mdl.mass_matrix(), mdl.coriolis_matrix() * mdl.rhod, mdl.gravity_vector(),
            mdl.projection_matrix_rate() * qd)


#: (name, docstring, arguments before p, builder): each builder returns a tuple of SymPy matrices.
FUNCTIONS = (
    ("forward_terms", "M (6, 6), C rhod (6,), g (6,) and Rdot qd (6,) with qd = rhod[[0, 2, 3, 4]], as flat "
     "row-major lists (rhod must be R qd).", ("rho", "rhod"), _forward_terms),
    ("projection", "R(rho) (6, 4), flat row-major: rhod = R qd.", ("rho",), lambda: (mdl.projection_matrix(),)),
    ("energy", "[K, U]: kinetic and potential energy, J.", ("rho", "rhod"),
     lambda: (sp.Matrix([mdl.kinetic_energy(), mdl.potential_energy()]),)),
    ("base_position", "[xb, yb]: the pendulum base (tip of link 2), m.", ("rho",),
     lambda: (sp.Matrix(mdl.kinematics().pb[:2]),)),
    ("constraint", "gamma(rho) (2,): tip of link 2 minus tip of link 3, m.", ("rho",), lambda: (mdl.constraints(),)),
    ("passive_angles", "[beta1, beta2] from q1 = q[0], q2 = q[1] on the assembly branch ``branch`` (+1/-1), rad.",
     ("q", "branch"), lambda: (sp.Matrix(passive_angle_expressions()),)),
    ("extension_terms", "The model extensions at rho: the friction force f (6,), N m, and the diagonal of the "
     "rotors' part of M (6,), kg m^2 (Parameters.extensions(), Sec. 'model extensions' of the docs).",
     ("rhod",), ext.extension_terms, "x"),
)


def source_hash(sources: tuple[Path, ...] = _SOURCES) -> str:
    """SHA-256 of the generated module's inputs: the code of the derivation's files and the orders.

    Parameters
    ----------
    sources : tuple of pathlib.Path
        This module, :mod:`.model` and :mod:`.constrained` by default (docstrings
        and comments do not count, :func:`sipfbm.symbolic.codegen.code_of`).

    Returns
    -------
    str
        Hexadecimal digest, as in the ``source-sha256`` line of the header.
    """
    h = hashlib.sha256()
    for path in sources:
        h.update(path.name.encode())
        h.update(code_of(path.read_text(encoding="utf-8")).encode())
    h.update(repr((PARAM_NAMES, EXTENSION_NAMES, RHO_NAMES, RHO_OF_Q)).encode())
    return h.hexdigest()


#: Type and meaning of each argument of the generated functions (written into their docstrings).
_ARG_DOCS = {
    "rho": ("casadi.SX or casadi.MX, shape (6,)", f"Full coordinates {list(RHO_NAMES)}, rad."),
    "rhod": ("casadi.SX or casadi.MX, shape (6,)", "Their rates, rad/s (``R qd`` on the constraint manifold)."),
    "q": ("casadi.SX or casadi.MX, shape (2,)", "Actuated angles [q1, q2], rad."),
    "branch": ("int", "Assembly branch, +1 or -1 (the sign of sin(psi2 - psi1))."),
    "p": ("casadi.SX, casadi.MX or array, shape (18,)", f"Parameters {list(PARAM_NAMES)}, SI units."),
    "x": ("casadi.SX, casadi.MX or array, shape (16,)",
          f"Model extensions {list(EXTENSION_NAMES + ('v_s',))} (``Parameters.extensions()``), SI units."),
}


class _CasadiPrinter(PythonCodePrinter):
    """Python source on CasADi symbols: ``ca.sin`` for ``math.sin``, small powers as products."""

    def _module_format(self, fqn, register=True):
        if fqn.startswith("math."):
            fqn = "ca." + fqn[5:]
        return super()._module_format(fqn, register=register)

    def _print_Symbol(self, expr):
        return expr.name

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self._print(base) if base.is_Atom else f"({self._print(base)})"
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp == -1:
            return f"(1.0/({self._print(base)}))"
        if exp == sp.Rational(1, 2):
            return f"ca.sqrt({self._print(base)})"
        if exp == sp.Rational(-1, 2):
            return f"(1.0/ca.sqrt({self._print(base)}))"
        return super()._print_Pow(expr, rational=rational)


def _function_source(name: str, doc: str, args: tuple[str, ...], build, last: str = "p") -> str:
    mats = [sp.Matrix(m) for m in build()]
    flat = [e for m in mats for e in m]
    printer = _CasadiPrinter({"fully_qualified_modules": True, "standard": "python3"})
    subexprs, (reduced,) = sp.cse(sp.Matrix(flat), symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = set().union(*(e.free_symbols for e in flat))
    lines = [f"def {name}({', '.join(args + (last,))}):", f'    """{doc}', "", "    Parameters", "    ----------"]
    for arg in args + (last,):
        lines += [f"    {arg} : {_ARG_DOCS[arg][0]}", f"        {_ARG_DOCS[arg][1]}"]
    lines += ["", "    Returns", "    -------", "    tuple of list", "        CasADi expressions, row-major.",
              '    """']
    names = {"rho": RHO_NAMES, "rhod": tuple("d" + n for n in RHO_NAMES), "q": ("q1", "q2")}
    for arg in args:
        for i, n in enumerate(names.get(arg, ())):
            if sp.Symbol(n, real=True) in used:
                lines.append(f"    {n} = {arg}[{i}]")
    if last == "p":
        for i, n in enumerate(PARAM_NAMES):
            if sp.Symbol(n, positive=True) in used:
                lines.append(f"    {n} = p[{i}]")
    else:
        for i, sym in enumerate(ext.ext):
            if sym in used:
                lines.append(f"    {sym.name} = x[{i}]")
    lines.extend(f"    {sym} = {printer.doprint(sub)}" for sym, sub in subexprs)
    out, idx = [], 0
    for m in mats:
        entries = [repr(float(e)) if e.is_Number else printer.doprint(e) for e in reduced[idx: idx + len(m)]]
        idx += len(m)
        out.append("[" + ", ".join(entries) + "]")
    lines.append(f"    return ({', '.join(out)},)")
    return "\n".join(lines) + "\n"


def generate() -> str:
    """The full text of ``model/casadi_generated.py``.

    Returns
    -------
    str
    """
    body = "\n\n".join(_function_source(*f) for f in FUNCTIONS)
    body_hash = hashlib.sha256(body.encode()).hexdigest()
    header = f'''# GENERATED by `sipfbm codegen` (sipfbm/symbolic/codegen_casadi.py) from the SymPy derivation.
# Do not edit: change the derivation and regenerate.
#
# source-sha256: {source_hash()}
# body-sha256: {body_hash}
# sympy: {sp.__version__}
#
# Arguments, in this order (CasADi SX/MX vectors or anything indexable):
#   rho  (6,)  full coordinates {list(RHO_NAMES)}, rad
#   rhod (6,)  their rates, rad/s (only where the function takes it)
#   q    (2,)  [q1, q2], rad, and branch (+1/-1), for passive_angles only
#   p    (18,) parameters {list(PARAM_NAMES)}, SI units
#   x    (16,) model extensions {list(EXTENSION_NAMES + ("v_s",))}, for extension_terms only
# Every function returns a tuple of flat (row-major) lists of CasADi expressions.
"""Generated CasADi expressions of the SIP+FBM (see the header; do not edit)."""
{_BODY_MARK}'''
    return header + body


def write(path: Path = GENERATED_PATH) -> Path:
    """Regenerate ``model/casadi_generated.py``.

    Parameters
    ----------
    path : pathlib.Path
        Where to write it (default the package's).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_generated(path, generate())


def check(path: Path = GENERATED_PATH) -> tuple[bool, str]:
    """Whether the committed CasADi module is up to date.

    Parameters
    ----------
    path : pathlib.Path
        The generated module to check (default the package's).

    Returns
    -------
    (ok, message)
        ``ok`` is False when the file is missing, was edited by hand, was
        generated from other sources, or differs from a fresh generation.
    """
    return check_generated(path, source_sha256=source_hash(), body_mark=_BODY_MARK, generate=generate)
