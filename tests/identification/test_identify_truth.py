"""Identification against a simulated rig with the model extensions (issue 16, "what must hold").

The truth: Table 1 with the five-bar's inertias x 1.25, rotor inertias at q1 and q2, viscous
and Coulomb friction at all six joints (smoothed, ``v_s = 0.05 rad/s``, the regressor's ``eps``).

* noise-free 1 kHz ZOH logs (2 x 20 s under the first recipe's gentler excitation, 0.15 N m between
  0.2 and 6 Hz): every base parameter within 1e-6 relative when the smoothing is gentle
  (``v_s = 0.5``); with ``v_s = 0.05`` the Coulomb term turns over in a few ms at a zero crossing
  of a rate, faster than the 9-sample Savitzky-Golay derivative can follow, which limits the
  noise-free fit to ~3e-5 (inertial) and ~3e-4 (friction) relative: tested at 1e-4 and 1e-3 (under
  the stronger excitation below the rates cross zero faster: 3e-4 inertial);
* encoder logs (4096 counts/rev, one-sample delay, 1 kHz ZOH; 6 x 80 s of balancing by the LQR
  designed on the nominal model, Table 1, as a lab balances its rig before it knows it, under a
  0.25 N m multisine between 0.5 and 4 Hz; angles low-passed at 30 Hz, equations at 3 Hz): inertial
  base parameters within 2 % (measured: under 0.05 %) and every friction coefficient within 10 %
  (measured: within 2.7 %, the pendulum's viscous b_theta the farthest). The excitation is what
  makes this hold: with 0.15 N m between 0.2 and 6 Hz (the earlier recipe) the pendulum's rates are
  half as large and its viscous coefficients came out -12 % and -27 %. The design holds for other
  seeds (7-12: mx3 - zz3/L 0.6 %, b_theta -7.8 %) and for the LQR designed on the true rig (-0.3 %
  and -6.1 %), but not for less data: one pair of logs leaves mx3 - zz3/L up to 8 % and b_theta up
  to 17 % off (docs/identification.md has the tables, benchmarks/identify_truth.py makes them);
* a rig without friction, fitted with friction: the estimates are zero within what the data can
  tell and the parameter file is written; a torque the model cannot explain (an "anti-friction"
  added to the log) gives a negative friction that is refused, not written;
* the parameter file carries the friction fields and reproduces the fit.
"""

from __future__ import annotations

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.scenario.excitation import ExcitationSpec, Excited
from sipfbm.core.params import Parameters

P0 = Parameters()
TRUTH = P0.replace(I1=P0.I1 * 1.25, I2=P0.I2 * 1.25, I3=P0.I3 * 1.25, I4=P0.I4 * 1.25, Jr1=4e-4, Jr2=3e-4,
                   b_q1=3e-3, b_beta1=4e-4, b_phi=2e-4, b_theta=2e-4, b_q2=3e-3, b_beta2=4e-4,
                   Fc_q1=5e-3, Fc_beta1=1e-3, Fc_phi=5e-4, Fc_theta=5e-4, Fc_q2=5e-3, Fc_beta2=1e-3)
#: Seeds of the six excited logs (random phases) and their length, s.
SEEDS, SECONDS = range(1, 7), 80.0
#: The excitation: a multisine on each torque, N m and Hz.
AMPLITUDE, BAND = 0.25, (0.5, 4.0)


def _runs(truth, t_final, sensors=None, seeds=(1, 2), amplitude=AMPLITUDE, band=BAND, substeps=1):
    """Excited balancing runs of ``truth`` at 1 kHz ZOH, one per seed, by the LQR of the nominal rig."""
    model = sipfbm.SIPFBM(truth)
    K = sipfbm.lqr(*sipfbm.SIPFBM(P0).linearize()).K  # designed on the nominal rig
    runs = []
    for seed in seeds:
        ctrl = Excited(sipfbm.LQRController(K), ExcitationSpec(amplitude=amplitude, band=band, period=10.0,
                                                               seed=seed, phases="random"))
        kw = dict(substeps=substeps) if sensors is None else dict(sensors=sensors, delay=1, substeps=substeps)
        traj = sipfbm.simulate(model, ctrl, sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), t_final, 1e-3, **kw)
        assert traj.status == "completed"
        runs.append(traj)
    return runs


def _logs(truth, t_final, sensors=None, seeds=(1, 2), amplitude=AMPLITUDE, band=BAND):
    logs = []
    for seed, traj in zip(seeds, _runs(truth, t_final, sensors, seeds, amplitude, band)):
        assert sensors is None or np.abs(traj.y[:, :4] - traj.z[:, :4]).max() > 1e-4  # really quantized
        q = traj.z[:, :4] if sensors is None else traj.y[:, :4]
        logs.append(idn.Log(f"seed {seed}", traj.t, q, traj.tau))
    return logs


