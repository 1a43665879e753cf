"""The paper's printed expressions, transcribed as printed (typos included).

REFERENCE FOR COMPARISON ONLY. Nothing in the numeric package (or in
``model.py``) may import this module: it exists so that ``tests/test_errata.py``
can set each printed entry of I. Soto and R. Campa (2015), Sec. 3, beside the
derivation of :mod:`sipfbm.symbolic.model` and show where they differ
(``docs/errata.md``).

Conventions
-----------
* The symbols are those of :mod:`sipfbm.symbolic.model` (``rho``, ``rhod`` and
  the parameter symbols ``P``); ``S`` and ``C`` are the paper's sin and cos.
* Each entry carries a comment quoting how the text extraction
  (``/work/shared/paper/soto-campa-2015-sip-fbm.txt``) shows it. The extraction
  drops large (display-size) brackets, scatters fraction bars, and puts the
  dots of time derivatives at the start of a line instead of over a symbol.
  Where that makes a reading ambiguous, the reading the layout suggests is the
  plain name (``m23``) and the character-by-character one is ``*_literal``.
* Where the paper is wrong, the corrected entry is ``*_fixed`` (one-symbol
  fixes where there is one). Nothing here is used to build the model.
* Inverse and direct kinematics take a sign ``s = +1`` for the upper and
  ``s = -1`` for the lower sign of the paper's ``±`` / ``∓`` (a ``∓`` is
  ``-s``).
"""

from __future__ import annotations

import sympy as sp

from sipfbm.symbolic.constrained import time_derivative
from sipfbm.symbolic.model import P, rho, rhod

S, C = sp.sin, sp.cos
q1, beta1, phi, theta, q2, beta2 = rho
dq1, dbeta1, dphi, dtheta, dq2, dbeta2 = rhod
L, g = P["L"], P["g"]
lc1, lc2, lc3, lc4, lcp = (P[k] for k in ("lc1", "lc2", "lc3", "lc4", "lcp"))
m1, m2, m3, m4, mp = (P[k] for k in ("m1", "m2", "m3", "m4", "mp"))
I1, I2, I3, I4, Ipx, Ipz = (P[k] for k in ("I1", "I2", "I3", "I4", "Ipx", "Ipz"))
psi1 = q1 + beta1
psi2 = q2 + beta2
#: The group that recurs in M and C: Ipx - Ipz + lcp^2 mp.
X = Ipx - Ipz + lcp**2 * mp

# --------------------------------------------------------------- Table 1
#: Table 1 as printed (SI units). The table calls the long-axis inertia "Ipy";
#: the equations (Ip, M, h1..h4) call it Ipz. g is not in the table.
TABLE1 = {
    "L": 0.127, "lc1": 0.047, "lc2": 0.069, "lc3": 0.062, "lc4": 0.045,
    "m1": 0.126, "m2": 0.08535, "m3": 0.063, "m4": 0.121,
    "I1": 0.0017, "I2": 0.00001, "I3": 0.00001, "I4": 0.0014,
    "lcp": 0.155, "mp": 0.125, "Ipx": 0.0017, "Ipy": 0.000003,
}

# ------------------------------------------- Sec. 3.1 kinematics, (15)-(26)
xb, yb = sp.symbols("xb yb", real=True)


def direct_kinematics(s: int = 1) -> tuple[sp.Expr, sp.Expr]:
    """Eq. (15) as printed: ``xb, yb`` of ``q1, q2`` (``s`` picks ``±``).

    Extraction: "xb = L/2 (2 + C(q1) + C(q2)) ± L/2 (S(q1) − S(q2)) sqrt(...)",
    "yb = L/2 (S(q1) + S(q2)) ± L/2 (C(q2) − C(q1) + 2) sqrt(...)" with the radicand
    "C(q1 − q2) + 2C(q1) − 2C(q2) − 1 / C(q1 − q2) + 2C(q1) − 2C(q2) − 3".

    Parameters
    ----------
    s : {1, -1}, optional
        The sign chosen for the printed ``±`` (default ``+``).
    """
    a = C(q1 - q2) + 2 * C(q1) - 2 * C(q2)
    root = sp.sqrt((a - 1) / (a - 3))
    return (L / 2 * (2 + C(q1) + C(q2)) + s * L / 2 * (S(q1) - S(q2)) * root,
            L / 2 * (S(q1) + S(q2)) + s * L / 2 * (C(q2) - C(q1) + 2) * root)


def direct_kinematics_fixed(s: int = 1) -> tuple[sp.Expr, sp.Expr]:
    """Eq. (15) with the radicand ``(a - 1)/(3 - a)`` (non-negative on the workspace).

    Parameters
    ----------
    s : {1, -1}, optional
        The sign chosen for the printed ``±`` (default ``+``).
    """
    a = C(q1 - q2) + 2 * C(q1) - 2 * C(q2)
    root = sp.sqrt((a - 1) / (3 - a))
    return (L / 2 * (2 + C(q1) + C(q2)) + s * L / 2 * (S(q1) - S(q2)) * root,
            L / 2 * (S(q1) + S(q2)) + s * L / 2 * (C(q2) - C(q1) + 2) * root)


