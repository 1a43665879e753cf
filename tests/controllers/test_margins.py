"""Loop margins at the plant input against python-control on the same design (paper's K and sipfbm's LQR)."""

import math

import numpy as np
import pytest

control = pytest.importorskip("control", reason="python-control (in the [test] extra) is the independent check")

import sipfbm  # noqa: E402
from sipfbm.control.margins import input_margins, loop_at_input, response  # noqa: E402
from sipfbm.core.errors import SettingsError  # noqa: E402

A, B = sipfbm.SIPFBM().linearize()
DESIGNS = {"paper": sipfbm.PAPER_K, "lqr": sipfbm.lqr(A, B).K}


def _ss(K, actuator):
    Ai, bi, ki = loop_at_input(A, B, K, actuator)
    return control.ss(Ai, bi.reshape(-1, 1), ki.reshape(1, -1), 0.0)


@pytest.mark.parametrize("design", DESIGNS)
def test_classic_margins_equal_python_controls(design):
    K = DESIGNS[design]
    for actuator, ours in enumerate(input_margins(A, B, K)):
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(_ss(K, actuator))
        assert ours.gain_margin == pytest.approx(gm, rel=1e-6)
        assert ours.phase_margin_deg == pytest.approx(pm, rel=1e-6, abs=1e-6)
        assert ours.gain_crossover == pytest.approx(wgc, rel=1e-6)
        if math.isfinite(sm):
            assert ours.stability_margin == pytest.approx(sm, rel=1e-6)
        else:  # python-control finds no interior minimum of |1 + L|: ours is its infimum, at high frequency
            loop = loop_at_input(A, B, K, actuator)
            assert ours.stability_margin == pytest.approx(abs(1 + response(loop, [1e5])[0]), rel=1e-6)
        if math.isfinite(wpc) and wpc > 0:
            assert min(abs(w - wpc) for w in ours.phase_crossovers) <= 1e-6 * wpc


@pytest.mark.parametrize("design", DESIGNS)
def test_disk_margins_equal_python_controls_on_the_same_frequencies(design):
    K = DESIGNS[design]
    for actuator, ours in enumerate(input_margins(A, B, K)):
        # python-control takes the worst over the frequencies it is given: a dense grid around ours
        w = np.geomspace(1e-3, 1e5, 4001)
        worst = w[np.argmax([abs(1 / (1 + x) - 0.5) for x in response(loop_at_input(A, B, K, actuator), w)])]
        w = np.unique(np.concatenate([w, np.linspace(worst / 1.01, worst * 1.01, 20001)]))
        dm, dgm, dpm = control.disk_margins(_ss(K, actuator), w)
        assert ours.disk_margin == pytest.approx(dm, rel=1e-6)
        assert 20 * math.log10(min(1 / ours.disk_gain_range[0], ours.disk_gain_range[1])) == pytest.approx(dgm, rel=1e-6)
        assert ours.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-6)


def test_the_closed_loop_is_stable_exactly_between_the_gain_margins():
    # an independent reading of the gain margins: scale the broken loop and look at the eigenvalues
    K = DESIGNS["paper"]
    for actuator, m in enumerate(input_margins(A, B, K)):
        Ai, bi, ki = loop_at_input(A, B, K, actuator)
        stable = lambda g: np.linalg.eigvals(Ai - g * np.outer(bi, ki)).real.max() < 0  # noqa: E731
        assert stable(1.0)
        for g in m.gain_margins:
            assert stable(g * (1.02 if g < 1 else 0.98)) and not stable(g * (0.98 if g < 1 else 1.02))


def test_bad_designs_are_refused_by_name():
    with pytest.raises(SettingsError, match=r"K \(2, 8\)"):
        input_margins(A, B, np.zeros((2, 7)))
    with pytest.raises(SettingsError, match="finite"):
        input_margins(A, B, np.full((2, 8), np.nan))


def test_an_lqr_design_keeps_the_return_difference_at_least_one():
    # Kalman's inequality for LQR state feedback: |1 + L(j w)| >= 1 at every frequency, so at least
    # 60 deg of phase margin and a gain margin of at least 1/2 (a reduction) and infinity
    for m in input_margins(A, B, DESIGNS["lqr"]):
        assert m.stability_margin >= 1 - 1e-9
        assert abs(m.phase_margin_deg) >= 60 - 1e-6 and all(g <= 0.5 + 1e-9 or g >= 2 for g in m.gain_margins)


def test_gains_margins_prints_the_librarys_numbers_and_writes_the_figure(tmp_path, capsys):
    import json

    from sipfbm.cli.commands import main

    fig = tmp_path / "margins.png"
    assert main(["gains", "--margins", "--margins-figure", str(fig), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ours = input_margins(A, B, sipfbm.PAPER_K)
    assert [m["phase_margin_deg"] for m in out["loops"]["paper"]] == [m.phase_margin_deg for m in ours]
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["gains", "--margins-figure", str(tmp_path)]) == 2  # a directory is not replaced
    assert capsys.readouterr().err.count("\n") == 1
