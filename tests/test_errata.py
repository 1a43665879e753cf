"""Errata of Soto and Campa (2015), Sec. 3-4: the printed entries against the derivation.

Each ``test_erratum_*`` shows that the printed entry (``sipfbm.symbolic.paper``)
disagrees with the derivation (``sipfbm.symbolic.model``) and that the
corrected one agrees; ``test_lost_bracket_*`` covers the extraction artefacts;
``test_agrees_*`` the entries that are right as printed. See ``docs/errata.md``.

Criterion: numeric evaluation at 5 random points (angles in (-pi, pi), rates in
(-2, 2), parameters in (0.5, 2)), relative tolerance 1e-9.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp

from sipfbm.control import PAPER_G, PAPER_K, PAPER_Q, lqr
from sipfbm.model.linearization import paper_closed_form
from sipfbm.core.params import PARAM_NAMES, Parameters
from sipfbm.core.state import RHO_OF_Q
from sipfbm.symbolic import constrained as cc
from sipfbm.symbolic import model as mdl
from sipfbm.symbolic import paper as pa

TOL = 1e-9
N_POINTS = 5
L = mdl.P["L"]
SYMS = [*mdl.rho, *mdl.rhod, *mdl.params, pa.xb, pa.yb]
RHO_E = dict(zip(mdl.rho, (0, sp.pi / 2, 0, 0, sp.pi / 2, sp.pi / 2)))


def _points(seed: int = 2015) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    n_par = len(mdl.params)
    return [np.r_[rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6),
                  rng.uniform(0.5, 2.0, n_par), rng.uniform(-1, 1, 2)] for _ in range(N_POINTS)]


POINTS = _points()


def evaluate(expr, points=POINTS) -> list[np.ndarray]:
    f = sp.lambdify(SYMS, expr, "numpy")
    values = [np.asarray(f(*p), dtype=float) for p in points]
    assert all(np.all(np.isfinite(v)) for v in values), "non-finite value: no evidence either way"
    return values


def rel_err(a, b, points=POINTS) -> float:
    """Largest |a - b| / max(1, |b|) over the points (a, b: expressions or matrices)."""
    va, vb = evaluate(a, points), evaluate(b, points)
    return max(float(np.max(np.abs(x - y)) / max(1.0, float(np.max(np.abs(y))))) for x, y in zip(va, vb))


def agrees(a, b, points=POINTS) -> bool:
    return rel_err(a, b, points) < TOL


@pytest.fixture(scope="module")
def d():
    """The derived model, built once."""
    M = mdl.mass_matrix()
    C = mdl.coriolis_matrix()
    R = mdl.projection_matrix()
    Rd = mdl.projection_matrix_rate()
    Jb = mdl.passive_jacobian()
    Jbd = sp.Matrix([[Rd[b, 0], Rd[b, 3]] for b in (1, 5)])
    return SimpleNamespace(
        M=M, C=C, g=mdl.gravity_vector(), U=mdl.potential_energy(), R=R, Rd=Rd, Jb=Jb, Jbd=Jbd,
        kin=mdl.kinematics(), gamma=mdl.constraints(),
        Mbar=R.T * M * R, Cbar=R.T * C * R + R.T * M * Rd,
    )


M_INDEX = {"m11": (0, 0), "m12": (0, 1), "m13": (0, 2), "m14": (0, 3), "m22": (1, 1),
           "m23": (1, 2), "m24": (1, 3), "m33": (2, 2), "m34": (2, 3), "m44": (3, 3),
           "m55": (4, 4), "m56": (4, 5), "m66": (5, 5)}
M_FIXED = {"m11": pa.m11_fixed, "m12": pa.m12_fixed, "m44": pa.m44_fixed}


# ----------------------------------------------------------- kinematics helpers
def _closed_configs(n: int = N_POINTS, seed: int = 7):
    """Assembled configurations near the paper's square, by the corrected inverse kinematics.

    Returns a list of (L, xb, yb, q1, beta1, q2, beta2) with the loop closed to 1e-12.
    """
    rng = np.random.default_rng(seed)
    ik = {k: sp.lambdify((L, pa.xb, pa.yb), v) for k, v in pa.inverse_kinematics_fixed(1).items()}
    out = []
    for _ in range(n):
        Lv = rng.uniform(0.5, 2.0)
        x, y = Lv * (1 + rng.uniform(-0.3, 0.3)), Lv * (1 + rng.uniform(-0.3, 0.3))
        out.append((Lv, x, y, *(float(ik[k](Lv, x, y)) for k in ("q1", "beta1", "q2", "beta2"))))
    return out


CONFIGS = _closed_configs()


def _tips(Lv, q1, b1, q2, b2):
    left = (Lv * math.cos(q1) + Lv * math.cos(q1 + b1), Lv * math.sin(q1) + Lv * math.sin(q1 + b1))
    right = (2 * Lv + Lv * math.cos(q2) + Lv * math.cos(q2 + b2), Lv * math.sin(q2) + Lv * math.sin(q2 + b2))
    return left, right


def _closes(Lv, x, y, q1, b1, q2, b2) -> bool:
    left, right = _tips(Lv, q1, b1, q2, b2)
    return bool(np.allclose(left, (x, y), atol=1e-12 * Lv) and np.allclose(right, (x, y), atol=1e-12 * Lv))


def _config_points(seed: int = 11) -> list[np.ndarray]:
    """POINTS with rho replaced by assembled configurations (phi, theta kept random)."""
    pts = []
    for p, (Lv, x, y, q1, b1, q2, b2) in zip(_points(seed), CONFIGS):
        p = p.copy()
        p[[0, 1, 4, 5]] = q1, b1, q2, b2
        p[12] = Lv  # L is the first parameter
        p[-2:] = x, y
        pts.append(p)
    return pts


# =================================================================== errata
def test_erratum_p2_uses_lc1_instead_of_lc2(d):
    assert not agrees(pa.p2, d.kin.p2)
    assert agrees(pa.p2_fixed, d.kin.p2)


def test_erratum_p4_lacks_the_2L_offset_harmless(d):
    assert not agrees(pa.p4, d.kin.p4)
    assert agrees(pa.p4_fixed, d.kin.p4)
    # A constant offset: the velocity, hence K and M, are unaffected.
    vel = lambda p: p.jacobian(list(mdl.rho)) * mdl.rhod  # noqa: E731
    assert agrees(vel(pa.p4), vel(d.kin.p4))


def test_erratum_pendulum_inertia_rotated_by_base_frame(d):
    w, P = d.kin.omega_p_body, mdl.P
    rot = P["Ipx"] * (w[0] ** 2 + w[1] ** 2) + P["Ipz"] * w[2] ** 2
    quad = lambda I: (pa.omega_p.T * I * pa.omega_p)[0, 0]  # noqa: E731
    assert not agrees(quad(pa.Ip), rot)  # 0bR diag 0bR^T
    assert agrees(quad(pa.Ip_fixed), rot)  # 0pR diag 0pR^T


def test_erratum_m11_m12_lcp2_term_misses_mp(d):
    for name in ("m11", "m12"):
        i, j = M_INDEX[name]
        assert not agrees(getattr(pa, name), d.M[i, j]), name
        assert agrees(M_FIXED[name], d.M[i, j]), name


def test_erratum_m44_has_Ipz_instead_of_Ipx(d):
    assert not agrees(pa.m44, d.M[3, 3])
    assert agrees(pa.m44_fixed, d.M[3, 3])


def test_erratum_M_layout_entry_65_printed_m55(d):
    printed = pa.mass_matrix(M_FIXED)
    assert printed != printed.T
    assert not agrees(printed, d.M)
    assert agrees(pa.mass_matrix(M_FIXED, layout_fixed=True), d.M)


def test_erratum_a10_spurious_cos_half_beta1_squared(d):
    c = pa.coriolis_entries()
    cf = pa.coriolis_entries({"a10": pa.a10_fixed})
    for name, (i, j) in {"c23": (1, 2), "c24": (1, 3)}.items():
        assert not agrees(c[name], d.C[i, j]), name
        assert agrees(cf[name], d.C[i, j]), name
    # Not merely another factorization: the Coriolis vector itself differs ...
    C_p, C_f = pa.coriolis_matrix(), pa.coriolis_matrix({"a10": pa.a10_fixed})
    assert not agrees(C_p * mdl.rhod, d.C * mdl.rhod)
    assert agrees(C_f * mdl.rhod, d.C * mdl.rhod)
    # ... and Mdot - 2C is skew only with the fix.
    Mdot = cc.time_derivative(d.M, list(mdl.rho), list(mdl.rhod))
    sym = lambda Cm: (Mdot - 2 * Cm) + (Mdot - 2 * Cm).T  # noqa: E731
    assert not agrees(sym(C_p), sp.zeros(6, 6))
    assert agrees(sym(C_f), sp.zeros(6, 6))


def test_erratum_mr44_has_Jb11_instead_of_Jb22(d):
    assert not agrees(pa.reduced_mass(d.M, d.Jb)["mr44"], d.Mbar[3, 3])
    assert agrees(pa.reduced_mass_fixed(d.M, d.Jb)["mr44"], d.Mbar[3, 3])


def test_erratum_cr44_stray_p(d):
    assert not agrees(pa.reduced_coriolis(d.C, d.M, d.Jb, d.Jbd, p=2)["cr44"], d.Cbar[3, 3])
    assert agrees(pa.reduced_coriolis(d.C, d.M, d.Jb, d.Jbd, p=1)["cr44"], d.Cbar[3, 3])


def test_erratum_J_has_L_on_the_identity_rows(d):
    pb = d.kin.pb
    J_derived = (pb[:2, :].jacobian(list(mdl.rho)) * d.R).col_join(d.R[2:4, :])
    pts = _config_points()
    assert not agrees(pa.J, J_derived, pts)
    assert agrees(pa.J_fixed, J_derived, pts)


def test_erratum_beta_of_tip_is_the_absolute_angle():
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    f1 = sp.lambdify((L, pa.xb, pa.yb, mdl.rho[0]), pa.beta1_of_tip)
    f2 = sp.lambdify((L, pa.xb, pa.yb, mdl.rho[4]), pa.beta2_of_tip)
    g1 = sp.lambdify((L, pa.xb, pa.yb, mdl.rho[0]), pa.beta1_of_tip_fixed)
    g2 = sp.lambdify((L, pa.xb, pa.yb, mdl.rho[4]), pa.beta2_of_tip_fixed)
    for Lv, x, y, q1, b1, q2, b2 in CONFIGS:
        assert abs(wrap(f1(Lv, x, y, q1) - b1)) > 1e-3 and abs(wrap(f2(Lv, x, y, q2) - b2)) > 1e-3
        # printed value = q_i + beta_i modulo pi (one-argument tan^-1)
        assert abs(math.sin(f1(Lv, x, y, q1) - (q1 + b1))) < 1e-12
        assert abs(math.sin(f2(Lv, x, y, q2) - (q2 + b2))) < 1e-12
        assert abs(wrap(g1(Lv, x, y, q1) - b1)) < 1e-12 and abs(wrap(g2(Lv, x, y, q2) - b2)) < 1e-12


def _ik(sol):
    fs = {k: sp.lambdify((L, pa.xb, pa.yb), v) for k, v in sol.items()}
    return lambda Lv, x, y: tuple(float(fs[k](Lv, x, y)) for k in ("q1", "beta1", "q2", "beta2"))


def test_erratum_inverse_kinematics_beta2_sign():
    for s in (1, -1):
        printed = _ik(pa.inverse_kinematics(s, atan2=True))
        fixed = _ik(pa.inverse_kinematics_fixed(s))
        for Lv, x, y, *_ in CONFIGS:
            assert not _closes(Lv, x, y, *printed(Lv, x, y)), s
            assert _closes(Lv, x, y, *fixed(Lv, x, y)), s


def test_erratum_inverse_kinematics_needs_atan2():
    # At the paper's square, tip (L, L): q1 = 0, beta1 = pi/2, q2 = pi/2, beta2 = pi/2.
    Lv = 1.0
    atan_fixed_signs = {**pa.inverse_kinematics(1), "beta2": pa.inverse_kinematics_fixed(1)["beta2"]}
    assert not _closes(Lv, Lv, Lv, *_ik(atan_fixed_signs)(Lv, Lv, Lv))
    assert _ik(pa.inverse_kinematics(1))(Lv, Lv, Lv)[2] == pytest.approx(-math.pi / 2)
    assert np.allclose(_ik(pa.inverse_kinematics_fixed(1))(Lv, Lv, Lv), [0, math.pi / 2, math.pi / 2, math.pi / 2])


def test_erratum_direct_kinematics_radicand_sign():
    xb_p, _ = pa.direct_kinematics(1)
    xf, yf = (sp.lambdify((L, mdl.rho[0], mdl.rho[4]), e) for e in pa.direct_kinematics_fixed(1))
    for Lv, x, y, q1, _b1, q2, _b2 in CONFIGS:
        printed = complex(xb_p.subs({L: Lv, mdl.rho[0]: q1, mdl.rho[4]: q2}).evalf())
        assert abs(printed.imag) > 1e-6  # square root of a negative number
        assert (xf(Lv, q1, q2), yf(Lv, q1, q2)) == pytest.approx((x, y), abs=1e-12)


# ---------------------------------------------- extraction artefacts (lost brackets)
LOST_BRACKETS = ["m13", "m23", "m24", "m55", "m56"]
LOST_BRACKETS_A = ["a5", "a6", "a8", "a9"]


@pytest.mark.parametrize("name", LOST_BRACKETS)
def test_lost_bracket_mass_entry_layout_reading_agrees(d, name):
    i, j = M_INDEX[name]
    assert agrees(getattr(pa, name), d.M[i, j])
    assert not agrees(getattr(pa, name + "_literal"), d.M[i, j])


@pytest.mark.parametrize("name", LOST_BRACKETS_A)
def test_lost_bracket_coriolis_coefficient_layout_reading_agrees(d, name):
    fix = {"a10": pa.a10_fixed}
    assert agrees(pa.coriolis_matrix(fix), d.C)
    assert not agrees(pa.coriolis_matrix({**fix, name: getattr(pa, name + "_literal")}), d.C)


# ==================================================================== agreements
def test_agrees_positions_rotation_and_angular_velocity(d):
    k = d.kin
    for printed, derived in [(pa.p1, k.p1), (pa.p3, k.p3), (pa.pb, k.pb), (pa.pp, k.pp),
                             (pa.R_p, k.Rp), (pa.omega_p, k.omega_p), (pa.omega_p_eq30(), k.omega_p)]:
        assert agrees(printed, derived)


@pytest.mark.parametrize("name", ["m14", "m22", "m33", "m34", "m66"])
def test_agrees_mass_entry(d, name):
    i, j = M_INDEX[name]
    assert agrees(getattr(pa, name), d.M[i, j])


def test_agrees_coriolis_entries_other_than_c23_c24(d):
    c = pa.coriolis_entries()
    for i in range(6):
        for j in range(6):
            name = f"c{i + 1}{j + 1}"
            if name in ("c23", "c24"):
                continue
            assert agrees(c.get(name, sp.Integer(0)), d.C[i, j]), name


def test_agrees_gravity_potential_constraints_projection(d):
    assert agrees(pa.gravity, d.g)
    assert agrees(pa.potential, d.U)
    assert agrees(pa.gamma, d.gamma)
    assert agrees(pa.J_beta, d.Jb)
    assert agrees(pa.R, d.R)
    assert pa.dalpha == cc.selection_jacobian(RHO_OF_Q, 6)
    assert agrees(sp.Matrix(pa.tip_left), d.kin.pb[:2, :])
    assert agrees(sp.Matrix(pa.tip_right), d.kin.pb_right[:2, :])


def test_agrees_appendix_formula_for_R(d):
    D = d.gamma.jacobian(list(mdl.rho))
    fD, fR = sp.lambdify(SYMS, D), sp.lambdify(SYMS, d.R)
    A = np.array(pa.dalpha, dtype=float)
    for p in POINTS:
        Dn, Rn = np.asarray(fD(*p), float), np.asarray(fR(*p), float)
        assert np.allclose(cc.projection_matrix_appendix(Dn, A), Rn, rtol=1e-9, atol=1e-9)
        assert np.allclose(cc.projection_matrix_psi(Dn, A), Rn, rtol=1e-9, atol=1e-9)


def test_agrees_velocity_relation_25(d):
    pbdot = d.kin.pb[:2, :].jacobian(list(mdl.rho)) * d.R * sp.Matrix([mdl.rhod[0], 0, 0, mdl.rhod[4]])
    lhs = pa.eq25_lhs * pbdot
    rhs = pa.eq25_rhs * sp.Matrix([mdl.rhod[0], mdl.rhod[4]])
    assert agrees(lhs, rhs, _config_points())


def test_agrees_reduced_mass_other_than_mr44(d):
    mr = pa.reduced_mass(d.M, d.Jb)
    for i in range(4):
        for j in range(i, 4):
            if (i, j) != (3, 3):
                assert agrees(mr[f"mr{i + 1}{j + 1}"], d.Mbar[i, j]), (i, j)


def test_agrees_reduced_coriolis_other_than_cr44(d):
    cr = pa.reduced_coriolis(d.C, d.M, d.Jb, d.Jbd)
    for i in range(4):
        for j in range(4):
            if (i, j) != (3, 3):
                assert agrees(cr[f"cr{i + 1}{j + 1}"], d.Cbar[i, j]), (i, j)


def test_agrees_linearization_closed_form(d):
    dG = d.g.jacobian(list(mdl.rho))
    Mb = (d.R.T * d.M * d.R).subs(RHO_E)
    Kst = (d.R.T * dG * d.R).subs(RHO_E)
    fM, fK = sp.lambdify(list(mdl.params), Mb), sp.lambdify(list(mdl.params), Kst)
    rng = np.random.default_rng(3)
    for _ in range(N_POINTS):
        par = rng.uniform(0.5, 2.0, len(mdl.params))
        Mn, Kn = np.asarray(fM(*par), float), np.asarray(fK(*par), float)
        lower = -np.linalg.solve(Mn, Kn)
        Bl = np.linalg.solve(Mn, np.array([[1.0, 0], [0, 0], [0, 0], [0, 1]]))
        A = np.zeros((8, 8)); A[:4, 4:] = np.eye(4); A[4:, :4] = lower
        B = np.zeros((8, 2)); B[4:] = Bl
        # the printed closed form, at parameters Parameters() would reject (lc_i > L is allowed here)
        expect_A, expect_B = paper_closed_form(SimpleNamespace(**dict(zip(PARAM_NAMES, par))))
        assert np.allclose(A, expect_A, rtol=1e-9, atol=1e-12)
        assert np.allclose(B, expect_B, rtol=1e-9, atol=1e-12)


# ====================================================== notes on Sec. 4 (LQR, Table 1)
def test_note_control_law_acts_on_the_deviation():
    A, B = paper_closed_form()
    K = PAPER_K
    # tau = -K (z - z_e) stabilizes; tau = -K z~ with z~ = z_e - z (the plotted errors) does not.
    assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
    assert np.max(np.linalg.eigvals(A + B @ K).real) > 0
    # tau = -K z on the absolute state is not zero at the equilibrium (q2 = pi/2).
    assert abs((K @ np.array([0, 0, 0, math.pi / 2, 0, 0, 0, 0]))[1]) > 0.9


def test_note_printed_gains_reproduced_only_in_part():
    K = lqr(*paper_closed_form(), PAPER_Q, PAPER_G).K
    nz = PAPER_K != 0
    rel = np.abs((K[nz] - PAPER_K[nz]) / PAPER_K[nz])
    names = [f"k{i + 1}{j + 1}" for i, j in zip(*np.nonzero(nz))]
    exact = {n for n, r in zip(names, rel) if r < 1e-4}
    assert exact == {"k11", "k24"}  # both -sqrt(7/18)
    assert PAPER_K[0, 0] == pytest.approx(-math.sqrt(7 / 18), abs=5e-5)
    assert 0.01 < rel.max() < 0.15  # k17, k26 off by 12-13 %


def test_note_table1_Ipy_is_the_equations_Ipz():
    nz = PAPER_K != 0

    def worst(params):
        K = lqr(*paper_closed_form(params), PAPER_Q, PAPER_G).K
        return float(np.max(np.abs((K[nz] - PAPER_K[nz]) / PAPER_K[nz])))

    T = pa.TABLE1
    as_ipz = Parameters(Ipx=T["Ipx"], Ipz=T["Ipy"])
    swapped = dataclasses.replace(as_ipz, Ipx=T["Ipy"], Ipz=T["Ipx"])
    assert worst(as_ipz) < worst(swapped)
    # g is not in Table 1; the gains hardly depend on it (9.78 .. 9.83 m/s^2).
    lo, hi = (lqr(*paper_closed_form(dataclasses.replace(as_ipz, g=gv)), PAPER_Q, PAPER_G).K[nz]
              for gv in (9.78, 9.83))
    assert np.max(np.abs(hi - lo) / np.abs(lo)) < 2e-3