# "b1(q) = tan^-1 ( (yb - LS(q1)) / (xb - LC(q1)) )"
beta1_of_tip = sp.atan((yb - L * S(q1)) / (xb - L * C(q1)))
# "b2(q) = tan^-1 ( (yb - LS(q2)) / (xb - (2L + LC(q2))) )"
beta2_of_tip = sp.atan((yb - L * S(q2)) / (xb - (2 * L + L * C(q2))))
#: Fixed: the printed expressions are the absolute angles psi_i = q_i + beta_i,
#: and need the quadrant-aware atan2.
beta1_of_tip_fixed = sp.atan2(yb - L * S(q1), xb - L * C(q1)) - q1
beta2_of_tip_fixed = sp.atan2(yb - L * S(q2), xb - (2 * L + L * C(q2))) - q2

# (16)-(19): "xb = LC(q1) + LC(q1 + b1)", "yb = LS(q1) + LS(q1 + b1)",
# "xb = 2L + LC(q2) + LC(q2 + b2)", "yb = LS(q2) + LS(q2 + b2)".
tip_left = (L * C(q1) + L * C(psi1), L * S(q1) + L * S(psi1))
tip_right = (2 * L + L * C(q2) + L * C(psi2), L * S(q2) + L * S(psi2))
# (20)-(22): "xb = rC(a) and yb = rS(a)", "r = sqrt(xb^2 + yb^2) and a = tan^-1(yb/xb)",
# "2q1 + b1 = 2a".
r1 = sp.sqrt(xb**2 + yb**2)
r2 = sp.sqrt((xb - 2 * L) ** 2 + yb**2)


def inverse_kinematics(s: int = 1, *, atan2: bool = False) -> dict[str, sp.Expr]:
    """The inverse kinematics as printed (after (22)), ``s`` the upper/lower sign.

    Extraction: "q1 = tan^-1(yb/xb) m cos^-1( sqrt(xb^2 + yb^2) / 2L )"
    ("m" is the symbol font's ∓), "b1 = ±2cos^-1( sqrt(xb^2 + yb^2) / 2L )",
    "q2 = tan^-1( yb/(xb - 2L) ) m cos^-1( sqrt((xb - 2L)^2 + yb^2) / 2L )",
    "b2 = m2cos^-1( sqrt((xb - 2L)^2 + yb^2) / 2L )" (∓ again).

    Parameters
    ----------
    s : {1, -1}, optional
        The upper (``1``, default) or lower (``-1``) sign of the printed ``∓``/``±``.
    atan2 : bool, optional
        Replace the printed one-argument ``tan^-1`` by ``atan2`` (default False).
    """
    a1 = sp.atan2(yb, xb) if atan2 else sp.atan(yb / xb)
    a2 = sp.atan2(yb, xb - 2 * L) if atan2 else sp.atan(yb / (xb - 2 * L))
    d1, d2 = sp.acos(r1 / (2 * L)), sp.acos(r2 / (2 * L))
    return {"q1": a1 - s * d1, "beta1": s * 2 * d1, "q2": a2 - s * d2, "beta2": -s * 2 * d2}


def inverse_kinematics_fixed(s: int = 1) -> dict[str, sp.Expr]:
    """Fixed: ``atan2``, and ``beta2 = ±2 acos(...)`` (paired with ``q2 = (...) ∓ acos``).

    Parameters
    ----------
    s : {1, -1}, optional
        The upper (``1``, default) or lower (``-1``) sign.
    """
    out = inverse_kinematics(s, atan2=True)
    out["beta2"] = s * 2 * sp.acos(r2 / (2 * L))
    return out


# (25): "[C(q1+b1) S(q1+b1); C(q2+b2) S(q2+b2)] [xb'; yb'] = L [S(b1) 0; 0 S(b2)] [q1'; q2']"
eq25_lhs = sp.Matrix([[C(psi1), S(psi1)], [C(psi2), S(psi2)]])
eq25_rhs = L * sp.diag(S(beta1), S(beta2))

_den = S(q2 + beta2 - q1 - beta1)
# J(rho), eq. (26) context: "J(r) = L [ S(q2+b2)S(b1)/S(q2+b2-q1-b1) 0 0 -S(q1+b1)S(b2)/S(...);
#  -C(q2+b2)S(b1)/S(...) 0 0 C(q1+b1)S(b2)/S(...); 0 1 0 0; 0 0 1 0 ]" (one L outside).
_Jcore = sp.Matrix([
    [S(psi2) * S(beta1) / _den, 0, 0, -S(psi1) * S(beta2) / _den],
    [-C(psi2) * S(beta1) / _den, 0, 0, C(psi1) * S(beta2) / _den],
    [0, 1, 0, 0],
    [0, 0, 1, 0],
])
J = L * _Jcore
#: Fixed: L multiplies only the xb, yb rows.
J_fixed = sp.diag(L, L, 1, 1) * _Jcore

