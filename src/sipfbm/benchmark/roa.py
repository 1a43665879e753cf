"""Region of attraction: success maps on 2-D slices of the state, and an inner estimate from a Lyapunov function.

Each slice varies two coordinates of the initial state about the paper's
equilibrium (the others at it): (phi, theta), (phi, dphi), (theta, dtheta),
and the base offset (xb, yb) (the actuated angles from inverse kinematics,
at rest). A start succeeds when the closed loop (sampled at ``dt``, ideal
sensors) runs to the end without falling past the fall limit or a workspace
or singularity stop and ends with its tilt within the end band.

The inner estimate is the largest sublevel set ``{z : V(z) < rho}`` of
``V(z) = (z - z_eq)^T P (z - z_eq)`` that sampling found to converge
everywhere and that stays within the tilt bound: ``rho`` is the smallest
``V`` of a failed start among random starts in a box of the full state and
the slices' grid points, or the smallest ``V`` on ``|phi| = fall limit`` or
``|theta| = fall limit`` if that is smaller. ``P`` solves
``Acl^T P + P Acl = -(Q + K^T G K)`` for the closed loop ``Acl = A - B K``
of the linear model and the paper's Q, G: for the continuous LQR it is the
Riccati solution, whose ``V`` is the LQR's cost-to-go. It is an estimate,
not a certificate (no sum-of-squares program: Drake is not a dependency).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.stops import FALL_LIMIT

#: The slices: names, units, the state coordinates (or "base"), and the half-ranges (display units).
SLICES = {
    "phi-theta": (("phi", "theta"), ("deg", "deg"), (S.PHI, S.THETA), (30.0, 30.0)),
    "phi-dphi": (("phi", "dphi"), ("deg", "rad/s"), (S.PHI, S.DPHI), (30.0, 4.0)),
    "theta-dtheta": (("theta", "dtheta"), ("deg", "rad/s"), (S.THETA, S.DTHETA), (30.0, 4.0)),
    "base": (("xb", "yb"), ("mm", "mm"), None, (120.0, 120.0)),
}
#: Half-widths of the box of random full-state starts: q1, phi, theta, q2 (rad), their rates (rad/s).
BOX = np.array([0.3, math.radians(30.0), math.radians(30.0), 0.3, 2.0, 4.0, 4.0, 2.0])


@dataclass(frozen=True)
class SliceResult:
    """A slice's grid, success map and Lyapunov function.

    Attributes
    ----------
    name : str
    names, units : tuple of 2 str
        Axis names and display units.
    x, y : numpy.ndarray
        Grid axes, display units.
    success : numpy.ndarray of bool, shape (len(x), len(y))
    V : numpy.ndarray, shape (len(x), len(y))
        The Lyapunov function at each start (inf where the start cannot be assembled).
    level : float
        rho of the inner estimate.
    """

    name: str
    names: tuple[str, str]
    units: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    success: np.ndarray
    V: np.ndarray
    level: float

    def areas(self) -> dict:
        """Fractions of the slice's grid: balanced, inside the level set, and inside but failed (should be 0)."""
        inside = self.V < self.level
        return {"balanced": float(self.success.mean()), "level_set": float(inside.mean()),
                "inside_failed": int((inside & ~self.success).sum())}


