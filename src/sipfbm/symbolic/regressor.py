"""The SIP+FBM's dynamics written linear in its parameters: the regressor (for identification).

The equations of motion in the full coordinates rho (Sec. 3.2),

.. math:: M(\\rho) \\ddot\\rho + C(\\rho, \\dot\\rho) \\dot\\rho + g(\\rho) + f(\\dot\\rho) = \\tau_\\rho,

are linear in the *standard parameters* theta (:data:`STANDARD_NAMES`): for each
body, the mass, the first moment and the inertia about a joint, where these enter
at all, plus rotor inertias and joint friction. This module builds the kinetic and
potential energies directly in theta from the bodies' kinematics of
:mod:`.model` (``K_theta``, ``U_theta``; a test checks that they equal
:func:`.model.kinetic_energy` and :func:`.model.potential_energy` when theta is
computed from :class:`~sipfbm.core.params.Parameters`), derives M, C, g from them with
the tools of :mod:`.constrained`, and differentiates by theta:
``tau_rho = Y_rho(rho, rhod, rhodd) theta``, shape (6, 26).

The reduced model (13) follows as ``tau_bar = R^T Y_rho(rho, R qd, R qdd + Rdot qd) theta``,
evaluated numerically (:mod:`sipfbm.identification.regressor`), so R, Rdot qd are generated
here too.

Standard parameters (SI units; "about joint" = about the proximal joint of the
link, the pendulum's about its universal joint):

=========  ========  =========================================================
name       unit      meaning
=========  ========  =========================================================
zz1        kg m^2    link 1 about its base joint, ``I1 + m1 lc1^2``
m2         kg        mass of link 2
mx2        kg m      first moment of link 2 about its elbow, ``m2 lc2``
zz2        kg m^2    link 2 about its elbow, ``I2 + m2 lc2^2``
m3, mx3,   ...       the same for link 3
zz3
zz4        kg m^2    link 4 about its base joint, ``I4 + m4 lc4^2``
mp         kg        pendulum mass
mzp        kg m      its first moment along its axis, ``mp lcp``
xxp        kg m^2    its transverse inertia about the joint, ``Ipx + mp lcp^2``
zzp        kg m^2    its axial inertia, ``Ipz``
Jr1, Jr2   kg m^2    rotor (and coupling) inertia reflected at q1, q2
b_<j>      N m s     viscous friction at coordinate j of rho (6 of them)
Fc_<j>     N m       Coulomb friction at coordinate j, smoothed:
                     ``Fc tanh(rhod_j / eps)`` (eps in rad/s, an argument)
=========  ========  =========================================================

The masses m1, m4 and first moments of links 1 and 4 do not enter at all (they
turn about fixed vertical axes in the horizontal plane). L and g are known
geometry and enter Y.

Friction sits on the six coordinates of rho: the base joints (q1, q2), the
elbows (beta1, beta2, relative angles) and the universal joint (phi, theta);
the tip joint joining links 2 and 3 (relative angle psi2 - psi1) has none here.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from sipfbm.core.params import PARAM_NAMES
from sipfbm.core.state import RHO_NAMES, RHO_OF_Q
from sipfbm.symbolic import constrained as cc
from sipfbm.symbolic import model as mdl

#: The inertial standard parameters, in the order of the columns of Y.
INERTIAL_NAMES = ("zz1", "m2", "mx2", "zz2", "m3", "mx3", "zz3", "zz4", "mp", "mzp", "xxp", "zzp")
#: Rotor inertias reflected at the actuated joints.
ROTOR_NAMES = ("Jr1", "Jr2")
#: Viscous friction coefficients at each coordinate of rho.
VISCOUS_NAMES = tuple("b_" + n for n in RHO_NAMES)
#: Coulomb friction levels at each coordinate of rho.
COULOMB_NAMES = tuple("Fc_" + n for n in RHO_NAMES)
#: All standard parameters, the columns of Y_rho.
STANDARD_NAMES = INERTIAL_NAMES + ROTOR_NAMES + VISCOUS_NAMES + COULOMB_NAMES

theta = sp.Matrix(sp.symbols(" ".join(STANDARD_NAMES), real=True))
TH = dict(zip(STANDARD_NAMES, theta))
rhodd = sp.Matrix(sp.symbols(" ".join("dd" + n for n in RHO_NAMES), real=True))
eps = sp.Symbol("eps", positive=True)

GENERATED_PATH = Path(__file__).resolve().parent.parent / "model" / "regressor_generated.py"
_SOURCES = (Path(__file__).resolve(), Path(mdl.__file__).resolve(), Path(cc.__file__).resolve())


def _rate(p: sp.Matrix) -> sp.Matrix:
    return p.jacobian(list(mdl.rho)) * mdl.rhod


def _dot(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
    return (a.T * b)[0, 0]


def _planar_link(origin: sp.Matrix, angle: sp.Expr, m, mx, zz) -> sp.Expr:
    """Kinetic energy of a link turning in the plane about a moving joint, linear in (m, mx, zz)."""
    vo = _rate(origin)
    de = _rate(mdl.planar(sp.cos(angle), sp.sin(angle)))
    half = sp.Rational(1, 2)
    return half * m * _dot(vo, vo) + mx * _dot(vo, de) + half * zz * _rate(sp.Matrix([angle]))[0] ** 2


@lru_cache(maxsize=1)
def kinetic_energy_theta() -> sp.Expr:
    """K(rho, rhod) linear in the inertial and rotor standard parameters, J.

    Returns
    -------
    sympy.Expr
        Equal to :func:`sipfbm.symbolic.model.kinetic_energy` (plus the rotors'
        ``Jr1 dq1^2 / 2 + Jr2 dq2^2 / 2``) with theta from the physical parameters.
    """
    k = mdl.kinematics()
    L, half = mdl.L, sp.Rational(1, 2)
    T = TH
    o2 = mdl.planar(L * sp.cos(mdl.q1), L * sp.sin(mdl.q1))
    o3 = mdl.planar(2 * L + L * sp.cos(mdl.q2), L * sp.sin(mdl.q2))
    links = (half * T["zz1"] * mdl.dq1 ** 2 + half * T["zz4"] * mdl.dq2 ** 2
             + _planar_link(o2, mdl.psi1, T["m2"], T["mx2"], T["zz2"])
             + _planar_link(o3, mdl.psi2, T["m3"], T["mx3"], T["zz3"]))
    vb = _rate(k.pb)
    da = _rate(k.Rp * sp.Matrix([0, 0, 1]))
    w = k.omega_p_body
    pendulum = (half * T["mp"] * _dot(vb, vb) + T["mzp"] * _dot(vb, da)
                + half * T["xxp"] * (w[0] ** 2 + w[1] ** 2) + half * T["zzp"] * w[2] ** 2)
    rotors = half * T["Jr1"] * mdl.dq1 ** 2 + half * T["Jr2"] * mdl.dq2 ** 2
    return links + pendulum + rotors


def potential_energy_theta() -> sp.Expr:
    """U(rho) = g mzp a_z, with a the pendulum's unit axis (the base moves in the plane z = 0), J."""
    axis = mdl.kinematics().Rp * sp.Matrix([0, 0, 1])
    return mdl.g * TH["mzp"] * axis[2]


