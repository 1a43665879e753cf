"""Excitation signals: band, amplitude, orthogonal channels, seeds; the controller wrapper; bad specs."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sipfbm
from sipfbm.core.errors import SettingsError
from sipfbm.scenario.excitation import Excitation, ExcitationSpec, Excited, parse_spec


def test_multisine_is_in_band_at_the_asked_peak_and_its_channels_are_orthogonal():
    spec = ExcitationSpec(amplitude=0.03, band=(0.5, 4.0), period=8.0)
    t = np.arange(0, spec.period, 1e-3)
    u = Excitation(spec)(t)
    assert np.abs(u).max(axis=0) == pytest.approx([0.03, 0.03], rel=1e-3)
    spectrum = np.abs(np.fft.rfft(u, axis=0)) / len(t)
    f = np.fft.rfftfreq(len(t), 1e-3)
    inside = (f >= 0.5 - 1e-9) & (f <= 4.0 + 1e-9)
    assert spectrum[~inside].max() < 1e-12 * spectrum.max()
    # interleaved harmonics: no line carries both channels, so they are orthogonal over a period
    both = (spectrum[:, 0] > 1e-9) & (spectrum[:, 1] > 1e-9)
    assert not both.any()
    assert abs(np.mean(u[:, 0] * u[:, 1])) < 1e-12


def test_schroeder_is_deterministic_and_random_phases_follow_the_seed():
    t = np.linspace(0, 3, 301)
    a = Excitation(ExcitationSpec())(t)
    assert np.array_equal(a, Excitation(ExcitationSpec(seed=5))(t))   # Schroeder phases do not use the seed
    r1 = Excitation(ExcitationSpec(phases="random", seed=1))(t)
    assert np.array_equal(r1, Excitation(ExcitationSpec(phases="random", seed=1))(t))
    assert not np.allclose(r1, Excitation(ExcitationSpec(phases="random", seed=2))(t))
    assert Excitation(ExcitationSpec())(1.25).shape == (2,)


def test_prbs_levels_bits_and_seed():
    spec = ExcitationSpec(kind="prbs", amplitude=0.01, band=(0.1, 25.0), seed=3)
    t = np.arange(0, 4, 1e-3)
    u = Excitation(spec)(t)
    assert set(np.unique(u)) == {-0.01, 0.01}
    bit = 1 / (2 * 25.0)
    changes = np.flatnonzero(np.diff(u[:, 0]))
    assert np.allclose(((t[changes + 1] + 1e-9) / bit) % 1, 0, atol=1e-6)   # switches only at bit edges
    assert 0.3 < np.mean(u[:, 0] > 0) < 0.7 and not np.array_equal(u[:, 0], u[:, 1])
    assert np.array_equal(u, Excitation(spec)(t))
    assert not np.array_equal(u, Excitation(ExcitationSpec(kind="prbs", amplitude=0.01, band=(0.1, 25.0)))(t))


def test_excited_adds_the_signal_to_any_controller():
    class Fixed:
        resets = 0

        def reset(self):
            Fixed.resets += 1

        def __call__(self, t, y):
            return np.array([0.1, -0.2])

    spec = ExcitationSpec(amplitude=0.02)
    ctrl = Excited(Fixed(), spec)
    ctrl.reset()
    assert Fixed.resets == 1
    assert np.allclose(ctrl(0.37, np.zeros(8)), np.array([0.1, -0.2]) + Excitation(spec)(0.37))
    lqr = Excited(sipfbm.LQRController(sipfbm.PAPER_K), spec)
    y = sipfbm.PAPER_EQUILIBRIUM + 0.01
    assert np.allclose(lqr(1.0, y), sipfbm.LQRController(sipfbm.PAPER_K)(1.0, y) + Excitation(spec)(1.0))


@pytest.mark.parametrize("text, what", [
    ("sine", "kind"), ("multisine,amp=1", "unknown key 'amp'"), ("multisine,band=6-1", "band"),
    ("multisine,band=x", "cannot read"), ("multisine,amplitude=-1", "amplitude"), ("", "empty"),
    ("multisine,period=0.1,band=0.2-6", "period"), ("multisine,phases=odd", "phases"),
])
def test_bad_specs_are_refused_naming_the_fault(text, what):
    with pytest.raises(SettingsError, match=what):
        parse_spec(text)


def test_spec_round_trip():
    spec = parse_spec("prbs,amplitude=0.01,band=0.1-20,seed=4")
    assert spec == ExcitationSpec(kind="prbs", amplitude=0.01, band=(0.1, 20.0), seed=4)
    assert ExcitationSpec(**{**spec.to_dict(), "band": tuple(spec.to_dict()["band"])}) == spec


def test_cli_simulate_bad_excite_is_one_line_rc2(tmp_path):
    exe = str(Path(sys.executable).with_name("sipfbm"))
    r = subprocess.run([exe, "simulate", "--excite", "multisine,band=9-1", "--out", str(tmp_path / "o"),
                        "--no-figures"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "band" in r.stderr
    assert not (tmp_path / "o").exists()
