"""Identification with an actuator lag between the logged commands and the applied torques.

A current loop of a few ms makes the applied torque trail the logged command; fitted as if there
were none, a 2 ms lag puts mx3 - zz3/L off by 360 % and the viscous friction at the motors by
-220 % (noise-free logs), or b_q1 by -52 % (encoder logs). The applied torque behind a known lag
is exact on held samples: its mean and first moment over each interval, weighted by the
derivative filter's own kernel (``zoh_kernels``). An unknown lag is estimated (``lag="fit"``,
variable projection) with its standard error.

* kernel: a double integrator driven by the lagged held torque, differentiated by the
  Savitzky-Golay filter, gives back exactly the weighted applied torque (1e-9); the moments agree
  with quadrature of the closed form;
* noise-free logs (v_s = 0.5, the plant integrated at 0.25 ms: with 1 ms RK4 steps against a 2 ms
  lag the simulator itself is only good to ~1e-4 in acceleration): the known lag gives every base
  parameter within 1e-6, the fitted lag is within 1e-6 of the truth;
* encoder logs (6 x 80 s, the recipe of test_identify_truth): the fitted lag within 1 % (measured
  0.02 %), inertial within 2 %, friction within 10 %;
* a rig without a lag: the fitted lag is 0 (within 1e-9 s) and the fit as exact as without;
* bad input: a lag on a continuous log, a lag out of range, a fit that reaches its bound, and the
  CLI's ``--lag`` refusals (one line, rc 2).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import savgol_filter

import sipfbm
from sipfbm import identification as idn
from sipfbm.engine.simloop import lag as applied_lag

from .test_identify_truth import AMPLITUDE, BAND, P0, SECONDS, SEEDS, TRUTH, _relative, _runs

T_ACT = 0.002


def _double_integrator(u, T, dt):
    """Exact positions at the samples of x'' = a, a the lagged response to the held u, from rest."""
    q, x, v, a = np.zeros_like(u), np.zeros(u.shape[1]), np.zeros(u.shape[1]), np.zeros(u.shape[1])
    e = math.exp(-dt / T)
    for k in range(len(u)):
        q[k] = x
        d = a - u[k]
        x = x + v * dt + u[k] * dt ** 2 / 2 + d * (T * dt - T ** 2 * (1 - e))
        v = v + u[k] * dt + d * T * (1 - e)
        a = u[k] + d * e
    return q


def test_the_lagged_torque_weights_match_the_derivative_filter_exactly():
    rng = np.random.default_rng(0)
    dt = 1e-3
    u = rng.standard_normal((400, 2))
    q = _double_integrator(u, T_ACT, dt)
    qdd = savgol_filter(q, 9, 6, deriv=2, delta=dt, axis=0)
    inner = slice(10, -10)
    np.testing.assert_allclose(idn.zoh_torque(u, 9, 6, T_ACT, dt)[inner], qdd[inner], atol=1e-9)
    # the held-torque weights alone miss it by the size of the torques
    assert np.abs(idn.zoh_torque(u, 9, 6)[inner] - qdd[inner]).max() > 0.5


def test_interval_moments_are_the_integrals_of_the_closed_form():
    rng = np.random.default_rng(1)
    dt = 1e-3
    u = rng.standard_normal((6, 1))
    M0, M1 = idn.lag_moments(u, T_ACT, dt)
    a = 0.0
    for k in range(len(u)):
        f = lambda s: applied_lag(u[k, 0], a, s * dt, T_ACT)  # noqa: E731 (s in samples)
        assert M0[k, 0] == pytest.approx(quad(f, 0, 1)[0], abs=1e-13)
        assert M1[k, 0] == pytest.approx(quad(lambda s: s * f(s), 0, 1)[0], abs=1e-13)
        a = f(1.0)
    P, Q = idn.zoh_kernels(9, 6)
    np.testing.assert_allclose(P + Q / 2, idn.zoh_weights(9, 6), atol=1e-15)


def _clean_runs(truth, t_final, substeps=4):
    """Noise-free runs under the first recipe's gentler excitation (0.15 N m, 0.2-6 Hz)."""
    return _runs(truth, t_final, amplitude=0.15, band=(0.2, 6.0), substeps=substeps)


def _logs(runs, measured=False):
    return [idn.Log(f"run {i}", tr.t, (tr.y if measured else tr.z)[:, :4], tr.tau) for i, tr in enumerate(runs)]


@pytest.fixture(scope="module")
def clean_runs():
    return _clean_runs(TRUTH.replace(v_s=0.5, T_act=T_ACT), 20.0)


@pytest.fixture(scope="module")
def clean_logs(clean_runs):
    return _logs(clean_runs)


