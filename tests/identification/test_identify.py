"""Identification on simulated logs: noise-free truth, the parameter file, bad input."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.core.errors import StateError
from sipfbm.scenario.excitation import ExcitationSpec, Excited
from sipfbm.core.params import Parameters

P0 = Parameters()
#: The rig: Table 1 with the five-bar's inertias x 1.25.
RIG = P0.replace(I1=P0.I1 * 1.25, I2=P0.I2 * 1.25, I3=P0.I3 * 1.25, I4=P0.I4 * 1.25)


def _run(params, amplitude, t_final=12.0):
    model = sipfbm.SIPFBM(params)
    K = sipfbm.lqr(*model.linearize()).K
    ctrl = sipfbm.LQRController(K)
    if amplitude:
        ctrl = Excited(ctrl, ExcitationSpec(amplitude=amplitude, band=(0.2, 6.0), period=10.0))
    return sipfbm.simulate(model, ctrl, sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), t_final, 1e-3)


@pytest.fixture(scope="module")
def traj():
    return _run(RIG, 0.03)


def test_noise_free_1khz_zoh_identifies_to_1e6(traj):
    log = idn.Log("sim", traj.t, traj.z[:, :4], traj.tau)
    result = idn.identify([log], P0, friction="both")
    truth = result.base.K @ idn.standard_parameters(RIG)
    inertial = [i for i, n in enumerate(result.base.names) if not n.startswith(("b_", "Fc_"))]
    rel = np.abs(result.estimate[inertial] / truth[inertial] - 1)
    assert rel.max() < 1e-6, dict(zip(np.array(result.base.names)[inertial], rel))
    friction = [i for i in range(len(truth)) if i not in inertial]
    assert np.abs(result.estimate[friction]).max() < 1e-6       # the simulator has no friction
    # the parameter file reproduces the identified base parameters (split kept from the prior)
    rig = result.to_parameters()
    back = result.base.K @ idn.standard_parameters(rig)
    assert np.allclose(back[inertial], result.estimate[inertial], rtol=1e-12, atol=0)


def test_held_torque_weights_sum_to_one_and_are_symmetric():
    w = idn.zoh_weights(9, 6)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(w, w[::-1])


def _log(traj, **changes):
    t, q, tau = traj.t.copy(), traj.z[:, :4].copy(), traj.tau.copy()
    if "nan_row" in changes:
        q[changes["nan_row"], 1] = np.nan
    if "gap_at" in changes:
        k = changes["gap_at"]
        t, q, tau = np.delete(t, k), np.delete(q, k, 0), np.delete(tau, k, 0)
    return idn.Log("bad.csv", t, q, tau)


def test_bad_logs_are_refused_naming_the_fault(traj):
    with pytest.raises(StateError, match=r"bad.csv: phi is nan at row 101"):
        _log(traj, nan_row=100)
    with pytest.raises(StateError, match=r"gap or uneven sampling at t = 0.4"):
        _log(traj, gap_at=401)
    with pytest.raises(StateError, match=r"too short"):
        idn.Log("short.csv", traj.t[:100], traj.z[:100, :4], traj.tau[:100])


def test_too_little_excitation_is_not_identifiable():
    quiet = _run(P0, 0.0, t_final=2.0)   # balancing at the equilibrium: nothing moves
    log = idn.Log("quiet", quiet.t, quiet.z[:, :4], quiet.tau)
    with pytest.raises(idn.IdentificationError, match="not identifiable"):
        idn.identify([log], P0, friction="none")


def test_cli_identify_bad_input_is_one_line_rc2_nothing_written(tmp_path, traj):
    quiet = _run(P0, 0.0, t_final=2.0)
    csv = tmp_path / "quiet.csv"
    quiet.to_csv(csv)
    out = tmp_path / "rig.toml"
    cmd = [str(Path(sys.executable).with_name("sipfbm")), "identify", str(csv), "-o", str(out), "--friction", "none"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "not identifiable" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    other = tmp_path / "other.csv"
    other.write_text("t,a,b\n0,1,2\n")
    r = subprocess.run(cmd[:2] + [str(other)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def measured_logs():
    """Two 40 s excited runs of RIG with the paper-experiment encoders (4096 counts/rev), 1 ms ZOH,
    one-sample delay; the logs hold what the encoders read, not the true angles."""
    from sipfbm.scenario import spec as scenario

    sensors = scenario.load("paper-experiment").sensors
    model = sipfbm.SIPFBM(RIG)
    K = sipfbm.lqr(*model.linearize()).K
    logs = []
    for seed in (0, 1):
        ctrl = Excited(sipfbm.LQRController(K), ExcitationSpec(amplitude=0.15, band=(0.2, 6.0), period=10.0,
                                                               seed=seed, phases="random" if seed else "schroeder"))
        traj = sipfbm.simulate(model, ctrl, sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), 40.0, 1e-3, sensors=sensors,
                               delay=1)
        assert traj.status == "completed"
        assert np.abs(traj.y[:, :4] - traj.z[:, :4]).max() > 1e-4    # really quantized
        logs.append(idn.Log(f"seed {seed}", traj.t, traj.y[:, :4], traj.tau))
    return logs


def test_encoder_logs_identify_within_2_percent(measured_logs):
    result = idn.identify(measured_logs, P0, friction="both", cutoff_hz=20.0, equation_cutoff_hz=3.0)
    truth = result.base.K @ idn.standard_parameters(RIG)
    inertial = {n: i for i, n in enumerate(result.base.names) if not n.startswith(("b_", "Fc_"))}
    rel = {n: result.estimate[i] / truth[i] - 1 for n, i in inertial.items()}
    # mx3 - zz3 / L is a small difference (1.9e-3 kg m against terms of 4e-3): with these 80 s of
    # encoder data it is off by about 5 %, about twice its reported standard error (see the report).
    hard = "mx3"
    assert all(abs(v) < 0.02 for n, v in rel.items() if n != hard), rel
    i = inertial[hard]
    assert abs(result.estimate[i] - truth[i]) < 3 * result.stderr[i] and abs(rel[hard]) < 0.1, rel