_s12 = S(q1 - q2 + beta1 - beta2)
# "J b11 = − S(q1 − q2 − b2) −1 S(q1 − q2 + b1 − b2)"  -> -S(..)/S(..) - 1
Jb11 = -S(q1 - q2 - beta2) / _s12 - 1
# "J b12 = − S(b2) S(q1 − q2 + b1 − b2)"  -> -S(b2)/S(..)
Jb12 = -S(beta2) / _s12
# "J b21 = S(b1) S(q1 − q2 + b1 − b2)"  -> S(b1)/S(..)
Jb21 = S(beta1) / _s12
# "J b22 = − S(q1 − q2 + b1) −1 S(q1 − q2 + b1 − b2)"  -> -S(..)/S(..) - 1
Jb22 = -S(q1 - q2 + beta1) / _s12 - 1
J_beta = sp.Matrix([[Jb11, Jb12], [Jb21, Jb22]])

# ------------------------------------------------- Sec. 3.2 positions
# "p1 = [lc1 C(q1); lc1 S(q1); 0]"
p1 = sp.Matrix([lc1 * C(q1), lc1 * S(q1), 0])
# "p4 = [lc4 C(q2); lc4 S(q2); 0]"  (no 2L: measured from the right base joint)
p4 = sp.Matrix([lc4 * C(q2), lc4 * S(q2), 0])
p4_fixed = sp.Matrix([2 * L + lc4 * C(q2), lc4 * S(q2), 0])
# "p2 = [LC(q1) + lc1 C(q1 + b1); LS(q1) + lc1 S(q1 + b1); 0]"
p2 = sp.Matrix([L * C(q1) + lc1 * C(psi1), L * S(q1) + lc1 * S(psi1), 0])
p2_fixed = sp.Matrix([L * C(q1) + lc2 * C(psi1), L * S(q1) + lc2 * S(psi1), 0])
# "p3 = [2L + LC(q2) + lc3 C(q2 + b2); LS(q2) + lc3 S(q2 + b2); 0]"
p3 = sp.Matrix([2 * L + L * C(q2) + lc3 * C(psi2), L * S(q2) + lc3 * S(psi2), 0])
# "pb = L [C(q1) + C(q1 + b1); S(q1) + S(q1 + b1); 0]"
pb = L * sp.Matrix([C(q1) + C(psi1), S(q1) + S(psi1), 0])
# "0bR = [C(q1+b1) -S(q1+b1) 0; S(q1+b1) C(q1+b1) 0; 0 0 1]"
R_b = sp.Matrix([[C(psi1), -S(psi1), 0], [S(psi1), C(psi1), 0], [0, 0, 1]])
# "b pp = lcp [S(q); -C(q)S(f); C(q)C(f)]"  (q = theta, f = phi in the symbol font)
pp_b = lcp * sp.Matrix([S(theta), -C(theta) * S(phi), C(theta) * C(phi)])
# "pp = 0pb + 0bR bpp"
pp = pb + R_b * pp_b

# Rotation of the pendulum frame, printed entry by entry.
r11 = C(psi1) * C(theta) - S(psi1) * S(phi) * S(theta)  # "C(q1 + β1)C(θ) − S(q1 + β1)S(ϕ)S(θ)"
r12 = -S(psi1) * C(phi)  # "− S(q1 + β1)C(ϕ)"
r13 = C(psi1) * S(theta) + S(psi1) * S(phi) * C(theta)  # "C(q1 + β1)S(θ) + S(q1 + β1)S(ϕ)C(θ)"
r21 = S(psi1) * C(theta) + C(psi1) * S(phi) * S(theta)  # "S(q1 + β1)C(θ) + C(q1 + β1)S(ϕ)S(θ)"
r22 = C(psi1) * C(phi)  # "C(q1 + β1)C(ϕ)"
r23 = S(psi1) * S(theta) - C(psi1) * S(phi) * C(theta)  # "S(q1 + β1)S(θ) − C(q1 + β1)S(ϕ)C(θ)"
r31 = -C(phi) * S(theta)  # "− C(ϕ)S(θ)"
r32 = S(phi)  # "S(ϕ)"
r33 = C(phi) * C(theta)  # "C(ϕ)C(θ)"
R_p = sp.Matrix([[r11, r12, r13], [r21, r22, r23], [r31, r32, r33]])


def skew(v: sp.Matrix) -> sp.Matrix:
    """S(v) as printed: "[0 -v3 v2; v3 0 -v1; -v2 v1 0]".

    Parameters
    ----------
    v : sympy.Matrix, shape (3, 1)
        The vector.
    """
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def omega_p_eq30() -> sp.Matrix:
    """Eq. (30): "w_p = 1/2 [S(r1) S(r2) S(r3)] [r1'; r2'; r3']" from the printed r_ij."""
    cols = [R_p[:, i] for i in range(3)]
    return sp.Rational(1, 2) * sum(
        (skew(c) * time_derivative(c, list(rho), list(rhod)) for c in cols), sp.zeros(3, 1))


# "w_p = [C(q1 + b1)f' - S(q1 + b1)C(f)q'; S(q1 + b1)f' + C(q1 + b1)C(f)q'; q1' + b1' + S(f)q']"
omega_p = sp.Matrix([
    C(psi1) * dphi - S(psi1) * C(phi) * dtheta,
    S(psi1) * dphi + C(psi1) * C(phi) * dtheta,
    dq1 + dbeta1 + S(phi) * dtheta,
])
# "0Ip = 0bR [Ipx 0 0; 0 Ipx 0; 0 0 Ipz] 0bR^T" (the extraction reads the
# rotation's sub/superscripts as "0 b"; if the original reads "0 p" it is R_p).
Ip = R_b * sp.diag(Ipx, Ipx, Ipz) * R_b.T
Ip_fixed = R_p * sp.diag(Ipx, Ipx, Ipz) * R_p.T

