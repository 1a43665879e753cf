"""MuJoCo MJCF export of the SIP+FBM (the same rig as :mod:`sipfbm.symbolic.model`).

This module only writes text: importing it does not import ``mujoco``.

Mapping
-------
MuJoCo needs a kinematic tree, so the five-bar is cut at the pendulum base,
exactly where the derivation cuts it (Sec. 3.2), and closed again by an
equality constraint::

    world
    |-- link1   hinge "q1"    about z at (0, 0, 0)            (absolute angle q1)
    |   `-- link2   hinge "beta1" about z at the tip of link 1 (relative angle beta1)
    |       |-- site "tip2" at L along link 2
    |       `-- pendulum  hinges "phi" (axis x of link 2, i.e. along link 2), then
    |                     "theta" (axis y after phi), both at the tip of link 2
    `-- link4   hinge "q2"    about z at (2 L, 0, 0)          (absolute angle q2)
        `-- link3   hinge "beta2" about z at the tip of link 4 (relative angle beta2)
            `-- site "tip3" at L along link 3

    equality: connect site1="tip2" site2="tip3"     (gamma(rho) = 0)
    actuators: motor "tau1" on q1, motor "tau2" on q2 (gear 1, no ctrl limits); with an
               actuator lag T_act, general actuators with dyntype="filter", dynprm=T_act

* Each link's frame has its x axis along the link and z vertical; its
  ``<inertial>`` has ``pos = (lc_i, 0, 0)``, ``mass = m_i`` and
  ``diaginertia = (Ixy, Ixy, I_i)``.
* The pendulum is one body carrying both hinges of the universal joint. MuJoCo
  composes the joints of a body in the order they are listed, each about its
  axis in the frame already rotated by the previous ones, so the pendulum frame
  is ``Rz(q1 + beta1) Rx(phi) Ry(theta)``, as in the derivation. No
  intermediate (massless) body is needed, hence no fictitious mass. Its
  ``<inertial>`` has ``pos = (0, 0, lcp)``, ``mass = mp``,
  ``diaginertia = (Ipx, Ipx, Ipz)``.
* Joint angles equal the model's coordinates exactly: the bodies are written in
  the paper's equilibrium pose (q1 = 0, beta1 = pi/2, q2 = pi/2, beta2 = pi/2,
  the links forming a square with the tip at (L, L)) and each hinge's ``ref``
  is its angle in that pose, so ``qpos0`` is the closed loop at the
  equilibrium (``mj_resetData`` starts there); a keyframe ``"equilibrium"``
  holds the same pose. In the tree order above, ``qpos = qvel`` indices are
  ``[q1, beta1, phi, theta, q2, beta2]``, the paper's rho (look joints up by
  name anyway).
* For viewing (``visual=True``, the default) the export also has a floor, a
  light, two fixed cameras (``rig``, looking at the rig from the front, and
  ``top``, looking down), coloured links (actuated links 1 and 4 blue, passive
  links 2 and 3 teal, the pendulum red with a dark tip), spheres at the elbows
  and the universal joint, the motor housings, and a site ``pendulum_tip`` at
  ``2 lcp`` along the pendulum. None of it has mass, collides or constrains
  anything: the physics is that of ``visual=False``
  (``tests/viz/test_render.py`` checks both give the same masses, inertias and motion).
* No contacts: the visual geoms have ``contype = conaffinity = 0`` and the
  contact flag is disabled; the inertias come from ``<inertial>`` only
  (``inertiafromgeom="false"``). Gravity ``(0, 0, -g)``, integrator RK4,
  energy computation enabled (``data.energy``).

In-plane inertia
----------------
The links only rotate about z, so their inertias about their own x and y axes
never enter the dynamics (the angular velocity of a link is ``omega_z e_z`` and
``diaginertia`` is diagonal in a frame whose z axis is vertical). MuJoCo still
requires them to be positive and to satisfy the triangle inequality
``Ixx + Iyy >= Izz`` (it refuses to compile otherwise). By default each link
gets ``Ixx = Iyy = I_i / 2``, the smallest value MuJoCo accepts (that of a thin
flat plate, by the perpendicular-axis theorem); ``planar_inertia`` sets one
value for all four links instead. ``tests/validation/test_mujoco.py`` shows that
a tenfold (and larger) change leaves a free-motion trajectory unchanged to
round-off.

Loop closure
------------
MuJoCo's equality constraints are soft: the constraint-space acceleration is
driven towards ``a_ref = -b v - k r`` (``r`` the violation, ``v`` its rate)
with impedance ``d``, and a fraction of order ``1 - d`` of the unconstrained
acceleration leaks through; the spring then absorbs it as a small standing
violation, so over a trajectory the angles are set by the spring's lag (its
time constant), not by ``d`` (in the paper's closed loop ``d = 0.99`` gives
the same error as ``0.9999``). This export uses

* ``solimp = (0.9999, 0.9999, 0.001, 0.5, 2)``: a constant impedance at
  MuJoCo's maximum (``mjMAXIMP``), a leak of 1e-4;
* ``solref = (4 timestep, 1)``: a critically damped loop with time constant
  ``tc`` = four steps, i.e. ``k = 1 / (d tc^2)``, ``b = 2 / (d tc)``.
  MuJoCo allows down to two steps (``refsafe``), but the angle error grows
  quickly with ``dt / tc`` (consistent with RK4 resolving the stiff loop
  mode, a double pole at ``-1/tc``, poorly): in the paper's closed loop at dt = 1e-4 s the
  angles differ from sipfbm by 2.2e-6 rad at ``tc = 2 dt``, 2.3e-7 at 4 dt,
  4.6e-8 at 10 dt; a softer loop lags in fast motion instead (2 s free fall at
  dt = 1e-4 s: 1.7e-7 rad at 2 dt, 1.6e-7 at 4 dt, 1.9e-6 at 10 dt). Four
  steps balances the two.

Measured (``tests/validation/test_mujoco.py``, ``docs/mujoco.md``), the
distance between sites ``tip2`` and ``tip3`` stays below 5.5e-10 m over a 2 s
free fall and below 2e-10 m in the paper's closed loop at dt = 1e-4 s, and
below 2.5e-8 m in both at dt = 1e-3 s: negligible beside the 0.127 m links.
The leak does show in a single 1 ms step map: MuJoCo's discrete linearization
differs from sipfbm's by 4e-5 relative (0.4 (1 - d); it scales with 1 - d).
"""