@pytest.mark.parametrize("lag", [T_ACT, "fit"], ids=["known", "fitted"])
def test_noise_free_logs_with_a_lag_identify_the_truth(clean_logs, lag):
    truth = TRUTH.replace(v_s=0.5, T_act=T_ACT)
    result = idn.identify(clean_logs, P0, friction="both", eps=0.5, lag=lag)
    rel, _, _ = _relative(result, truth)
    assert max(abs(v) for v in rel.values()) < 1e-6, rel
    assert result.settings["T_act"] == pytest.approx(T_ACT, rel=1e-6)
    assert (result.lag is None) == (lag != "fit")
    assert result.to_parameters().T_act == result.settings["T_act"]


def test_ignoring_the_lag_is_far_off(clean_logs):
    result = idn.identify(clean_logs, P0, friction="both", eps=0.5, lag=0.0)
    rel, _, _ = _relative(result, TRUTH.replace(v_s=0.5, T_act=T_ACT))
    assert abs(rel["b_q1"]) > 1.0 and abs(rel["mx3"]) > 1.0, rel


def test_encoder_logs_with_a_lag_fit_it_within_1_percent():
    from sipfbm.scenario import spec as scenario

    truth = TRUTH.replace(T_act=T_ACT)
    logs = _logs(_runs(truth, SECONDS, sensors=scenario.load("paper-experiment").sensors, seeds=SEEDS,
                       amplitude=AMPLITUDE, band=BAND), measured=True)
    result = idn.identify(logs, P0, friction="both", cutoff_hz=30.0, equation_cutoff_hz=3.0, lag="fit")
    T, se = result.lag
    print(f"\n[identify lag, encoders] T_act = {T * 1e3:.4f} ms +- {se * 1e3:.4f} ms")
    assert T == pytest.approx(T_ACT, rel=0.01)
    rel, friction, _ = _relative(result, truth)
    for i, (n, v) in enumerate(rel.items()):
        assert abs(v) < (0.10 if friction[i] else 0.02), (n, v)


def test_lag_bad_input_is_refused(clean_logs, monkeypatch):
    cont = idn.Log("continuous", clean_logs[0].t, clean_logs[0].q, clean_logs[0].tau, zoh=False)
    with pytest.raises(idn.IdentificationError, match="continuous: an actuator lag needs a sampled log"):
        idn.identify([cont], P0, eps=0.5, lag=T_ACT)
    for bad in (-1e-3, 1.0, float("nan"), "auto"):
        with pytest.raises(idn.IdentificationError, match="lag must be"):
            idn.identify(clean_logs, P0, eps=0.5, lag=bad)
    monkeypatch.setattr("sipfbm.identification.fit.LAG_BOUND", 1e-3)     # the truth's 2 ms lies beyond it
    with pytest.raises(idn.IdentificationError, match="not identifiable: the actuator lag fit reached its bound"):
        idn.identify(clean_logs, P0, eps=0.5, lag="fit")


def test_cli_lag_fit_writes_it_and_bad_values_are_one_line(tmp_path, clean_runs):
    paths = []
    for i, traj in enumerate(clean_runs):
        paths.append(tmp_path / f"log{i}.csv")
        traj.to_csv(paths[-1])
    exe = str(Path(sys.executable).with_name("sipfbm"))
    (tmp_path / "gentle.toml").write_text("v_s = 0.5\n")
    out = tmp_path / "rig.toml"
    ok = subprocess.run([exe, "identify", *map(str, paths), "--lag", "fit", "--params", str(tmp_path / "gentle.toml"),
                         "-o", str(out)], capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    assert "actuator lag" in ok.stdout and "(fitted)" in ok.stdout
    assert sipfbm.Parameters.from_toml(out).T_act == pytest.approx(T_ACT, rel=1e-5)
    for bad in ("auto", "-0.001", "nan"):
        r = subprocess.run([exe, "identify", str(paths[0]), "--lag", bad, "-o", str(tmp_path / "no.toml")],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "lag" in r.stderr, (bad, r.stderr)
        assert not (tmp_path / "no.toml").exists()


def test_a_rig_without_lag_fits_a_lag_of_zero():
    truth = TRUTH.replace(v_s=0.5)
    result = idn.identify(_logs(_clean_runs(truth, 20.0, substeps=1)), P0, friction="both", eps=0.5, lag="fit")
    T, se = result.lag
    assert abs(T) < 1e-9 and result.settings["T_act"] == max(T, 0.0)
    rel, _, _ = _relative(result, truth)
    assert max(abs(v) for v in rel.values()) < 1e-6, rel