# ----------------------------------------------------------- M(rho), (8)
_cc = C(phi) ** 2 * C(theta) ** 2
# "m11 = I1 + I2 + Ipx + L^2m2 + 2L^2mp + lc1^2m1 + lc2^2m2 + lcp^2 mp − Ipx C(ϕ)^2C(θ)^2
#  + Ipz C(ϕ)^2C(θ)^2 + 2L^2mp c(β1) − lcp^2 C(ϕ)^2C(θ)^2 + 2L lc2m2C(β1)
#  + 4L lcp mp C(β1/2)^2S(θ) + 2L lcp mp S(β1)C(θ)S(ϕ)"
m11 = (I1 + I2 + Ipx + L**2 * m2 + 2 * L**2 * mp + lc1**2 * m1 + lc2**2 * m2 + lcp**2 * mp
       - Ipx * _cc + Ipz * _cc + 2 * L**2 * mp * C(beta1) - lcp**2 * _cc
       + 2 * L * lc2 * m2 * C(beta1) + 4 * L * lcp * mp * C(beta1 / 2) ** 2 * S(theta)
       + 2 * L * lcp * mp * S(beta1) * C(theta) * S(phi))
m11_fixed = m11 + lcp**2 * _cc - lcp**2 * mp * _cc
# "m12 = I2 + Ipx + L^2mp + lc2^2m2 + lcp^2 mp + L^2mp C(β1) + Ipz C(ϕ)^2C(θ)^2
#  − Ipx C(ϕ)^2C(θ)^2 − lcp^2 C(ϕ)^2C(θ)^2 + L lc2m2C(β1) + 2L lcp mp S(θ)
#  + L lcp mp C(β1)S(θ) + L lcp mp S(β1)C(θ)S(ϕ)"
m12 = (I2 + Ipx + L**2 * mp + lc2**2 * m2 + lcp**2 * mp + L**2 * mp * C(beta1)
       + Ipz * _cc - Ipx * _cc - lcp**2 * _cc + L * lc2 * m2 * C(beta1)
       + 2 * L * lcp * mp * S(theta) + L * lcp * mp * C(beta1) * S(theta)
       + L * lcp * mp * S(beta1) * C(theta) * S(phi))
m12_fixed = m12 + lcp**2 * _cc - lcp**2 * mp * _cc
# "m13 = − C(ϕ)C(θ) L lcp mp 1 + C(β1) − C(ϕ)C(θ)(Ipx − Ipz + lcp^2 mp)S(θ)"
# (the bracket around 1 + C(β1) is lost, as in a3 and a4 where it survives)
m13 = -C(phi) * C(theta) * L * lcp * mp * (1 + C(beta1)) - C(phi) * C(theta) * X * S(theta)
m13_literal = -C(phi) * C(theta) * L * lcp * mp + C(beta1) - C(phi) * C(theta) * X * S(theta)
# "m14 = lcp^2 mp S(ϕ) + 2L lcp mp S(ϕ)S(θ)C(β1/2)^2 + Ipx S(ϕ) + L lcp mp S(β1)C(θ)"
m14 = (lcp**2 * mp * S(phi) + 2 * L * lcp * mp * S(phi) * S(theta) * C(beta1 / 2) ** 2
       + Ipx * S(phi) + L * lcp * mp * S(beta1) * C(theta))
# "m22 = I2 + Ipx + L^2mp + lc2^2m2 + lcp^2 mp − (Ipx − Ipz + lcp^2 mp)C(ϕ)^2C(θ)^2 + 2L lcp mp S(θ)"
m22 = I2 + Ipx + L**2 * mp + lc2**2 * m2 + lcp**2 * mp - X * _cc + 2 * L * lcp * mp * S(theta)
# "m23 = − C(ϕ)C(θ) S(θ)(Ipx − Ipz + lcp^2 mp) + L lcp mp"
# (layout reading: −C(ϕ)C(θ) [S(θ)(...) + L lcp mp], outer bracket lost)
m23 = -C(phi) * C(theta) * (S(theta) * X + L * lcp * mp)
m23_literal = -C(phi) * C(theta) * S(theta) * X + L * lcp * mp
# "m24 = S(ϕ) Ipx + lcp^2 mp + L lcp mp S(θ)"  (layout reading: S(ϕ)[Ipx + ...])
m24 = S(phi) * (Ipx + lcp**2 * mp + L * lcp * mp * S(theta))
m24_literal = S(phi) * Ipx + lcp**2 * mp + L * lcp * mp * S(theta)
# "m33 = Ipz + (Ipx − Ipz + lcp^2 mp)C(θ)^2"
m33 = Ipz + X * C(theta) ** 2
# "m44 = Ipz + lcp^2 mp"
m44 = Ipz + lcp**2 * mp
m44_fixed = Ipx + lcp**2 * mp
# "m55 = m4lc4^2 + m3 L [2] + lc3^2 + 2L lc3C(β2) + I4 + I3"  (the square of L is on
# the next line; layout reading m3 [L^2 + lc3^2 + 2 L lc3 C(β2)])
m55 = m4 * lc4**2 + m3 * (L**2 + lc3**2 + 2 * L * lc3 * C(beta2)) + I4 + I3
m55_literal = m4 * lc4**2 + m3 * L**2 + lc3**2 + 2 * L * lc3 * C(beta2) + I4 + I3
# "m56 = m3 lc3^2 + L lc3C(β2) + I3"  (reading m3 [lc3^2 + L lc3 C(β2)] + I3, or m3 missing)
m56 = m3 * (lc3**2 + L * lc3 * C(beta2)) + I3
m56_literal = m3 * lc3**2 + L * lc3 * C(beta2) + I3
# "m66 = m3lc3^2 + I3"
m66 = m3 * lc3**2 + I3
#: m34 = m43 appear in the printed matrix (and m_r23 = m34) but are never defined.
m34 = sp.Integer(0)


