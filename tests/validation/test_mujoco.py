"""The MuJoCo export (:mod:`sipfbm.export.mjcf`) simulates the same rig as sipfbm.

MuJoCo integrates the cut tree (six hinges) with the loop closed by a soft
``connect`` equality; sipfbm integrates the reduced model (13) with the loop
closed exactly. Checked here:

* the XML: names, masses, inertias, options, no contacts, ``qpos0`` closed at
  the paper's equilibrium; MuJoCo's M(rho), C(rho, rhod) rhod, g(rho) and energy
  equal sipfbm's at random states (Table 1 and other parameters);
* free motion, 2 s from phi = 5 deg: the six angles agree to 1e-5 rad;
* the paper's closed loop (printed gains, 1 ms zero-order hold), 5 s: 1e-5 rad;
* the 1 ms ZOH linearization at the equilibrium against ``zoh(*linearize())``;
* the links' in-plane inertia cannot affect the motion.

Run with ``-s`` to see the measured numbers (recorded in docs/mujoco.md).
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import sipfbm  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.control import PAPER_K, zoh  # noqa: E402
from sipfbm.control import LQRController  # noqa: E402
from sipfbm.export.mjcf import ACTUATOR_NAMES, EQUILIBRIUM_QPOS, JOINT_NAMES, mjcf  # noqa: E402
from sipfbm.core.params import Parameters  # noqa: E402
from sipfbm.sim.simulation import simulate  # noqa: E402

MODEL = sipfbm.SIPFBM()
#: MuJoCo step for the trajectory comparisons (RK4), s.
DT_FINE = 1e-4
#: Required agreement of the six angles, rad.
ANGLE_TOL = 1e-5
#: Control / sampling period, s.
DT_CONTROL = 1e-3
Z_PAPER = np.array([0.0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
Z_FALL = np.array([0.0, math.radians(5), 0.0, math.pi / 2, 0, 0, 0, 0])


class Rig:
    """A compiled export with its joints, actuators and sites looked up by name.

    ``qadr``/``vadr`` are MuJoCo's qpos/qvel addresses of rho = [q1, beta1, phi,
    theta, q2, beta2]; ``zq``/``zv`` those of the independent q = [q1, phi, theta, q2].
    """

    def __init__(self, xml: str, model: sipfbm.SIPFBM = MODEL) -> None:
        self.model = model
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        self.qadr = np.array([self.m.joint(n).qposadr[0] for n in S.RHO_NAMES])
        self.vadr = np.array([self.m.joint(n).dofadr[0] for n in S.RHO_NAMES])
        self.zq = self.qadr[list(S.RHO_OF_Q)]
        self.zv = self.vadr[list(S.RHO_OF_Q)]
        self.act = np.array([self.m.actuator(n).id for n in ACTUATOR_NAMES])
        self.tips = [self.m.site(n).id for n in ("tip2", "tip3")]

    def set_rho(self, rho, rhod) -> None:
        mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[self.qadr] = rho
        self.d.qvel[self.vadr] = rhod
        mujoco.mj_forward(self.m, self.d)

    def set_state(self, z) -> None:
        """Set the state from sipfbm's z (passive angles and rates from the exact closure)."""
        rr = self.model.full_coordinates(z)
        self.set_rho(rr[: S.N_RHO], rr[S.N_RHO :])

    def z(self) -> np.ndarray:
        return np.r_[self.d.qpos[self.zq], self.d.qvel[self.zv]]

    def rho(self) -> np.ndarray:
        return self.d.qpos[self.qadr].copy()

    def closure(self) -> float:
        """Distance between the tips of links 2 and 3 (valid after mj_forward), m."""
        return float(np.linalg.norm(self.d.site_xpos[self.tips[0]] - self.d.site_xpos[self.tips[1]]))

    def energy(self) -> float:
        return float(self.d.energy.sum())

    def mass_matrix(self) -> np.ndarray:
        """Dense M in rho order (via mj_mulM, whose signature is stable across MuJoCo versions)."""
        nv = self.m.nv
        M = np.empty((nv, nv))
        for j in range(nv):
            e = np.zeros(nv)
            e[j] = 1.0
            col = np.zeros(nv)
            mujoco.mj_mulM(self.m, self.d, col, e)
            M[:, j] = col
        return M[np.ix_(self.vadr, self.vadr)]