from __future__ import annotations

import math
from typing import Final

from sipfbm.core.checks import is_real
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import PARAM_NAMES, Parameters

__all__ = ["mjcf", "JOINT_NAMES", "ACTUATOR_NAMES", "SITE_NAMES", "EQUILIBRIUM_QPOS", "SOLIMP", "CAMERA_NAMES",
           "FLOOR_Z"]

#: Hinge names, in MuJoCo's qpos / qvel order (= the paper's rho order).
JOINT_NAMES: Final = ("q1", "beta1", "phi", "theta", "q2", "beta2")
#: Motor names (tau1 on q1, tau2 on q2).
ACTUATOR_NAMES: Final = ("tau1", "tau2")
#: Sites at the tips of links 2 and 3 (the loop closes where they meet).
SITE_NAMES: Final = ("tip2", "tip3")
#: The paper's equilibrium in qpos order: q1 = 0, beta1 = pi/2, phi = theta = 0, q2 = beta2 = pi/2.
EQUILIBRIUM_QPOS: Final = (0.0, math.pi / 2, 0.0, 0.0, math.pi / 2, math.pi / 2)
#: Fixed cameras of the visual export: ``rig`` (front, three-quarter view) and ``top`` (looking down).
CAMERA_NAMES: Final = ("rig", "top")
#: Height of the floor below the plane of the links, m (visual only).
FLOOR_Z: Final = -0.04
#: Colours (RGBA) of the visual export.
_RGBA = {"actuated": "0.20 0.42 0.78 1", "passive": "0.15 0.65 0.60 1", "pendulum": "0.85 0.22 0.18 1",
         "tip": "0.15 0.15 0.15 1", "joint": "0.85 0.85 0.85 1", "housing": "0.35 0.35 0.38 1"}