def mass_matrix(entries: dict | None = None, *, layout_fixed: bool = False) -> sp.Matrix:
    """M(rho) in the printed layout.

    The extraction's column 5 reads "0 0 0 0 m55 m55": the (6, 5) entry is
    printed as m55 (symmetry needs m56). ``layout_fixed=True`` puts m56 there.

    Parameters
    ----------
    entries : dict, optional
        Overrides of any of the module-level m_ij by name (e.g. the ``*_fixed``).
    layout_fixed : bool, optional
        Put m56 at (6, 5), where the extraction prints m55 (default False).
    """
    e = {"m11": m11, "m12": m12, "m13": m13, "m14": m14, "m22": m22, "m23": m23,
         "m24": m24, "m33": m33, "m34": m34, "m44": m44, "m55": m55, "m56": m56, "m66": m66}
    e.update(entries or {})
    M = sp.zeros(6, 6)
    for (i, j), k in {(0, 0): "m11", (0, 1): "m12", (0, 2): "m13", (0, 3): "m14", (1, 1): "m22",
                      (1, 2): "m23", (1, 3): "m24", (2, 2): "m33", (2, 3): "m34", (3, 3): "m44",
                      (4, 4): "m55", (4, 5): "m56", (5, 5): "m66"}.items():
        M[i, j] = M[j, i] = e[k]
    M[5, 4] = e["m56"] if layout_fixed else e["m55"]
    return M


# ----------------------------------------------------- C(rho, rhod), (10)-(11)
# "a1 = L lcp mp C(β1)C(θ)S(ϕ) − LS(β1)(lc2m2 + L mp + lcp mp S(θ))"
a1 = L * lcp * mp * C(beta1) * C(theta) * S(phi) - L * S(beta1) * (lc2 * m2 + L * mp + lcp * mp * S(theta))
# "a2 = C(ϕ)C(θ) L lcp mp S(β1) + C(ϕ)C(θ)(Ipx − Ipz + lcp^2 mp)C(θ)S(ϕ)"
a2 = C(phi) * C(theta) * L * lcp * mp * S(beta1) + C(phi) * C(theta) * X * C(theta) * S(phi)
# "a3 = − L lcp mp S(β1)S(θ)S(ϕ) + C(θ) L lcp mp (1 + C(β1)) + C(θ)(Ipx − Ipz + lcp^2 mp)C(ϕ)^2S(θ)"
a3 = (-L * lcp * mp * S(beta1) * S(theta) * S(phi) + C(theta) * L * lcp * mp * (1 + C(beta1))
      + C(theta) * X * C(phi) ** 2 * S(theta))
# "a4 = C(θ)S(ϕ) L lcp mp (1 + C(β1)) + C(θ)S(ϕ)(Ipx − Ipz + lcp^2 mp)S(θ)"
a4 = C(theta) * S(phi) * L * lcp * mp * (1 + C(beta1)) + C(theta) * S(phi) * X * S(theta)
# "a5 = 1 C(ϕ) Ipx + lcp^2 mp − (Ipx − Ipz + lcp^2 mp)C(2θ) 2 + 2C(ϕ) L lcp mp C(β1/2)^2S(θ)"
# (the "1 ... 2" is the fraction 1/2; layout reading 1/2 C(ϕ)[Ipx + lcp^2 mp − (...)C(2θ)])
a5 = (sp.Rational(1, 2) * C(phi) * (Ipx + lcp**2 * mp - X * C(2 * theta))
      + 2 * C(phi) * L * lcp * mp * C(beta1 / 2) ** 2 * S(theta))
a5_literal = (sp.Rational(1, 2) * C(phi) * Ipx + lcp**2 * mp - X * C(2 * theta)
              + 2 * C(phi) * L * lcp * mp * C(beta1 / 2) ** 2 * S(theta))
