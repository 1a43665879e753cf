"""The simulated rig of ``sipfbm run`` with the model extensions, and ``run --excite``.

The rig's physics (:class:`sipfbm.realtime.sim.physics.RigPhysics`) advances the extended model
as :func:`sipfbm.simulate` does (one RK4 step per tick, the actuator lag exact): with the same
held torques their states are equal; the applied torque is the lag's closed form; a disable
cuts the applied torque at once. ``run --excite`` logs its spec and refuses a bad one.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import asdict

import numpy as np

import sipfbm
from sipfbm.core import state as S
from sipfbm.core.params import Parameters
from sipfbm.realtime.sim import RigConfig, RigPhysics

RIG = Parameters().replace(Jr1=4e-4, Jr2=3e-4, b_q1=2e-3, b_q2=2.5e-3, Fc_q1=3e-3, Fc_q2=4e-3, b_phi=1e-4,
                           Fc_theta=2e-4, T_act=0.004)
TICK = 2.5e-4


def test_rig_physics_equals_the_simulator_with_the_extensions():
    z0 = np.r_[S.PAPER_EQUILIBRIUM]
    z0[S.PHI] = math.radians(2)
    rig = RigPhysics(RigConfig(z0=list(z0), params=asdict(RIG), counts_per_rev=None, tick_s=TICK))
    assert rig.extended
    u = np.array([0.03, -0.02])
    rig.enable()
    rig.command(*u)
    for k in range(1, 201):
        rig.step()
        np.testing.assert_allclose(rig.applied, u * (1 - math.exp(-k * TICK / RIG.T_act)), rtol=1e-12)
    assert rig.status == "ok"
    traj = sipfbm.simulate(sipfbm.SIPFBM(RIG), lambda t, y: u, z0, 200 * TICK, dt=TICK, substeps=1)
    np.testing.assert_allclose(rig.z, traj.z[-1], rtol=0, atol=1e-13)
    table1 = RigPhysics(RigConfig(z0=list(z0), counts_per_rev=None, tick_s=TICK))
    table1.enable()
    table1.command(*u)
    for _ in range(200):
        table1.step()
    assert not table1.extended and np.abs(table1.z - rig.z).max() > 1e-6  # the extensions change the motion
    rig.disable()
    assert np.all(rig.applied == 0.0)


def _sipfbm(*args, cwd):
    return subprocess.run([sys.executable, "-m", "sipfbm.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_run_excite_is_logged_and_bad_specs_refused(tmp_path):
    (tmp_path / "rig.toml").write_text("Jr1 = 4e-4\nb_q1 = 2e-3\nFc_q2 = 3e-3\nT_act = 0.002\n")
    ok = _sipfbm("run", "--plant", "sim", "--duration", "1", "--params", "rig.toml", "--excite",
                 "multisine,amplitude=0.05,band=1-5", "--log", "r.csv", "--json", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    summary = json.loads((tmp_path / "r.csv.json").read_text())
    found = summary.get("excitation") or summary.get("summary", {}).get("excitation")
    assert found["kind"] == "multisine" and found["amplitude"] == 0.05
    assert json.loads(ok.stdout)["excitation"]["band"] == [1.0, 5.0]
    bad = _sipfbm("run", "--plant", "sim", "--duration", "1", "--excite", "multisine,amplitude=-1", "--log",
                  "b.csv", cwd=tmp_path)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "amplitude" in bad.stderr
    assert not (tmp_path / "b.csv").exists()