def _relative(result, truth):
    exact = result.base.K @ idn.standard_parameters(truth)
    rel = result.estimate / exact - 1
    names = np.array(result.base.names)
    friction = np.char.startswith(names, "b_") | np.char.startswith(names, "Fc_")
    return dict(zip(names, rel)), friction, exact


@pytest.mark.parametrize("v_s, tol_inertial, tol_friction", [(0.5, 1e-6, 1e-6), (0.05, 1e-4, 1e-3)],
                         ids=["gentle", "default"])
def test_noise_free_logs_identify_the_truth(v_s, tol_inertial, tol_friction):
    truth = TRUTH.replace(v_s=v_s)
    # The gentler excitation of the first recipe: the floor of the default smoothing depends on how
    # fast the rates cross zero (with AMPLITUDE and BAND it is 3e-4 for mx3 - zz3/L).
    result = idn.identify(_logs(truth, 20.0, amplitude=0.15, band=(0.2, 6.0)), P0, friction="both", eps=v_s)
    rel, friction, _ = _relative(result, truth)
    values = np.array(list(rel.values()))
    print(f"\n[identify truth, noise-free, v_s={v_s}] inertial {np.abs(values[~friction]).max():.1e}, "
          f"friction {np.abs(values[friction]).max():.1e}")
    assert np.abs(values[~friction]).max() < tol_inertial, rel
    assert np.abs(values[friction]).max() < tol_friction, rel


@pytest.fixture(scope="module")
def encoder_fit(truth_encoder_logs):
    return idn.identify(truth_encoder_logs, P0, friction="both", cutoff_hz=30.0, equation_cutoff_hz=3.0)


def test_encoder_logs_identify_inertia_within_2_and_friction_within_10_percent(encoder_fit):
    rel, friction, exact = _relative(encoder_fit, TRUTH)
    names = list(rel)
    print("\n[identify truth, encoders] " + " ".join(f"{n}={v:+.2%}" for n, v in rel.items()))
    for i, n in enumerate(names):
        assert abs(rel[n]) < (0.10 if friction[i] else 0.02), (n, rel[n])


def test_parameter_file_carries_the_friction_and_reproduces_the_fit(encoder_fit, tmp_path):
    rig = encoder_fit.to_parameters()
    for name, (value, _) in encoder_fit.friction().items():
        assert getattr(rig, name) == max(value, 0.0)
    assert rig.v_s == encoder_fit.settings["eps"]
    path = tmp_path / "rig.toml"
    path.write_text(rig.to_toml(), encoding="utf-8")
    back = Parameters.from_toml(path)
    assert back == rig
    rel, friction, _ = _relative(encoder_fit, TRUTH)
    rebuilt = encoder_fit.base.K @ idn.standard_parameters(back)
    np.testing.assert_allclose(rebuilt[~friction], encoder_fit.estimate[~friction], rtol=1e-12)


def test_a_rig_without_friction_fitted_with_friction_writes_zero_friction():
    """Friction fitted to a frictionless rig's encoder logs: each estimate is a few 1e-6, of either sign,
    far below 1 % of the torques, and the parameter file is written (a negative one as 0)."""
    from sipfbm.scenario import spec as scenario

    rig = P0.replace(I1=P0.I1 * 1.25, I2=P0.I2 * 1.25, I3=P0.I3 * 1.25, I4=P0.I4 * 1.25)
    logs = _logs(rig, SECONDS, sensors=scenario.load("paper-experiment").sensors)
    result = idn.identify(logs, P0, friction="both", cutoff_hz=30.0, equation_cutoff_hz=3.0)
    friction = result.friction()
    assert max(abs(v) for v, _ in friction.values()) < 1e-4       # N m s and N m: zero at the rig's scale
    written = result.to_parameters()
    for name, (value, _) in friction.items():
        assert getattr(written, name) == max(value, 0.0)


def test_a_torque_the_model_cannot_explain_is_refused_not_written():
    """An 'anti-friction' in the log (the logged tau1 short by 0.03 N m s times q1's rate, ten times
    the rig's viscous friction) is fitted as a negative b_q1 of several per cent of the torques:
    refused, naming it, rather than written as 0."""
    logs = []
    for log in _logs(TRUTH, 20.0):
        tau = log.tau.copy()
        tau[:, 0] -= 0.03 * np.gradient(np.unwrap(log.q[:, 0]), log.t)
        logs.append(idn.Log(log.name, log.t, log.q, tau))
    result = idn.identify(logs, P0, friction="both")
    assert result.friction()["b_q1"][0] < -0.02
    with pytest.raises(idn.IdentificationError, match="b_q1.*negative"):
        result.to_parameters()
