"""The standard parameters of the SIP+FBM, the regressor and the base parameters.

The reduced dynamics (13) are linear in the standard parameters theta of
:mod:`sipfbm.symbolic.regressor` (masses, first moments, inertias, rotor inertias,
friction): ``[tau1, 0, 0, tau2] = Y(q, qd, qdd) theta``, one row per independent
coordinate (the passive rows phi, theta say that no torque acts there). Not every
column of Y is independent: the *base parameters* ``theta_b = K theta`` are the
combinations the data can determine (:func:`base_parameters`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.params import PARAM_NAMES, Parameters
from sipfbm.identification.errors import IdentificationError

#: Default smoothing rate of the Coulomb terms tanh(rhod / eps), rad/s.
DEFAULT_EPS = 0.05
#: Order in which standard parameters are preferred as the representative of a base parameter.
_PRIORITY = ("zz1", "zz4", "mx2", "zz2", "mx3", "zz3", "mzp", "xxp", "zzp", "m2", "m3", "mp", "Jr1", "Jr2")

#: Which physical fields each standard parameter is made of (for "identifiable alone").
_FIELDS_OF = {"zz1": ("I1", "m1", "lc1"), "zz4": ("I4", "m4", "lc4"), "m2": ("m2",), "mx2": ("m2", "lc2"),
              "zz2": ("I2", "m2", "lc2"), "m3": ("m3",), "mx3": ("m3", "lc3"), "zz3": ("I3", "m3", "lc3"),
              "mp": ("mp",), "mzp": ("mp", "lcp"), "xxp": ("Ipx", "mp", "lcp"), "zzp": ("Ipz",)}


def standard_names() -> tuple[str, ...]:
    """The columns of the full regressor, :data:`sipfbm.symbolic.regressor.STANDARD_NAMES`, read from the
    generated module's header (no SymPy import).

    Returns
    -------
    tuple of str, length 26
    """
    return _STANDARD


def _read_standard() -> tuple[str, ...]:
    import ast

    path = Path(__file__).resolve().parent.parent / "model" / "regressor_generated.py"
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("# Columns of regressor_full: "):
            return tuple(ast.literal_eval(line.split(": ", 1)[1]))
    raise RuntimeError("model/regressor_generated.py has no column list")  # pragma: no cover


_STANDARD = _read_standard()


def standard_parameters(params: Parameters, **extra: float) -> np.ndarray:
    """theta of a rig: the standard parameters from its physical ones, shape (26,), SI.

    Parameters
    ----------
    params : Parameters
    **extra : float
        Rotor inertias and friction by standard name (``Jr1=...``, ``b_q1=...``); default those of
        ``params`` (its fields of the same names: zero in Table 1).

    Returns
    -------
    numpy.ndarray, shape (26,)
    """
    p = {n: getattr(params, n) for n in PARAM_NAMES}
    th = {"zz1": p["I1"] + p["m1"] * p["lc1"] ** 2, "zz4": p["I4"] + p["m4"] * p["lc4"] ** 2,
          "m2": p["m2"], "mx2": p["m2"] * p["lc2"], "zz2": p["I2"] + p["m2"] * p["lc2"] ** 2,
          "m3": p["m3"], "mx3": p["m3"] * p["lc3"], "zz3": p["I3"] + p["m3"] * p["lc3"] ** 2,
          "mp": p["mp"], "mzp": p["mp"] * p["lcp"], "xxp": p["Ipx"] + p["mp"] * p["lcp"] ** 2, "zzp": p["Ipz"]}
    unknown = sorted(set(extra) - set(_STANDARD))
    if unknown:
        raise IdentificationError(f"unknown standard parameter {unknown[0]!r}")
    th.update({n: getattr(params, n) for n in _STANDARD if n not in th and hasattr(params, n)})
    th.update(extra)
    return np.array([float(th.get(n, 0.0)) for n in _STANDARD])


# ------------------------------------------------------------------ the regressor
def regressor(q, qd, qdd, params: Parameters, *, eps: float = DEFAULT_EPS, branch: int = 1) -> np.ndarray:
    """Y of the reduced model: ``Y(q, qd, qdd) theta = [tau1, 0, 0, tau2]``, shape (N, 4, 26).

    Parameters
    ----------
    q, qd, qdd : array_like, shape (N, 4)
        Independent coordinates ``[q1, phi, theta, q2]`` (rad), rates (rad/s), accelerations (rad/s^2).
    params : Parameters
        Supplies the geometry L (m) and g (m/s^2); the inertial values are not used.
    eps : float
        Smoothing rate of the Coulomb columns, rad/s.
    branch : {1, -1}
        Assembly branch of the five-bar.

    Returns
    -------
    numpy.ndarray, shape (N, 4, 26)
        Rows in the order of q, columns in the order of :func:`standard_names`.
    """
    from sipfbm.model import regressor_generated as gen
    from sipfbm.model.kinematics import passive_angles

    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    n = q.shape[0]
    beta1, beta2 = passive_angles(q[:, S.Q1], q[:, S.Q2], params, branch)
    rho = np.empty((n, S.N_RHO))
    rho[:, list(S.RHO_OF_Q)] = q
    rho[:, S.RHO_BETA1], rho[:, S.RHO_BETA2] = beta1, beta2
    p = params.as_array()
    R = np.zeros((n, S.N_RHO, S.N_Q))
    gen.projection(rho, p, R)
    rhod = np.einsum("nij,nj->ni", R, qd)
    rdq = np.zeros((n, S.N_RHO, 1))
    gen.projection_rate_qd(rho, rhod, p, rdq)
    rhodd = np.einsum("nij,nj->ni", R, qdd) + rdq[:, :, 0]
    Yr = np.zeros((n, S.N_RHO, len(_STANDARD)))
    gen.regressor_full(rho, rhod, rhodd, float(eps), p, Yr)
    return np.einsum("nji,njk->nik", R, Yr)


# ------------------------------------------------------------------ base parameters
@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of the standard parameters: ``theta_b = K theta``.

    Attributes
    ----------
    names : tuple of str
        Each base parameter is named after its representative standard parameter.
    columns : tuple of int
        Columns of the full regressor kept (the representatives); ``Y_b = Y[..., columns]``.
    K : numpy.ndarray, shape (r, 26)
        ``theta_b = K theta``; ``K[:, columns]`` is the identity.
    absent : tuple of str
        Standard parameters that do not enter the dynamics at all (zero columns).
    """

    names: tuple[str, ...]
    columns: tuple[int, ...]
    K: np.ndarray
    absent: tuple[str, ...] = ()

    def describe(self) -> list[str]:
        """Each base parameter as a sum, e.g. ``zz1 + Jr1 + 0.016129 m2 + 0.016129 mp``."""
        out = []
        for i, name in enumerate(self.names):
            terms = [name] + [f"{_coef(c)}{_STANDARD[j]}" for j, c in enumerate(self.K[i])
                              if j != self.columns[i] and abs(c) > 1e-12]
            out.append(" + ".join(terms).replace("+ -", "- "))
        return out

    def alone(self) -> tuple[str, ...]:
        """Standard parameters that are base parameters by themselves (nothing grouped with them)."""
        return tuple(n for i, n in enumerate(self.names)
                     if np.count_nonzero(np.abs(self.K[i]) > 1e-12) == 1 and not self._in_other(i))

    def _in_other(self, i: int) -> bool:
        col = self.columns[i]
        return any(abs(self.K[k, col]) > 1e-12 for k in range(len(self.names)) if k != i)

    def physical_alone(self) -> tuple[str, ...]:
        """Fields of :class:`~sipfbm.core.params.Parameters` the data determine alone (L, g are known, not listed).

        A field is determined when a standard parameter that is a base parameter by itself is made of
        it and of fields already determined (e.g. ``Ipz`` from ``zzp``; ``lcp`` would need ``mp``).
        """
        alone = [s for s in self.alone() if s in _FIELDS_OF]
        known: set[str] = set()
        changed = True
        while changed:
            changed = False
            for s in alone:
                left = set(_FIELDS_OF[s]) - known
                if len(left) == 1:
                    known |= left
                    changed = True
        return tuple(f for f in PARAM_NAMES if f in known)