# "a6 = L lcp mp 2C(β1/2)^2C(θ)S(ϕ) − S(β1)S(θ)"  (layout reading L lcp mp [...])
a6 = L * lcp * mp * (2 * C(beta1 / 2) ** 2 * C(theta) * S(phi) - S(beta1) * S(theta))
a6_literal = L * lcp * mp * 2 * C(beta1 / 2) ** 2 * C(theta) * S(phi) - S(beta1) * S(theta)
# "a7 = (Ipx − Ipz + lcp^2 mp)C(ϕ)S(ϕ)C(θ)^2"
a7 = X * C(phi) * S(phi) * C(theta) ** 2
# "a8 = C(θ) L lcp mp + (Ipx − Ipz + lcp^2 mp)C(ϕ)^2S(θ)"
# (reading C(θ)[L lcp mp + (...)C(ϕ)^2 S(θ)]; literally a C(θ) is missing)
a8 = C(theta) * (L * lcp * mp + X * C(phi) ** 2 * S(theta))
a8_literal = C(theta) * L * lcp * mp + X * C(phi) ** 2 * S(theta)
# "a9 = C(θ)S(ϕ) L lcp mp + (Ipx − Ipz + lcp^2 mp)S(θ)"
# (reading C(θ)S(ϕ)[L lcp mp + (...)S(θ)]; literally C(θ)S(ϕ) is missing)
a9 = C(theta) * S(phi) * (L * lcp * mp + X * S(theta))
a9_literal = C(theta) * S(phi) * L * lcp * mp + X * S(theta)
# "a10 = 1 C(ϕ) Ipx + lcp^2 mp − (Ipx − Ipz + lcp^2 mp)C(2θ) 2 + C(ϕ) L lcp mp C(β1/2)^2S(θ)"
# (the right-hand side stands between a8 and a11 in the extraction, "a10 =" elsewhere)
a10 = (sp.Rational(1, 2) * C(phi) * (Ipx + lcp**2 * mp - X * C(2 * theta))
       + C(phi) * L * lcp * mp * C(beta1 / 2) ** 2 * S(theta))
#: Fixed: no C(β1/2)^2 (the β1 row of M does not depend on β1, so c23, c24 cannot).
a10_fixed = (sp.Rational(1, 2) * C(phi) * (Ipx + lcp**2 * mp - X * C(2 * theta))
             + C(phi) * L * lcp * mp * S(theta))
# "a11 = L lcp mp C(θ)S(ϕ)"
a11 = L * lcp * mp * C(theta) * S(phi)
# "a12 = − 1 C(ϕ) Ipx + lcp^2 mp + (Ipx − Ipz + lcp^2 mp)C(2θ) 2"  (−1/2 C(ϕ)[...])
a12 = -sp.Rational(1, 2) * C(phi) * (Ipx + lcp**2 * mp + X * C(2 * theta))
# "a13 = − (Ipx − Ipz + lcp^2 mp)C(θ)S(θ)"
a13 = -X * C(theta) * S(theta)


def coriolis_entries(a: dict | None = None) -> dict[str, sp.Expr]:
    """c_ij as printed, in terms of a1..a13 (``a`` overrides, e.g. {"a10": a10_fixed}).

    Extraction (dots of the rates lost): "c11 = a1β1 + a2ϕ + a3θ",
    "c12 = a1(q1 + β1) + a2ϕ + a3θ", "c13 = a2(q1 + β1) + a4ϕ + a5θ",
    "c14 = a3(q1 + β1) + a5ϕ + a6θ", "c21 = − a1q1 + a7ϕ + a8θ", "c22 = a7ϕ + a8θ",
    "c23 = a7(q1 + β1) + a9ϕ + a10θ", "c24 = a8(q1 + β1) + a10ϕ + a11θ",
    "c31 = − a2q1 − a7β1 + a12θ", "c32 = − a7(q1 + β1) + a12θ", "c33 = a13θ",
    "c34 = a12(q1 + β1) + a13ϕ = − c43", "c41 = − a3q1 − a8β1 − a12ϕ",
    "c42 = − a8(q1 + β1) − a12ϕ", "c44 = 0", "c55 = − m3 L lc3S(β2)β2",
    "c56 = − m3 L lc3S(β2)(q2 + β2)", "c65 = m3 L lc3S(β2)q2", "c66 = 0".

    Parameters
    ----------
    a : dict, optional
        Overrides of a1..a13 by name (e.g. ``{"a10": a10_fixed}``).
    """
    A = {f"a{i}": v for i, v in enumerate(
        (a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13), start=1)}
    A.update(a or {})
    a_ = [None] + [A[f"a{i}"] for i in range(1, 14)]
    w1 = dq1 + dbeta1
    c = {
        "c11": a_[1] * dbeta1 + a_[2] * dphi + a_[3] * dtheta,
        "c12": a_[1] * w1 + a_[2] * dphi + a_[3] * dtheta,
        "c13": a_[2] * w1 + a_[4] * dphi + a_[5] * dtheta,
        "c14": a_[3] * w1 + a_[5] * dphi + a_[6] * dtheta,
        "c21": -a_[1] * dq1 + a_[7] * dphi + a_[8] * dtheta,
        "c22": a_[7] * dphi + a_[8] * dtheta,
        "c23": a_[7] * w1 + a_[9] * dphi + a_[10] * dtheta,
        "c24": a_[8] * w1 + a_[10] * dphi + a_[11] * dtheta,
        "c31": -a_[2] * dq1 - a_[7] * dbeta1 + a_[12] * dtheta,
        "c32": -a_[7] * w1 + a_[12] * dtheta,
        "c33": a_[13] * dtheta,
        "c34": a_[12] * w1 + a_[13] * dphi,
        "c41": -a_[3] * dq1 - a_[8] * dbeta1 - a_[12] * dphi,
        "c42": -a_[8] * w1 - a_[12] * dphi,
        "c44": sp.Integer(0),
        "c55": -m3 * L * lc3 * S(beta2) * dbeta2,
        "c56": -m3 * L * lc3 * S(beta2) * (dq2 + dbeta2),
        "c65": m3 * L * lc3 * S(beta2) * dq2,
        "c66": sp.Integer(0),
    }
    c["c43"] = -c["c34"]
    return c