def friction_force() -> sp.Matrix:
    """f(rhod) = b_j rhod_j + Fc_j tanh(rhod_j / eps) at each coordinate j of rho, shape (6, 1), N m."""
    return sp.Matrix([TH["b_" + n] * rd + TH["Fc_" + n] * sp.tanh(rd / eps)
                      for n, rd in zip(RHO_NAMES, mdl.rhod)])


def standard_from_physical(P: dict) -> dict:
    """The standard parameters as expressions (or numbers) of the physical ones of Table 1.

    Parameters
    ----------
    P : dict
        ``{name: value}`` for the names of :data:`sipfbm.core.params.PARAM_NAMES` (numbers
        or SymPy symbols).

    Returns
    -------
    dict
        ``{standard name: value}`` for :data:`INERTIAL_NAMES` (rotors and friction: zero).
    """
    out = {
        "zz1": P["I1"] + P["m1"] * P["lc1"] ** 2, "zz4": P["I4"] + P["m4"] * P["lc4"] ** 2,
        "m2": P["m2"], "mx2": P["m2"] * P["lc2"], "zz2": P["I2"] + P["m2"] * P["lc2"] ** 2,
        "m3": P["m3"], "mx3": P["m3"] * P["lc3"], "zz3": P["I3"] + P["m3"] * P["lc3"] ** 2,
        "mp": P["mp"], "mzp": P["mp"] * P["lcp"], "xxp": P["Ipx"] + P["mp"] * P["lcp"] ** 2, "zzp": P["Ipz"],
    }
    out.update({n: 0 for n in STANDARD_NAMES if n not in out})
    return out