def _coef(c: float) -> str:
    return "" if abs(c - 1) < 1e-12 else ("-" if abs(c + 1) < 1e-12 else f"{c:.6g} ")


def _random_states(params: Parameters, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    from sipfbm.model.kinematics import inverse

    L = params.L
    xb = L + rng.uniform(-0.3, 0.3, n) * L
    yb = L + rng.uniform(-0.3, 0.3, n) * L
    q1, q2 = inverse(xb, yb, params)
    q = np.column_stack([q1, rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n), q2])
    return q, rng.normal(size=(n, 4)) * 2.0, rng.normal(size=(n, 4)) * 10.0


def base_parameters(params: Parameters, *, eps: float = DEFAULT_EPS, include: Sequence[str] | None = None,
                    seed: int = 0, n_states: int = 300) -> BaseParameters:
    """Find the base parameters numerically, from Y stacked over random states (SVD rank, greedy columns).

    Columns are taken in a fixed order of preference (:data:`_PRIORITY`, then friction) and kept
    when they add to the rank of those kept before; a dropped column is written as a combination of
    the kept ones by least squares, which gives ``K``. Numerically rather than symbolically because
    the closed chain adds dependencies no per-body grouping rule knows (a point mass at the tip of
    link 3 is one at the tip of link 2), and a rank test finds them all.

    Parameters
    ----------
    params : Parameters
        Geometry (L, g): the coefficients of ``K`` depend on L.
    eps : float
        Coulomb smoothing rate, rad/s.
    include : sequence of str, optional
        Standard parameters to consider (default all 26); the others are taken as zero.
    seed : int
        Seed of the random states.
    n_states : int
        Number of random states.

    Returns
    -------
    BaseParameters
    """
    rng = np.random.default_rng(seed)
    q, qd, qdd = _random_states(params, n_states, rng)
    Y = regressor(q, qd, qdd, params, eps=eps).reshape(-1, len(_STANDARD))
    use = [i for i, n in enumerate(_STANDARD) if include is None or n in include]
    norms = np.linalg.norm(Y, axis=0)
    absent = tuple(_STANDARD[i] for i in use if norms[i] <= 1e-12 * max(norms.max(), 1.0))
    order = [_STANDARD.index(n) for n in _PRIORITY] + [i for i in range(len(_STANDARD))
                                                        if _STANDARD[i] not in _PRIORITY]
    order = [i for i in order if i in use and _STANDARD[i] not in absent]
    Ys = Y / np.where(norms > 0, norms, 1.0)
    kept: list[int] = []
    for i in order:
        trial = Ys[:, kept + [i]]
        s = np.linalg.svd(trial, compute_uv=False)
        if s[-1] > 1e-8 * s[0]:
            kept.append(i)
    K = np.zeros((len(kept), len(_STANDARD)))
    K[np.arange(len(kept)), kept] = 1.0
    dropped = [i for i in order if i not in kept]
    if dropped:
        coef, *_ = np.linalg.lstsq(Y[:, kept], Y[:, dropped], rcond=None)
        coef[np.abs(coef) < 1e-9 * np.abs(coef).max()] = 0.0
        K[:, dropped] = coef
    return BaseParameters(tuple(_STANDARD[i] for i in kept), tuple(kept), K, absent)