def coriolis_matrix(a: dict | None = None) -> sp.Matrix:
    """C(rho, rhod) in the printed layout (zeros outside the two blocks).

    Parameters
    ----------
    a : dict, optional
        Overrides of a1..a13, as in :func:`coriolis_entries`.
    """
    c = coriolis_entries(a)
    Cm = sp.zeros(6, 6)
    for i, j in [(i, j) for i in range(4) for j in range(4)] + [(4, 4), (4, 5), (5, 4), (5, 5)]:
        Cm[i, j] = c[f"c{i + 1}{j + 1}"]
    return Cm


# ------------------------------------------------------ g(rho), gamma(rho), R
# "U(r) = - mp go^T pp"; "g(r) = dU/dr = mglcp d(C(q)C(f))/dr";
# "g(r) = - mp glcp [0 0 S(f)C(q) C(f)S(q) 0 0]^T" (the first display has "mglcp").
potential = mp * g * lcp * C(theta) * C(phi)
gravity = -mp * g * lcp * sp.Matrix([0, 0, S(phi) * C(theta), C(phi) * S(theta), 0, 0])
# "gamma(r) = [L[C(q1) + C(q1 + b1) - 2 - C(q2) - C(q2 + b2)]; L[S(q1) + S(q1 + b1) - S(q2) - S(q2 + b2)]]"
gamma = sp.Matrix([L * (C(q1) + C(psi1) - 2 - C(q2) - C(psi2)),
                   L * (S(q1) + S(psi1) - S(q2) - S(psi2))])
# "q = [1 0 0 0 0 0; 0 0 1 0 0 0; 0 0 0 1 0 0; 0 0 0 0 1 0] r"
dalpha = sp.Matrix([[1, 0, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0]])
# "R(r) = [1 0 0 0; Jb11 0 0 Jb12; 0 1 0 0; 0 0 1 0; 0 0 0 1; Jb21 0 0 Jb22]"
R = sp.Matrix([[1, 0, 0, 0], [Jb11, 0, 0, Jb12], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1],
               [Jb21, 0, 0, Jb22]])


# ---------------------------------------------------- reduced model, (13)
def reduced_mass(m, Jb) -> dict[str, sp.Expr]:
    """m_r11..m_r44 as printed, from any M ``m`` (indexable ``m[i, j]``, 0-based) and J_beta ``Jb``.

    Extraction: "mr11 = m66 Jβ21^2 + m22 Jβ11^2 + 2m12 Jβ11 + m11", "mr12 = m13 + Jβ11m23",
    "mr13 = m14 + Jβ11m24", "mr14 = Jβ21m56 + Jβ12(m12 + Jβ11m22) + Jβ21 Jβ22m66",
    "mr22 = m33", "mr23 = m34", "mr24 = Jβ12m23", "mr33 = m44", "mr34 = Jβ12m24",
    "mr44 = m66 Jβ22^2 + m22 Jβ12^2 + 2m56 Jβ11 + m55".

    Parameters
    ----------
    m : sympy.Matrix or numpy.ndarray, shape (6, 6)
        The inertia matrix M, indexable ``m[i, j]`` (0-based).
    Jb : sympy.Matrix or numpy.ndarray, shape (2, 2)
        The passive-rate Jacobian J_beta.
    """
    M_ = lambda i, j: m[i - 1, j - 1]  # noqa: E731  (1-based, as the paper)
    J11, J12, J21, J22 = Jb[0, 0], Jb[0, 1], Jb[1, 0], Jb[1, 1]
    return {
        "mr11": M_(6, 6) * J21**2 + M_(2, 2) * J11**2 + 2 * M_(1, 2) * J11 + M_(1, 1),
        "mr12": M_(1, 3) + J11 * M_(2, 3),
        "mr13": M_(1, 4) + J11 * M_(2, 4),
        "mr14": J21 * M_(5, 6) + J12 * (M_(1, 2) + J11 * M_(2, 2)) + J21 * J22 * M_(6, 6),
        "mr22": M_(3, 3),
        "mr23": M_(3, 4),
        "mr24": J12 * M_(2, 3),
        "mr33": M_(4, 4),
        "mr34": J12 * M_(2, 4),
        "mr44": M_(6, 6) * J22**2 + M_(2, 2) * J12**2 + 2 * M_(5, 6) * J11 + M_(5, 5),
    }


def reduced_mass_fixed(m, Jb) -> dict[str, sp.Expr]:
    """As :func:`reduced_mass` with ``2 m56 Jβ22`` in m_r44.

    Parameters
    ----------
    m, Jb : sympy.Matrix or numpy.ndarray
        M (6, 6) and J_beta (2, 2), as in :func:`reduced_mass`.
    """
    out = reduced_mass(m, Jb)
    out["mr44"] = m[5, 5] * Jb[1, 1] ** 2 + m[1, 1] * Jb[0, 1] ** 2 + 2 * m[4, 5] * Jb[1, 1] + m[4, 4]
    return out


