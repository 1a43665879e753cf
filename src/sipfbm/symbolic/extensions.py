"""The model extensions in SymPy: joint friction and rotor inertia, at the full coordinates rho.

Both are written at rho and reach the reduced dynamics like every other term, through
``R^T`` (Sec. 3.2 of the paper: ``Mbar = R^T M R``, ``taubar = R^T tau_rho``):

* **friction** from a Rayleigh dissipation function, one term per coordinate of rho,
  ``D = sum_j (b_j rhod_j^2 / 2 + Fc_j v_s log cosh(rhod_j / v_s))``; the generalized
  force is ``f_j = -dD/d rhod_j = -b_j rhod_j - Fc_j tanh(rhod_j / v_s)`` (the Coulomb term
  smoothed, its rate ``v_s``), and the power it takes is ``rhod . f <= 0``;
* **rotor inertia**: a rotor turning with q1 (resp. q2) about the fixed vertical axis adds
  ``Jr1 dq1^2 / 2`` (``Jr2 dq2^2 / 2``) to the kinetic energy, hence ``d^2 T_r / d rhod^2``
  (constant) to M; it adds nothing to C (M's added part does not depend on rho) or g.

The actuator lag is a first-order filter on the torque: it is not a term of the mechanics
and is integrated by the simulator (:mod:`sipfbm.engine.simloop`).

The symbols of the extensions are those of :data:`sipfbm.core.params.EXTENSION_NAMES` then ``v_s``,
the order of :meth:`sipfbm.Parameters.extensions`.
"""

from __future__ import annotations

import sympy as sp

from sipfbm.core.params import COULOMB_NAMES, EXTENSION_NAMES, VISCOUS_NAMES
from sipfbm.symbolic import model as mdl

#: The extension symbols, in the order of ``Parameters.extensions()`` (all >= 0; v_s > 0).
ext = sp.Matrix(sp.symbols(" ".join(EXTENSION_NAMES + ("v_s",)), nonnegative=True))
X = dict(zip(EXTENSION_NAMES + ("v_s",), ext))
v_s = sp.Symbol("v_s", positive=True)
X["v_s"] = v_s
ext[len(EXTENSION_NAMES)] = v_s


def dissipation_function() -> sp.Expr:
    """Rayleigh's D(rhod) of the joint friction, W (its rhod-gradient is minus the friction force)."""
    return sum((X[b] * rd ** 2 / 2 + X[fc] * v_s * sp.log(sp.cosh(rd / v_s))
                for b, fc, rd in zip(VISCOUS_NAMES, COULOMB_NAMES, mdl.rhod)), sp.Integer(0))


def friction_force() -> sp.Matrix:
    """The generalized friction force at rho, ``-dD/d rhod``, shape (6, 1), N m."""
    D = dissipation_function()
    return sp.Matrix([-sp.diff(D, rd) for rd in mdl.rhod]).applyfunc(sp.simplify)


def rotor_kinetic_energy() -> sp.Expr:
    """``Jr1 dq1^2 / 2 + Jr2 dq2^2 / 2``, J: the rotors turn with the actuated links (the base is fixed)."""
    return X["Jr1"] * mdl.dq1 ** 2 / 2 + X["Jr2"] * mdl.dq2 ** 2 / 2


def rotor_mass_matrix() -> sp.Matrix:
    """The rotors' part of M at rho, ``d^2 T_r / d rhod^2``, shape (6, 6), kg m^2."""
    return sp.hessian(rotor_kinetic_energy(), list(mdl.rhod))


def extension_terms() -> tuple[sp.Matrix, sp.Matrix]:
    """What the extended forward dynamics adds: the friction force (6,) and M's diagonal additions (6,)."""
    Mr = rotor_mass_matrix()
    off = [Mr[i, j] for i in range(6) for j in range(6) if i != j]
    assert all(e == 0 for e in off), "rotor inertia is diagonal at rho"
    return friction_force(), sp.Matrix([Mr[i, i] for i in range(6)])