@lru_cache(maxsize=1)
def regressor_full() -> sp.Matrix:
    """Y_rho(rho, rhod, rhodd, eps): ``M rhodd + C rhod + g + f = Y_rho theta``, shape (6, 26).

    M by eq. (8) from :func:`kinetic_energy_theta`, C by Christoffel symbols (eqs. (10)-(11)),
    g by eq. (9); every column is d tau_rho / d theta_k (tau_rho is linear in theta).
    """
    rho, rhod = list(mdl.rho), list(mdl.rhod)
    M = cc.mass_matrix(sp.expand(kinetic_energy_theta()), rhod)
    C = cc.coriolis_matrix(M, rho, rhod)
    gv = cc.gravity_vector(potential_energy_theta(), rho)
    tau = M * rhodd + C * mdl.rhod + gv + friction_force()
    return tau.jacobian(list(theta)).applyfunc(sp.expand)


# ------------------------------------------------------------------ code generation
_KERNELS = (
    ("regressor_full", ("rho", "rhod", "rhodd", "eps"), regressor_full,
     "Y_rho (N, 6, 26): M rhodd + C rhod + g + f = Y_rho theta, columns in STANDARD_NAMES order."),
    ("projection", ("rho",), mdl.projection_matrix, "R (N, 6, 4): rhod = R qd."),
    ("projection_rate_qd", ("rho", "rhod"),
     lambda: mdl.projection_matrix_rate() * sp.Matrix([mdl.rhod[i] for i in RHO_OF_Q]),
     "Rdot qd (N, 6, 1) with qd = rhod[:, [0, 2, 3, 4]] (rhod must be R qd)."),
)


class _Printer(NumPyPrinter):
    def _print_Symbol(self, expr):  # plain local names
        return expr.name


_ARG_DOCS = {
    "rho": "rho : numpy.ndarray, shape (N, 6)\n    Full coordinates, rad.",
    "rhod": "rhod : numpy.ndarray, shape (N, 6)\n    Their rates, rad/s.",
    "rhodd": "rhodd : numpy.ndarray, shape (N, 6)\n    Their accelerations, rad/s^2.",
    "eps": "eps : float\n    Smoothing rate of the Coulomb terms, rad/s.",
    "p": "p : numpy.ndarray, shape (18,)\n    Parameters (Parameters.as_array()), SI.",
    "out": "out : numpy.ndarray\n    Zero-filled; receives the result.",
}


def _docstring(doc: str, args: tuple[str, ...]) -> str:
    body = "\n    ".join(_ARG_DOCS[a].replace("\n", "\n    ") for a in args + ("p", "out"))
    return f'    """{doc}\n\n    Parameters\n    ----------\n    {body}\n    """'


