"""Identification with the zeros of the pendulum's encoders fitted (``identify(..., offsets=True)``).

A lab zeroes the pendulum's encoders by eye, to a fraction of a degree; the gravity term
``mzp g sin(phi)`` then sees the wrong angle. Measured on the six encoder logs of
test_identify_truth: 0.1 deg left in phi puts mzp 2.8 % and b_phi 21 % off, 0.5 deg puts mzp 43 %
off. The offsets enter the regressor nonlinearly and are fitted by Gauss-Newton together with the
base parameters:

* noise-free logs with phi, theta logged 0.3 and -0.2 deg off: the offsets within 1e-9 rad, every
  base parameter within 1e-6 (without the fit, mzp more than 5 % off);
* encoder logs 0.5 and -0.3 deg off: the offsets within 0.001 deg (measured 7e-5 deg), and every
  base parameter as close to the truth as without any offset (within 2 % and 10 %);
* the CLI's ``--fit-offsets`` reports them and writes them as comments of the parameter file;
  offsets beyond 10 deg are refused as not identifiable.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sipfbm import identification as idn

from .test_identify_truth import P0, TRUTH, _logs, _relative, _runs

SHIFT = np.array([0.0, math.radians(0.3), math.radians(-0.2), 0.0])


def _shifted(logs, shift):
    """The logs as encoders zeroed ``shift`` off would record them: logged = true - shift."""
    return [idn.Log(lg.name, lg.t, lg.q - shift, lg.tau, lg.zoh) for lg in logs]


@pytest.fixture(scope="module")
def clean_logs():
    return _logs(TRUTH.replace(v_s=0.5), 20.0, amplitude=0.15, band=(0.2, 6.0))


def test_noise_free_offsets_are_found_exactly(clean_logs):
    truth = TRUTH.replace(v_s=0.5)
    result = idn.identify(_shifted(clean_logs, SHIFT), P0, friction="both", eps=0.5, offsets=True)
    np.testing.assert_allclose(result.offsets[0], SHIFT[[1, 2]], rtol=0, atol=1e-9)
    rel, _, _ = _relative(result, truth)
    assert max(abs(v) for v in rel.values()) < 1e-6, rel
    # predict() applies the offsets: with them zeroed, the same fit explains the torques worse
    log = _shifted(clean_logs, SHIFT)[0]
    with_offsets = 1 - result.r2(log)
    result.settings["offset"] = [0.0] * 4
    assert 1 - result.r2(log).min() > 10 * with_offsets.max(), (with_offsets, result.r2(log))
    blind, _, _ = _relative(idn.identify(_shifted(clean_logs, SHIFT), P0, friction="both", eps=0.5), truth)
    assert abs(blind["mzp"]) > 0.05, blind


def test_encoder_logs_offsets_within_a_thousandth_of_a_degree(truth_encoder_logs):
    shift = np.array([0.0, math.radians(0.5), math.radians(-0.3), 0.0])
    result = idn.identify(_shifted(truth_encoder_logs, shift), P0, friction="both", cutoff_hz=30.0,
                          equation_cutoff_hz=3.0, offsets=True)
    found = np.degrees(result.offsets[0])
    print(f"\n[identify offsets, encoders] phi {found[0]:+.5f} deg, theta {found[1]:+.5f} deg "
          f"(+- {np.degrees(result.offsets[1][0]):.1e}, {np.degrees(result.offsets[1][1]):.1e})")
    np.testing.assert_allclose(found, [0.5, -0.3], rtol=0, atol=1e-3)
    rel, friction, _ = _relative(result, TRUTH)
    for i, (n, v) in enumerate(rel.items()):
        assert abs(v) < (0.10 if friction[i] else 0.02), (n, v)


def test_cli_fit_offsets_reports_and_refuses_beyond_the_bound(tmp_path):
    traj = _runs(TRUTH.replace(v_s=0.5), 20.0, seeds=(1,), amplitude=0.15, band=(0.2, 6.0))[0]
    exe = str(Path(sys.executable).with_name("sipfbm"))
    (tmp_path / "gentle.toml").write_text("v_s = 0.5\n")
    for name, deg in (("small", 0.3), ("large", 20.0)):
        traj.z[:, 1] -= math.radians(deg)
        traj.to_csv(tmp_path / f"{name}.csv")
        traj.z[:, 1] += math.radians(deg)
    out = tmp_path / "rig.toml"
    ok = subprocess.run([exe, "identify", str(tmp_path / "small.csv"), "--fit-offsets", "--params",
                         str(tmp_path / "gentle.toml"), "-o", str(out)], capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    assert "encoder offsets   phi +0.3000" in ok.stdout, ok.stdout
    assert "# encoder offsets fitted" in out.read_text()
    bad = subprocess.run([exe, "identify", str(tmp_path / "large.csv"), "--fit-offsets", "--params",
                          str(tmp_path / "gentle.toml"), "-o", str(tmp_path / "no.toml")],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "not identifiable: the encoder offsets" in bad.stderr and not (tmp_path / "no.toml").exists()