#: Impedance of the loop-closure equality (constant at MuJoCo's maximum 0.9999).
SOLIMP: Final = (0.9999, 0.9999, 0.001, 0.5, 2.0)

_MAX_IMPEDANCE = 0.9999  # mjMAXIMP


def _f(x: float) -> str:
    """A float in the shortest form that round-trips (17 significant digits at most)."""
    return repr(float(x))


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _scene(*xs: float) -> str:
    """Floats of the scene (floor, light, cameras, housings: no physics) to 9 significant digits, -0 as 0."""
    return " ".join(f"{float(x) + 0.0:.9g}" for x in xs)


def _quat_z(angle: float) -> str:
    """Quaternion (w, x, y, z) of a rotation by ``angle`` about z."""
    return _v(math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def mjcf(
    params: Parameters | None = Parameters(),
    *,
    timestep: float = 1e-3,
    planar_inertia: float | None = None,
    solref: tuple[float, float] | None = None,
    solimp: tuple[float, float, float, float, float] = SOLIMP,
    energy: bool = True,
    visual: bool = True,
) -> str:
    """MuJoCo MJCF XML of the SIP+FBM with the given parameters.

    Parameters
    ----------
    params : Parameters, optional
        Physical parameters (default: Table 1 of the paper; None means the same).
    timestep : float, optional
        ``<option timestep>``, s (default 1e-3, the paper's sampling period,
        so one ``mj_step`` per control sample; the integrator is RK4). In the
        paper's closed loop the angles then agree with sipfbm to ~2e-6 rad;
        use 1e-4 for ~2e-7 rad (and in fast free motion).
    planar_inertia : float or None, optional
        Inertia of every link about its own x and y axes through its centre of
        mass, kg m^2. It cannot affect the (planar) motion, but MuJoCo requires
        ``Ixx + Iyy >= Izz``, so it must be at least ``max(I1..I4) / 2``.
        None (default): ``I_i / 2`` for link i, the smallest accepted value.
    solref : (float, float) or None, optional
        ``solref`` (time constant s, damping ratio) of the loop-closure
        equality. None (default): ``(4 timestep, 1)`` (see the module
        docstring). A time constant below ``2 timestep`` is rejected
        (MuJoCo's ``refsafe`` would silently raise it).
    solimp : tuple of 5 floats, optional
        ``solimp`` of the equality; default :data:`SOLIMP` (impedance 0.9999).
    energy : bool, optional
        Enable MuJoCo's energy computation (``data.energy``), default True.
    visual : bool, optional
        Add non-colliding capsules for viewing (they carry no mass), default True.

    Returns
    -------
    str
        The MJCF document. Joints ``q1, beta1, phi, theta, q2, beta2``;
        motors ``tau1, tau2``; sites ``tip2, tip3``; equality ``loop``;
        keyframe ``equilibrium`` (also ``qpos0``).

    Raises
    ------
    TypeError
        ``params`` is not a :class:`~sipfbm.core.params.Parameters`.
    SettingsError
        A non-positive or non-finite ``timestep``, ``planar_inertia`` too
        small for MuJoCo's triangle inequality, or an invalid ``solref`` /
        ``solimp``.

    Examples
    --------
    >>> from sipfbm.export.mjcf import mjcf
    >>> xml = mjcf(timestep=1e-4)
    >>> xml.startswith("<mujoco")
    True
    """
    if params is None:
        params = Parameters()
    if not isinstance(params, Parameters):
        raise TypeError(f"params must be a sipfbm.Parameters, got {type(params).__name__}")
    p = params
    if not (is_real(timestep) and 1e-7 <= timestep <= 0.1):
        raise SettingsError(f"timestep must be a number of seconds from 1e-07 to 0.1, got {timestep!r}",
                            ("timestep",))
    link_izz = {"link1": p.I1, "link2": p.I2, "link3": p.I3, "link4": p.I4}
    if planar_inertia is None:
        ixy = {name: izz / 2 for name, izz in link_izz.items()}
    else:
        if not (is_real(planar_inertia)):
            raise SettingsError(f"planar_inertia must be a number in kg m^2, got {planar_inertia!r}")
        need = max(link_izz.values()) / 2
        if planar_inertia < need:
            raise SettingsError(
                f"planar_inertia = {planar_inertia!r} kg m^2 is too small: MuJoCo requires "
                f"Ixx + Iyy >= Izz for every link, i.e. planar_inertia >= max(I1..I4)/2 = {need!r}"
            )
        ixy = {name: float(planar_inertia) for name in link_izz}
    if solref is None:
        solref = (4.0 * timestep, 1.0)
    solref = tuple(float(s) for s in solref)
    if len(solref) != 2 or not all(math.isfinite(s) and s > 0 for s in solref):
        raise SettingsError(f"solref must be (time constant > 0 s, damping ratio > 0), got {solref!r}")
    if solref[0] < 2.0 * timestep * (1 - 1e-12):
        raise SettingsError(
            f"solref time constant {solref[0]!r} s is below 2 timestep = {2 * timestep!r} s; "
            "MuJoCo (refsafe) would silently raise it"
        )
    solimp = tuple(float(s) for s in solimp)
    if len(solimp) != 5 or not all(math.isfinite(s) for s in solimp) or not (
        0 < solimp[0] <= _MAX_IMPEDANCE and 0 < solimp[1] <= _MAX_IMPEDANCE
    ):
        raise SettingsError(f"solimp must be 5 finite numbers with 0 < dmin, dmax <= 0.9999, got {solimp!r}")

    L = p.L
    q1, beta1, _, _, q2, beta2 = EQUILIBRIUM_QPOS
    def link_geom(name: str, indent: str) -> str:
        return _link_geom(name, L, indent) if visual else ""

    def inertial(name: str, lc: float, mass: float) -> str:
        return (f'<inertial pos="{_v(lc, 0, 0)}" mass="{_f(mass)}" '
                f'diaginertia="{_v(ixy[name], ixy[name], link_izz[name])}"/>')

    pend_geom = _pendulum_geoms(p.lcp) if visual else ""
    flags = ' energy="enable"' if energy else ""
    key_qpos = _v(*EQUILIBRIUM_QPOS)

    xml = f"""<mujoco model="sipfbm">
  <!-- Spherical inverted pendulum on a five-bar mechanism (Soto & Campa 2015), written by sipfbm.
       Parameters (SI): {", ".join(f"{k}={_f(getattr(p, k))}" for k in _listed(p))} -->
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>{_scene_assets() if visual else ""}
  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 0 {_f(-p.g)}" solver="Newton"
          iterations="20" tolerance="1e-12" jacobian="dense">
    <flag contact="disable"{flags}/>
  </option>
  <worldbody>{_scene_world(p) if visual else ""}
    <!-- left leg: link 1 (actuated, q1 absolute) and link 2 (beta1 relative to link 1) -->
    <body name="link1" pos="0 0 0" quat="{_quat_z(q1)}">
      <joint name="q1" type="hinge" axis="0 0 1" ref="{_f(q1)}"{_losses(p, "q1")}/>
      {inertial("link1", p.lc1, p.m1)}{link_geom("link1", "      ")}
      <body name="link2" pos="{_v(L, 0, 0)}" quat="{_quat_z(beta1)}">
        <joint name="beta1" type="hinge" axis="0 0 1" ref="{_f(beta1)}"{_losses(p, "beta1")}/>
        {inertial("link2", p.lc2, p.m2)}{link_geom("link2", "        ")}
        <site name="tip2" pos="{_v(L, 0, 0)}" size="0.004"/>
        <!-- universal joint at the tip of link 2: Rz(q1 + beta1) Rx(phi) Ry(theta) -->
        <body name="pendulum" pos="{_v(L, 0, 0)}">
          <joint name="phi" type="hinge" axis="1 0 0" ref="0"{_losses(p, "phi")}/>
          <joint name="theta" type="hinge" axis="0 1 0" ref="0"{_losses(p, "theta")}/>
          <inertial pos="{_v(0, 0, p.lcp)}" mass="{_f(p.mp)}" diaginertia="{_v(p.Ipx, p.Ipx, p.Ipz)}"/>{pend_geom}
        </body>
      </body>
    </body>
    <!-- right leg: link 4 (actuated, q2 absolute) and link 3 (beta2 relative to link 4) -->
    <body name="link4" pos="{_v(2 * L, 0, 0)}" quat="{_quat_z(q2)}">
      <joint name="q2" type="hinge" axis="0 0 1" ref="{_f(q2)}"{_losses(p, "q2")}/>
      {inertial("link4", p.lc4, p.m4)}{link_geom("link4", "      ")}
      <body name="link3" pos="{_v(L, 0, 0)}" quat="{_quat_z(beta2)}">
        <joint name="beta2" type="hinge" axis="0 0 1" ref="{_f(beta2)}"{_losses(p, "beta2")}/>
        {inertial("link3", p.lc3, p.m3)}{link_geom("link3", "        ")}
        <site name="tip3" pos="{_v(L, 0, 0)}" size="0.004"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <!-- loop closure gamma(rho) = 0: tip of link 2 = tip of link 3 -->
    <connect name="loop" site1="tip2" site2="tip3" solref="{_v(*solref)}" solimp="{_v(*solimp)}"/>
  </equality>
  <actuator>
    {_actuator(p, 'tau1', 'q1')}
    {_actuator(p, 'tau2', 'q2')}
  </actuator>
  <keyframe>
    <!-- the paper's equilibrium: q1 = 0, q2 = pi/2, beta1 = beta2 = pi/2 (a square), pendulum upright -->
    <key name="equilibrium" qpos="{key_qpos}" qvel="0 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
"""
    return xml


def _listed(p: Parameters) -> tuple[str, ...]:
    """The parameters named in the XML's comment: Table 1's, then the non-zero extensions."""
    return PARAM_NAMES + p.extensions_set()


def _losses(p: Parameters, joint: str) -> str:
    """The joint's ``damping`` (viscous b), ``frictionloss`` (Coulomb Fc) and ``armature`` (rotor Jr)
    attributes, only those that are non-zero (Table 1's XML is unchanged).

    MuJoCo's ``frictionloss`` is dry friction solved as a constraint (no smoothing): it equals
    sipfbm's ``Fc tanh(rhod / v_s)`` where ``|rhod| >> v_s`` (saturated), not near zero rate. The
    actuator lag is the actuators' (:func:`_actuator`).
    """
    b, fc = getattr(p, "b_" + joint), getattr(p, "Fc_" + joint)
    jr = {"q1": p.Jr1, "q2": p.Jr2}.get(joint, 0.0)
    return "".join(f' {key}="{_f(v)}"' for key, v in (("damping", b), ("frictionloss", fc), ("armature", jr))
                   if v != 0.0)


def _actuator(p: Parameters, name: str, joint: str) -> str:
    """A torque motor on ``joint``; with an actuator lag, a first-order filter on its control.

    ``dyntype="filter"``: MuJoCo's activation follows ``T_act act' = ctrl - act``, integrated by the
    model's RK4 with the other states, so the force at each RK4 stage is the activation of its own
    time, as in sipfbm (where the exponential is exact). Not ``"filterexact"``: under MuJoCo's RK4
    integrator (4.2) its activation is off by 0.8 % after 1 ms of a step in the control (the exact
    update holds only under Euler and the implicit integrators, which apply the step's starting
    activation throughout the step).
    """
    if p.T_act == 0.0:
        return f'<motor name="{name}" joint="{joint}" gear="1" ctrllimited="false"/>'
    return (f'<general name="{name}" joint="{joint}" gear="1" ctrllimited="false" dyntype="filter" '
            f'dynprm="{_f(p.T_act)}" gaintype="fixed" gainprm="1" biastype="none"/>')


def _link_geom(name: str, L: float, indent: str) -> str:
    """The capsule of a link (blue if actuated, teal if passive) and a sphere at its far end (visual only)."""
    kind = "actuated" if name in ("link1", "link4") else "passive"
    none = 'contype="0" conaffinity="0" mass="0"'
    return (f'\n{indent}<geom name="{name}_geom" type="capsule" fromto="0 0 0 {_f(L)} 0 0" size="0.006" '
            f'{none} rgba="{_RGBA[kind]}"/>'
            f'\n{indent}<geom name="{name}_end" type="sphere" pos="{_v(L, 0, 0)}" size="0.009" {none} '
            f'rgba="{_RGBA["joint"]}"/>')


def _pendulum_geoms(lcp: float) -> str:
    """The pendulum rod, its tip and the universal joint, and the site ``pendulum_tip`` (visual only)."""
    none = 'contype="0" conaffinity="0" mass="0"'
    tip = _f(2 * lcp)
    return (f'\n          <geom name="pendulum_geom" type="capsule" fromto="0 0 0 0 0 {tip}" size="0.008" '
            f'{none} rgba="{_RGBA["pendulum"]}"/>'
            f'\n          <geom name="pendulum_tip_geom" type="sphere" pos="0 0 {tip}" size="0.014" {none} '
            f'rgba="{_RGBA["tip"]}"/>'
            f'\n          <geom name="ujoint_geom" type="sphere" pos="0 0 0" size="0.013" {none} '
            f'rgba="{_RGBA["joint"]}"/>'
            f'\n          <site name="pendulum_tip" pos="0 0 {tip}" size="0.004"/>')


def _scene_assets() -> str:
    """``<visual>`` (offscreen buffer up to 1920 x 1080, shadows) and the floor's checker material."""
    return """
  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality offsamples="4"/>
    <map znear="0.01"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.62 0.68 0.78"
             width="256" height="256"/>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.82 0.83 0.85" rgb2="0.72 0.73 0.76"
             width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8" reflectance="0"/>
  </asset>"""


def look_at(position: tuple[float, float, float], target: tuple[float, float, float]) -> tuple[float, ...]:
    """MJCF ``xyaxes`` of a camera at ``position`` looking at ``target`` with the world's z up.

    Parameters
    ----------
    position : tuple of 3 floats
        The camera's position, m.
    target : tuple of 3 floats
        The point at the centre of the image, m (not straight above or below ``position``).

    Returns
    -------
    tuple of 6 floats
        The camera's x axis (image right) then y axis (image up), unit vectors in the world frame.
    """
    f = [t - q for t, q in zip(target, position)]
    n = math.sqrt(sum(c * c for c in f))
    f = [c / n for c in f]
    right = [f[1], -f[0], 0.0]  # f x (0, 0, 1)
    r = math.hypot(right[0], right[1])
    right = [c / r for c in right]
    up = [right[1] * f[2] - right[2] * f[1], right[2] * f[0] - right[0] * f[2], right[0] * f[1] - right[1] * f[0]]
    return tuple(right + up)


def _scene_world(p: Parameters) -> str:
    """Floor, light, the cameras ``rig`` and ``top`` and the motor housings (world geoms: no physics)."""
    L, h = p.L, 2 * p.lcp
    target = (L, 0.5 * L, 0.4 * h)
    rig_pos = (L + 0.6 * (2 * L + h), -1.1 * (2 * L + h), 0.3 + 0.7 * h)
    none = 'contype="0" conaffinity="0"'
    housing = "".join(
        f'\n    <geom name="motor{i}_geom" type="cylinder" pos="{_scene(x, 0, (FLOOR_Z - 0.004) / 2)}" '
        f'size="{_scene(0.022, (-FLOOR_Z - 0.004) / 2)}" {none} rgba="{_RGBA["housing"]}"/>'
        for i, x in ((1, 0.0), (2, 2 * L)))
    return f"""
    <light name="sun" directional="true" pos="{_scene(L, -0.5, 1.5)}" dir="-0.3 0.4 -1" diffuse="0.55 0.55 0.55"
           castshadow="false"/>
    <geom name="floor" type="plane" pos="{_scene(L, 0.5 * L, FLOOR_Z)}" size="{_scene(8 * L, 8 * L, 0.01)}"
          material="floor_mat" {none}/>{housing}
    <camera name="rig" mode="fixed" pos="{_scene(*rig_pos)}" xyaxes="{_scene(*look_at(rig_pos, target))}" fovy="40"/>
    <camera name="top" mode="fixed" pos="{_scene(L, 0.5 * L, 1.2 * (2 * L + h))}" xyaxes="1 0 0 0 1 0" fovy="40"/>"""