def _kernel_source(name: str, args: tuple[str, ...], build, doc: str) -> str:
    mat = sp.Matrix(build())
    printer = _Printer({"fully_qualified_modules": True})
    subexprs, (reduced,) = sp.cse(mat, symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = mat.free_symbols
    names = {"rho": RHO_NAMES, "rhod": tuple("d" + n for n in RHO_NAMES),
             "rhodd": tuple("dd" + n for n in RHO_NAMES)}
    lines = [f"def {name}({', '.join(args + ('p', 'out'))}):", _docstring(doc, args)]
    for arg in args:
        for i, n in enumerate(names.get(arg, ())):
            if any(s.name == n for s in used):
                lines.append(f"    {n} = {arg}[:, {i}]")
    for i, n in enumerate(PARAM_NAMES):
        if any(s.name == n for s in used):
            lines.append(f"    {n} = p[{i}]")
    lines += [f"    {sym} = {printer.doprint(sub)}" for sym, sub in subexprs]
    for k, e in enumerate(reduced):
        if e != 0:
            r, c = divmod(k, mat.shape[1])
            lines.append(f"    out[:, {r}, {c}] = {repr(float(e)) if e.is_Number else printer.doprint(e)}")
    return "\n".join(lines) + "\n"


def source_hash() -> str:
    """SHA-256 of the derivation's code (docstrings and comments do not count) and the orders it uses.

    Returns
    -------
    str
        Hexadecimal digest, the ``source-sha256`` line of ``regressor_generated.py``'s header.
    """
    from sipfbm.symbolic.codegen import code_of

    h = hashlib.sha256()
    for path in _SOURCES:
        h.update(path.name.encode())
        h.update(code_of(path.read_text(encoding="utf-8")).encode())
    h.update(repr((PARAM_NAMES, RHO_NAMES, RHO_OF_Q, STANDARD_NAMES)).encode())
    return h.hexdigest()


def generate() -> str:
    """The full text of ``regressor_generated.py``.

    Returns
    -------
    str
    """
    body = "\n\n".join(_kernel_source(*k) for k in _KERNELS)
    header = f'''# GENERATED by sipfbm.symbolic.regressor.write() from the SymPy derivation in sipfbm/symbolic/.
# Do not edit: change the derivation and regenerate.
#
# source-sha256: {source_hash()}
# body-sha256: {hashlib.sha256(body.encode()).hexdigest()}
# sympy: {sp.__version__}
#
# Arguments of every function, in this order (N samples at once, NumPy arrays):
#   rho   (N, 6)  full coordinates  {list(RHO_NAMES)}, rad
#   rhod  (N, 6)  their rates, rad/s (only where the function takes it)
#   rhodd (N, 6)  their accelerations, rad/s^2 (only where the function takes it)
#   eps   float   smoothing rate of the Coulomb terms tanh(rhod / eps), rad/s
#   p     (18,)   parameters {list(PARAM_NAMES)}, SI units (only L and g are used)
#   out   zero-filled float array that receives the result (shape in each docstring)
# Columns of regressor_full: {list(STANDARD_NAMES)}
"""Generated regressor of the SIP+FBM (see the header; do not edit)."""

import numpy

'''
    return header + body


def write(path: Path = GENERATED_PATH) -> Path:
    """Regenerate ``regressor_generated.py``.

    Parameters
    ----------
    path : pathlib.Path
        Where to write it (default the package's ``regressor_generated.py``).

    Returns
    -------
    pathlib.Path
    """
    from sipfbm.symbolic.codegen import write_generated

    return write_generated(path, generate())


def check(path: Path = GENERATED_PATH) -> tuple[bool, str]:
    """Whether the committed ``regressor_generated.py`` is what the derivation produces now.

    Compares hashes only (regenerating takes a few seconds more and gives the same answer):
    the header's source hash with :func:`source_hash`, its body hash with its body.

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    (bool, str)
        Whether it is current, and a one-line message saying so (as ``codegen.check``).
    """
    from sipfbm.symbolic.codegen import check_generated

    return check_generated(path, source_sha256=source_hash(), body_mark="import numpy\n\n")