def wrapped(a) -> np.ndarray:
    """Angle differences wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def random_states(n: int, rng, spread: float = 0.3, rate: float = 2.0) -> np.ndarray:
    z = np.tile(np.asarray(S.PAPER_EQUILIBRIUM), (n, 1))
    z[:, :4] += rng.uniform(-spread, spread, (n, 4))
    z[:, 4:] = rng.uniform(-rate, rate, (n, 4))
    return z


# ----------------------------------------------------------------- the XML
def test_import_does_not_import_mujoco():
    code = "import sys, sipfbm.export.mjcf; assert 'mujoco' not in sys.modules, 'mujoco imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_xml_loads_with_names_masses_options():
    p = Parameters()
    rig = Rig(mjcf(p, timestep=DT_FINE))
    m = rig.m
    assert (m.nq, m.nv, m.nu, m.neq) == (6, 6, 2, 1)
    assert tuple(m.joint(i).name for i in range(m.njnt)) == JOINT_NAMES
    assert all(m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE for i in range(m.njnt))
    assert tuple(m.actuator(i).name for i in range(m.nu)) == ACTUATOR_NAMES
    for name, joint in zip(ACTUATOR_NAMES, ("q1", "q2")):
        a = m.actuator(name)
        assert a.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT and a.trnid[0] == m.joint(joint).id
        assert a.gear[0] == 1.0 and not a.ctrllimited[0]
    masses = {"link1": p.m1, "link2": p.m2, "link3": p.m3, "link4": p.m4, "pendulum": p.mp}
    for body, mass in masses.items():
        assert m.body(body).mass[0] == mass
    np.testing.assert_array_equal(m.body("link1").ipos, [p.lc1, 0, 0])
    np.testing.assert_array_equal(m.body("pendulum").ipos, [0, 0, p.lcp])
    np.testing.assert_allclose(m.body("pendulum").inertia, [p.Ipx, p.Ipx, p.Ipz], rtol=1e-15)
    assert m.body("link4").inertia[2] == p.I4
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -p.g])
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == DT_FINE
    assert not np.any(m.geom_contype) and not np.any(m.geom_conaffinity)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.eq_type[0] == mujoco.mjtEq.mjEQ_CONNECT
    # qpos0 and the keyframe are the paper's equilibrium, with the loop closed.
    np.testing.assert_allclose(m.qpos0[rig.qadr], EQUILIBRIUM_QPOS, atol=0)
    np.testing.assert_allclose(m.key("equilibrium").qpos[rig.qadr], EQUILIBRIUM_QPOS, atol=0)
    mujoco.mj_resetData(m, rig.d)
    mujoco.mj_forward(m, rig.d)
    assert rig.closure() < 1e-15
    np.testing.assert_allclose(rig.d.site_xpos[rig.tips[0]], [p.L, p.L, 0], atol=1e-16)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="planar_inertia"):
        mjcf(planar_inertia=1e-6)
    with pytest.raises(ValueError, match="refsafe"):
        mjcf(timestep=1e-3, solref=(1e-3, 1.0))
    with pytest.raises(ValueError, match="timestep"):
        mjcf(timestep=0.0)
    with pytest.raises(TypeError):
        mjcf({"L": 0.1})


@pytest.mark.parametrize("params", [
    Parameters(),
    Parameters().replace(L=0.2, lc1=0.08, lc2=0.11, lc3=0.05, lc4=0.15, m2=0.3, I2=2e-4, I3=3e-4,
                         lcp=0.3, mp=0.4, Ipx=0.006, Ipz=1e-4, g=9.80665),
], ids=["table1", "other"])
def test_mujoco_equations_equal_the_model(params, rng):
    """M(rho), C(rho, rhod) rhod, g(rho), the energy and the pendulum pose agree to round-off.

    (MuJoCo's bias force is C rhod + g; its energy uses U = mp g z_p like sipfbm.)
    """
    model = sipfbm.SIPFBM(params)
    rig = Rig(mjcf(params), model)
    worst = dict(M=0.0, C=0.0, g=0.0, E=0.0, R=0.0)
    for z in random_states(8, rng):
        f = model.full_matrices(z)
        rr = model.full_coordinates(z)
        rho, rhod = rr[:6], rr[6:]
        rig.set_rho(rho, np.zeros(6))
        worst["M"] = max(worst["M"], np.abs(rig.mass_matrix() - f.M).max() / np.abs(f.M).max())
        worst["g"] = max(worst["g"], np.abs(rig.d.qfrc_bias[rig.vadr] - f.g).max() / np.abs(f.g).max())
        psi1 = rho[S.RHO_Q1] + rho[S.RHO_BETA1]
        c, s = math.cos(psi1), math.sin(psi1)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        a, b = rho[S.RHO_PHI], rho[S.RHO_THETA]
        Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
        R_pend = rig.d.xmat[rig.m.body("pendulum").id].reshape(3, 3)
        worst["R"] = max(worst["R"], np.abs(R_pend - Rz @ Rx @ Ry).max())
        rig.set_rho(rho, rhod)
        Crhod = rig.d.qfrc_bias[rig.vadr] - f.g
        worst["C"] = max(worst["C"], np.abs(Crhod - f.C @ rhod).max() / max(np.abs(f.C @ rhod).max(), 1e-12))
        worst["E"] = max(worst["E"], abs(rig.energy() - model.energy(z)) / abs(model.energy(z)))
    print(f"\n[mujoco equations] max relative differences: {worst}")
    assert max(worst.values()) < 1e-12


# ------------------------------------------------------------ free motion
def _free_fall_mujoco(xml: str, t_final: float, sample: float = DT_CONTROL):
    rig = Rig(xml)
    rig.set_state(Z_FALL)
    every = int(round(sample / rig.m.opt.timestep))
    n = int(round(t_final / sample))
    rho = np.empty((n + 1, 6))
    closure = np.empty(n + 1)
    energy = np.empty(n + 1)
    for i in range(n + 1):
        if i:
            mujoco.mj_step(rig.m, rig.d, every)
            mujoco.mj_forward(rig.m, rig.d)  # kinematics and energy of the current state
        rho[i], closure[i], energy[i] = rig.rho(), rig.closure(), rig.energy()
    return rho, closure, energy


@pytest.fixture(scope="module")
def free_fall_reference():
    """sipfbm: DOP853 on forward_dynamics, rtol 1e-11, sampled every 1 ms for 2 s."""
    from scipy.integrate import solve_ivp

    t = np.arange(2001) * DT_CONTROL
    sol = solve_ivp(lambda _t, z: MODEL.forward_dynamics(z, np.zeros(2)), (0.0, 2.0), Z_FALL,
                    method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t)
    assert sol.success
    return t, MODEL.full_coordinates(sol.y.T)[:, :6], MODEL.energy(sol.y.T)


def test_free_motion_agrees(free_fall_reference):
    """2 s of free motion from phi = 5 deg (the pendulum falls and swings around): 1e-5 rad."""
    t, rho_ref, energy_ref = free_fall_reference
    rho, closure, energy = _free_fall_mujoco(mjcf(timestep=DT_FINE), 2.0)
    err = np.abs(wrapped(rho - rho_ref)).max(axis=0)
    drift = np.abs(energy - energy[0]).max()
    print(f"\n[free motion 2 s, MuJoCo RK4 dt={DT_FINE:g}] max |angle difference| (rad) per "
          + ", ".join(f"{n}={e:.2e}" for n, e in zip(S.RHO_NAMES, err))
          + f"\n  max {err.max():.2e} rad; pendulum reached phi = {np.degrees(rho_ref[:, 2].max()):.0f} deg, "
          f"|theta| = {np.degrees(np.abs(rho_ref[:, 3]).max()):.0f} deg"
          f"\n  MuJoCo closure error max {closure.max():.2e} m; MuJoCo energy drift max {drift:.2e} J "
          f"of E = {energy[0]:.6f} J (sipfbm's solve_ivp: {np.abs(energy_ref - energy_ref[0]).max():.1e} J); "
          f"MuJoCo E(0) - sipfbm E(0) = {energy[0] - energy_ref[0]:.1e} J")
    assert err.max() < ANGLE_TOL
    assert closure.max() < 1e-8
    assert drift < 1e-7
    assert abs(energy[0] - energy_ref[0]) < 1e-14


def test_in_plane_inertia_cannot_affect_the_motion(free_fall_reference):
    """Changing the links' x/y inertias tenfold (and ~1700-fold for link 2) changes nothing.

    The links rotate only about z, so their x and y inertias multiply a zero angular
    velocity: the runs agree to round-off (measured: bit for bit).
    """
    lo = max(Parameters().I1, Parameters().I2, Parameters().I3, Parameters().I4) / 2
    choices = (("default I_i/2", None), ("max(I)/2", lo), ("10 max(I)/2", 10 * lo))
    for _, value in choices[1:]:  # the option really changes the compiled inertias
        m = mujoco.MjModel.from_xml_string(mjcf(planar_inertia=value))
        assert all(m.body(b).inertia[0] == value for b in ("link1", "link2", "link3", "link4"))
    runs = {name: _free_fall_mujoco(mjcf(timestep=DT_FINE, planar_inertia=value), 1.0)[0]
            for name, value in choices}
    base = runs["default I_i/2"]
    diffs = {name: float(np.abs(r - base).max()) for name, r in runs.items()}
    print(f"\n[in-plane inertia] max |angle difference| vs the default over 1 s of free motion: {diffs}")
    assert max(diffs.values()) < 1e-13


# -------------------------------------------------------------- closed loop
def test_paper_closed_loop_agrees():
    """The printed gains, tau = -K (z - z_eq) held for 1 ms, 5 s from (5, -5) deg: 1e-5 rad."""
    rig = Rig(mjcf(timestep=DT_FINE))
    rig.set_state(Z_PAPER)
    K = np.asarray(PAPER_K)
    z_eq = np.asarray(S.PAPER_EQUILIBRIUM)
    every = int(round(DT_CONTROL / DT_FINE))
    n = int(round(5.0 / DT_CONTROL))
    rho = np.empty((n + 1, 6))
    tau = np.empty((n, 2))
    closure = np.empty(n + 1)
    for i in range(n + 1):
        rho[i], closure[i] = rig.rho(), rig.closure()
        if i == n:
            break
        tau[i] = -K @ (rig.z() - z_eq)  # from MuJoCo's own state
        rig.d.ctrl[rig.act] = tau[i]
        mujoco.mj_step(rig.m, rig.d, every)
        mujoco.mj_kinematics(rig.m, rig.d)  # site positions of the current state
    traj = simulate(MODEL, LQRController(PAPER_K), Z_PAPER, 5.0, DT_CONTROL)
    assert traj.status == "completed"
    rho_ref = MODEL.full_coordinates(traj.z)[:, :6]
    err = np.abs(wrapped(rho - rho_ref)).max(axis=0)
    dtau = np.abs(tau - traj.tau[:-1]).max()
    print(f"\n[paper closed loop 5 s, MuJoCo RK4 dt={DT_FINE:g}, 1 ms ZOH] max |angle difference| (rad) per "
          + ", ".join(f"{nm}={e:.2e}" for nm, e in zip(S.RHO_NAMES, err))
          + f"\n  max {err.max():.2e} rad; max |tau difference| {dtau:.1e} N m; "
          f"closure error max {closure.max():.2e} m; final tilt {np.degrees(np.abs(rho[-1, 2:4]).max()):.1e} deg")
    assert err.max() < ANGLE_TOL
    assert closure.max() < 1e-8


# ---------------------------------------------------------- linearization
def _reduced_transition_fd(dt: float, eps: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of MuJoCo's 1 ms step map (RK4 at ``dt``, ctrl held) in the reduced state.

    Each perturbed state z_eq +- eps e_j is put on the constraint manifold exactly
    (passive angles and rates from sipfbm's closure), so the columns are tangent.
    eps = 1e-4: the loop's spring amplifies round-off of the closure (~1e-17 m) to
    ~1e-13 in the outputs, so smaller eps is noisier; the eps^2 truncation is ~1e-8.
    """
    rig = Rig(mjcf(timestep=dt))
    n = int(round(DT_CONTROL / dt))
    z_eq = np.asarray(S.PAPER_EQUILIBRIUM)

    def step(z, u):
        rig.set_state(z)
        rig.d.ctrl[rig.act] = u
        mujoco.mj_step(rig.m, rig.d, n)
        return rig.z()

    Ad = np.empty((8, 8))
    Bd = np.empty((8, 2))
    for j in range(8):
        e = np.zeros(8)
        e[j] = eps
        Ad[:, j] = (step(z_eq + e, np.zeros(2)) - step(z_eq - e, np.zeros(2))) / (2 * eps)
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        Bd[:, j] = (step(z_eq, e) - step(z_eq, -e)) / (2 * eps)
    return Ad, Bd


def _transition_fd_composed(h: float) -> tuple[np.ndarray, np.ndarray]:
    """mujoco.mjd_transitionFD of one semi-implicit Euler step of h, composed over 1 ms, mapped to z.

    (mjd_transitionFD refuses RK4.) MuJoCo's tangent state is [drho, drhod] (12);
    a reduced perturbation dz maps to it by T = diag(R, R) (rhod = R qd; Rdot = 0
    at rest), and the independent rows are selected by Sel. Restricting the rows
    and columns alone would be wrong: perturbing q1 without beta1, beta2 opens the loop.
    """
    xml = mjcf(timestep=h).replace('integrator="RK4"', 'integrator="Euler"')
    rig = Rig(xml)
    mujoco.mj_resetDataKeyframe(rig.m, rig.d, rig.m.key("equilibrium").id)
    mujoco.mj_forward(rig.m, rig.d)
    nv = rig.m.nv
    A1 = np.zeros((2 * nv, 2 * nv))
    B1 = np.zeros((2 * nv, rig.m.nu))
    mujoco.mjd_transitionFD(rig.m, rig.d, 1e-6, True, A1, B1, None, None)
    n = int(round(DT_CONTROL / h))
    An = np.linalg.matrix_power(A1, n)
    Bn = np.zeros_like(B1)
    P = np.eye(2 * nv)
    for _ in range(n):  # equilibrium: every step has the same Jacobians
        Bn += P @ B1
        P = P @ A1
    R = MODEL.full_matrices(S.PAPER_EQUILIBRIUM).R  # rows in rho order
    T = np.zeros((2 * nv, 8))
    T[np.ix_(rig.vadr, range(4))] = R
    T[np.ix_(nv + rig.vadr, range(4, 8))] = R
    Sel = np.zeros((8, 2 * nv))
    Sel[range(4), rig.zv] = 1.0
    Sel[range(4, 8), nv + rig.zv] = 1.0
    return Sel @ An @ T, (Sel @ Bn)[:, rig.act]


def _relative_on_significant(Am, Bm, Ad, Bd, floor=1e-6):
    """Max relative difference on the entries of Ad - I and Bd larger than ``floor``."""
    E = np.eye(8)
    sa, sb = np.abs(Ad - E) > floor, np.abs(Bd) > floor
    ra = (np.abs(Am - Ad)[sa] / np.abs(Ad - E)[sa]).max()
    rb = (np.abs(Bm - Bd)[sb] / np.abs(Bd)[sb]).max()
    rest = max(np.abs(Am - Ad)[~sa].max(), np.abs(Bm - Bd)[~sb].max())
    return ra, rb, rest


def test_discrete_linearization_agrees():
    """MuJoCo's 1 ms step map at the equilibrium vs zoh(*model.linearize(), 1e-3).

    Primary: central differences of MuJoCo's own RK4 over the 1 ms ZOH interval in
    tangent directions. Bound 1e-4 relative on the significant entries: MuJoCo's
    equality lets a fraction 1 - d = 1e-4 of the unconstrained acceleration leak
    through the constraint (instantaneous q accelerations differ by ~3e-5 relative),
    RK4's truncation over 1 ms is ~(6.5/s * 1 ms)^5 / 120 ~ 1e-13 and the differences'
    error ~1e-8. Secondary: mjd_transitionFD (semi-implicit Euler at h = 10 us,
    composed 100 times); its first-order error is ~h/dt = 1e-2, bound 1.5e-2.
    """
    Ad, Bd = zoh(*MODEL.linearize(), DT_CONTROL)
    results = {}
    for dt in (DT_CONTROL, DT_FINE):
        results[f"RK4 own FD, dt={dt:g} x{int(round(DT_CONTROL / dt))}"] = _relative_on_significant(
            *_reduced_transition_fd(dt), Ad, Bd)
    h = 1e-5
    results[f"mjd_transitionFD Euler h={h:g} x{int(round(DT_CONTROL / h))}"] = _relative_on_significant(
        *_transition_fd_composed(h), Ad, Bd)
    print("\n[1 ms ZOH linearization vs sipfbm] max relative difference on |entry| > 1e-6 of Ad - I, Bd;"
          " max absolute difference elsewhere:")
    for name, (ra, rb, rest) in results.items():
        print(f"  {name}: Ad {ra:.2e}, Bd {rb:.2e}, elsewhere {rest:.1e}")
    for name, (ra, rb, rest) in results.items():
        if name.startswith("RK4"):
            assert max(ra, rb) < 1e-4, name
            assert rest < 1e-8, name
        else:
            assert max(ra, rb) < 1.5e-2, name