def lyapunov_P(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """P of ``Acl^T P + P Acl = -(Q + K^T G K)``, ``Acl = A - B K``, with the paper's Q, G; shape (8, 8).

    Parameters
    ----------
    A, B : numpy.ndarray
        The linear model, (8, 8) and (8, 2).
    K : numpy.ndarray, shape (2, 8)
        The gain of ``tau = -K (z - z_eq)``.

    Raises
    ------
    SettingsError
        The closed loop is not asymptotically stable (no positive definite P).
    """
    import scipy.linalg

    from sipfbm.control.lqr import PAPER_G, PAPER_Q
    from sipfbm.core.errors import SettingsError

    Acl = A - B @ K
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        raise SettingsError("the linearized closed loop is not stable: no Lyapunov function of this form",
                            ("controller",))
    P = scipy.linalg.solve_continuous_lyapunov(Acl.T, -(PAPER_Q + K.T @ PAPER_G @ K))
    return 0.5 * (P + P.T)


def slice_states(name: str, a: np.ndarray, b: np.ndarray, params) -> np.ndarray:
    """The starts at the points ``(a, b)`` (display units) of a slice, shape (len(a), 8); NaN rows where the
    base offset cannot be reached.

    Parameters
    ----------
    name : str
        A key of :data:`SLICES`.
    a, b : numpy.ndarray
        The two coordinates of each point (deg, rad/s or mm, as the slice's units).
    params : Parameters
    """
    from sipfbm.model import kinematics
    from sipfbm.core.errors import KinematicsError

    _, units, idx, _ = SLICES[name]
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    z0 = np.tile(S.PAPER_EQUILIBRIUM, (a.size, 1))
    if idx is not None:
        for i, v, u in zip(idx, (a, b), units):
            z0[:, i] += np.radians(v) if u == "deg" else v
        return z0
    xb0, yb0 = kinematics.direct(S.PAPER_EQUILIBRIUM[S.Q1], S.PAPER_EQUILIBRIUM[S.Q2], params)
    for r, (dx, dy) in enumerate(zip(a, b)):
        try:
            z0[r, S.Q1], z0[r, S.Q2] = kinematics.inverse(xb0 + dx / 1e3, yb0 + dy / 1e3, params, "++")
        except KinematicsError:
            z0[r] = np.nan
    return z0


def slice_starts(name: str, n: int, params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid of a slice and its starts.

    Parameters
    ----------
    name : str
        A key of :data:`SLICES`.
    n : int
        Points per axis.
    params : Parameters

    Returns
    -------
    x, y : numpy.ndarray, shape (n,)
        Axes, display units.
    z0 : numpy.ndarray, shape (n * n, 8)
        Starts (x major); rows of NaN where the base offset cannot be reached.
    """
    half = SLICES[name][3]
    x = np.linspace(-half[0], half[0], n)
    y = np.linspace(-half[1], half[1], n)
    X, Y = np.meshgrid(x, y, indexing="ij")
    return x, y, slice_states(name, X, Y, params)


def box_starts(samples: int, seed: int) -> np.ndarray:
    """``samples`` starts uniform in the box :data:`BOX` about the equilibrium, shape (samples, 8).

    Parameters
    ----------
    samples : int
    seed : int
    """
    rng = np.random.default_rng([seed, 0x524F41])
    return S.PAPER_EQUILIBRIUM + rng.uniform(-1.0, 1.0, (samples, 8)) * BOX


def quadratic(P: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``(z - z_eq)^T P (z - z_eq)`` of each row of ``z`` (inf for rows of NaN).

    Parameters
    ----------
    P : numpy.ndarray, shape (8, 8)
    z : numpy.ndarray, shape (N, 8)
    """
    d = z - S.PAPER_EQUILIBRIUM
    V = np.einsum("ni,ij,nj->n", d, P, d)
    return np.where(np.isfinite(V), V, np.inf)


def level_of(V: np.ndarray, ok: np.ndarray, P: np.ndarray | None = None, fall_limit: float = math.inf) -> float:
    """The largest ``rho`` with every sampled ``V < rho`` balanced and (given ``P``) the level set inside the
    tilt bound: ``min(smallest V of a failure, fall_limit^2 / (P^-1)_ii for i = phi, theta)``.

    The second term is the largest level set within ``|phi|, |theta| < fall_limit`` (the smallest V on
    those planes); without it a coarse sampling lets the level set reach past the fall limit.

    Parameters
    ----------
    V : numpy.ndarray
        The Lyapunov function at each sampled start.
    ok : numpy.ndarray of bool
        Which of them balanced.
    P : numpy.ndarray, shape (8, 8), optional
    fall_limit : float
        rad.
    """
    failed = V[~ok]
    rho = float(failed.min()) if failed.size else math.inf
    if P is not None and math.isfinite(fall_limit):
        Pinv = np.linalg.inv(P)
        rho = min(rho, *(fall_limit ** 2 / Pinv[i, i] for i in (S.PHI, S.THETA)))
    return rho


def ellipsoid_volume(P: np.ndarray, rho: float) -> float:
    """Volume of ``{d : d^T P d < rho}`` in R^8: ``pi^4 / 24 rho^4 / sqrt(det P)`` (units of the state^8).

    Parameters
    ----------
    P : numpy.ndarray, shape (8, 8)
        Positive definite.
    rho : float
        The level.
    """
    return math.pi ** 4 / 24.0 * rho ** 4 / math.sqrt(np.linalg.det(P))


def fall_limit_default() -> float:
    """The fall limit of the ROA runs, rad (the simulator's default, 30 deg)."""
    return FALL_LIMIT


@dataclass(frozen=True)
class RoaResult:
    """Success maps, the level set and the volumes of a region-of-attraction estimate.

    Attributes
    ----------
    controller : str
    P : numpy.ndarray, shape (8, 8) or None
        The Lyapunov matrix (None for a controller that is not a linear state feedback).
    level : float
        rho (inf: no sampled start failed; nan: no P).
    slices : dict of str -> SliceResult
    box_success : float
        Fraction of the random full-state starts that balanced.
    box_level_set : float
        Fraction of them inside the level set.
    box_inside_failed : int
        Random starts inside the level set that failed (0 by construction: rho is the smallest failure).
    ellipsoid_box_fraction : float
        Volume of the level set over the box's volume (exact formula; equals ``box_level_set`` up to
        sampling error while the ellipsoid fits in the box).
    """

    controller: str
    P: np.ndarray | None
    level: float
    slices: dict
    box_success: float
    box_level_set: float
    box_inside_failed: int
    ellipsoid_box_fraction: float

    def to_dict(self) -> dict:
        """JSON-ready summary (no maps)."""
        return {"controller": self.controller, "level": self.level, "box_half_widths": BOX.tolist(),
                "box_success_fraction": self.box_success, "box_level_set_fraction": self.box_level_set,
                "box_inside_failed": self.box_inside_failed,
                "ellipsoid_box_fraction": self.ellipsoid_box_fraction,
                "slices": {k: s.areas() for k, s in self.slices.items()}}


def estimate(spec: str = "lqr", params=None, *, grid: int = 41, samples: int = 4000, t_final: float = 5.0,
             dt: float = 1e-3, seed: int = 0, band: float = math.radians(2.0), executor=None) -> RoaResult:
    """Success maps on every slice of :data:`SLICES`, random full-state starts, and the Lyapunov level set.

    Parameters
    ----------
    spec : str
        Controller (built-in name or ``module:factory``).
    params : Parameters, optional
        The rig (plant and design); Table 1 by default.
    grid : int
        Points per axis of each slice, in [3, 401].
    samples : int
        Random starts in :data:`BOX`, in [0, 10**6].
    t_final, dt : float
        Run length and sample period, s.
    seed : int
        Seed of the random starts.
    band : float
        End band of the tilt, rad.
    executor : LocalExecutor or DaskExecutor, optional
        Default: local threads.

    Returns
    -------
    RoaResult
    """
    from dataclasses import asdict

    from sipfbm.core.checks import setting
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.core.errors import SettingsError
    from sipfbm.core.params import Parameters
    from sipfbm.scenario.controllers import build, is_linear
    from sipfbm.benchmark.engine import LocalExecutor
    from sipfbm.benchmark.runs import run_starts

    if not (isinstance(grid, int) and 3 <= grid <= 401):
        raise SettingsError(f"grid must be an integer in [3, 401], got {grid!r}", ("grid",))
    if not (isinstance(samples, int) and 1 <= samples <= 10**6):
        raise SettingsError(f"samples must be an integer in [1, 1e6], got {samples!r}", ("samples",))
    dt = setting(dt, "dt", unit="s", positive=True, maximum=0.1)
    t_final = setting(t_final, "t_final", unit="s", minimum=dt, maximum=3600.0)
    seed = setting(seed, "seed", integer=True, minimum=0, maximum=2**63 - 1)
    params = params or Parameters()
    controller = build(spec, params, dt)
    P = lyapunov_P(*SIPFBM(params).linearize(), controller.K) if is_linear(controller) else None
    starts = {name: slice_starts(name, grid, params) for name in SLICES}
    box = box_starts(samples, seed)
    blocks = [s[2] for s in starts.values()] + [box]
    allz = np.vstack(blocks)
    ok = _run_all(run_starts, spec, asdict(params), allz, dt, int(round(t_final / dt)), band,
                  executor or LocalExecutor())
    V = quadratic(P, allz) if P is not None else np.full(len(allz), np.nan)
    rho = level_of(V, ok, P, fall_limit_default()) if P is not None else math.nan
    slices, at = {}, 0
    for name, (x, y, z0) in starts.items():
        m = len(z0)
        names, units, _, _ = SLICES[name]
        slices[name] = SliceResult(name, names, units, x, y, ok[at:at + m].reshape(grid, grid),
                                   V[at:at + m].reshape(grid, grid), rho)
        at += m
    okb, Vb = ok[at:], V[at:]
    inside = Vb < rho
    frac = ellipsoid_volume(P, rho) / float(np.prod(2 * BOX)) if P is not None and math.isfinite(rho) else math.nan
    return RoaResult(spec, P, rho, slices, float(okb.mean()) if samples else math.nan,
                     float(inside.mean()) if samples else math.nan, int((inside & ~okb).sum()), frac)


def _run_all(fn, spec, params_data, z0, dt, n, band, executor, chunk: int = 256) -> np.ndarray:
    tasks = [(spec, params_data, z0[lo:lo + chunk], dt, n, fall_limit_default(), band)
             for lo in range(0, len(z0), chunk)]
    out = np.zeros(len(z0), dtype=bool)
    with executor:
        for task, ok in executor.run(fn, tasks):
            lo = next(i for i, t in enumerate(tasks) if t is task) * chunk
            out[lo:lo + len(ok)] = ok
    return out