def reduced_coriolis(c, m, Jb, Jbd, *, p=1) -> dict[str, sp.Expr]:
    """c_r11..c_r44 as printed, from C ``c``, M ``m``, J_beta ``Jb`` and its rate ``Jbd``.

    The extraction puts each line's derivative dot at the start of the line; the
    dotted J_beta is placed where the layout allows (one per dotted line).
    "cr11 = c66 Jβ21^2 + Jβ21m66 J'β21 + c11 + c21 Jβ11 + Jβ11(c12 + c22 Jβ11) + J'β11(m12 + Jβ11m22)",
    "cr12 = c13 + c23 Jβ11", "cr13 = c14 + c24 Jβ11",
    "cr14 = Jβ12(c12 + c22 Jβ11) + J'β12(m12 + Jβ11m22) + c65 Jβ21 + c66 Jβ21 Jβ22 + Jβ21 J'β22m66",
    "cr21 = c31 + J'β11m23 + c32 Jβ11", "cr22 = c33", "cr23 = c34", "cr24 = J'β12m23 + c32 Jβ12",
    "cr31 = c41 + J'β11m24 + c42 Jβ11", "cr32 = c43", "cr33 = c44", "cr34 = J'β12m24 + c42 Jβ12",
    "cr41 = Jβ21(c56 + c66 Jβ22) + J'β21(m56 + Jβ22m66) + c21 Jβ12 + c22 Jβ11 Jβ12 + Jβ12 J'β11m22",
    "cr42 = c23 Jβ12", "cr43 = c24 Jβ12",
    "cr44 = c22 Jβ12^2 + Jβ12m22 J'β12 + c55 + c65 Jβ22 + Jβ22(c56 + c66 Jβ22) + J'β22 p (m56 + Jβ22m66)".

    ``p`` is the stray "p" of c_r44 (``p=1`` drops it; no symbol p is defined there,
    in Sec. 2 p is the number of constraints, 2).

    Parameters
    ----------
    c, m : sympy.Matrix or numpy.ndarray, shape (6, 6)
        C and M, indexable ``[i, j]`` (0-based).
    Jb, Jbd : sympy.Matrix or numpy.ndarray, shape (2, 2)
        J_beta and its time derivative.
    p : sympy.Expr or float, optional
        The stray factor of c_r44 (default 1, which drops it).
    """
    M_ = lambda i, j: m[i - 1, j - 1]  # noqa: E731
    c_ = lambda i, j: c[i - 1, j - 1]  # noqa: E731
    J11, J12, J21, J22 = Jb[0, 0], Jb[0, 1], Jb[1, 0], Jb[1, 1]
    D11, D12, D21, D22 = Jbd[0, 0], Jbd[0, 1], Jbd[1, 0], Jbd[1, 1]
    return {
        "cr11": (c_(6, 6) * J21**2 + J21 * M_(6, 6) * D21 + c_(1, 1) + c_(2, 1) * J11
                 + J11 * (c_(1, 2) + c_(2, 2) * J11) + D11 * (M_(1, 2) + J11 * M_(2, 2))),
        "cr12": c_(1, 3) + c_(2, 3) * J11,
        "cr13": c_(1, 4) + c_(2, 4) * J11,
        "cr14": (J12 * (c_(1, 2) + c_(2, 2) * J11) + D12 * (M_(1, 2) + J11 * M_(2, 2))
                 + c_(6, 5) * J21 + c_(6, 6) * J21 * J22 + J21 * D22 * M_(6, 6)),
        "cr21": c_(3, 1) + D11 * M_(2, 3) + c_(3, 2) * J11,
        "cr22": c_(3, 3),
        "cr23": c_(3, 4),
        "cr24": D12 * M_(2, 3) + c_(3, 2) * J12,
        "cr31": c_(4, 1) + D11 * M_(2, 4) + c_(4, 2) * J11,
        "cr32": c_(4, 3),
        "cr33": c_(4, 4),
        "cr34": D12 * M_(2, 4) + c_(4, 2) * J12,
        "cr41": (J21 * (c_(5, 6) + c_(6, 6) * J22) + D21 * (M_(5, 6) + J22 * M_(6, 6))
                 + c_(2, 1) * J12 + c_(2, 2) * J11 * J12 + J12 * D11 * M_(2, 2)),
        "cr42": c_(2, 3) * J12,
        "cr43": c_(2, 4) * J12,
        "cr44": (c_(2, 2) * J12**2 + J12 * M_(2, 2) * D12 + c_(5, 5) + c_(6, 5) * J22
                 + J22 * (c_(5, 6) + c_(6, 6) * J22) + D22 * p * (M_(5, 6) + J22 * M_(6, 6))),
    }


# ------------------------------------------ linearization (Sec. 4.2.1)
# The printed closed form (h1..h4, a53 .. b82) is kept once, numerically, as
# sipfbm.model.linearization.paper_closed_form; tests/test_errata.py compares with it.
