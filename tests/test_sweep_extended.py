"""The sweep on a rig with model extensions: each run is the simulator's run of that rig, Table 1's rig is untouched."""

import json
import math

import numpy as np
import pytest

import sipfbm
from sipfbm.engine import lockstep as _lockstep
from sipfbm.sim import sweep as sw
from sipfbm.cli.commands import main
from sipfbm.core.stops import FALL_LIMIT, SINGULARITY_LIMIT, StopCode
from sipfbm.sim.trajectory import SETTLING_BAND

PAPER = sipfbm.LQRController(sipfbm.PAPER_K)
#: An identified rig: every kind of extension (viscous and Coulomb friction, rotors, the actuator lag).
RIG = sipfbm.Parameters(b_q1=0.004, b_q2=0.006, b_phi=2e-4, b_theta=1e-4, Fc_q1=0.002, Fc_q2=0.003,
                        Fc_phi=1e-4, Jr1=0.0008, Jr2=0.0012, T_act=0.004)
_WORD = {c.word: int(c) for c in StopCode}


def _records(result):
    return {name: getattr(result, name) for name in ("code", "t_end", "settling_time", "peak_tilt", "peak_torque")}


def test_each_extended_sweep_run_is_the_simulators_run_of_that_rig():
    model = sipfbm.SIPFBM(RIG)
    z0s = sw.random_tilts(8, math.radians(12.0), seed=5)  # some balance, some fall
    result = sw.sweep(model, PAPER, z0s, t_final=1.5, dt=1e-3, workers=2)
    words = []
    for i, z0 in enumerate(z0s):
        run = sipfbm.simulate(model, PAPER, z0, 1.5, 1e-3, method="fast")
        words.append(run.status)
        assert result.code[i] == _WORD[run.status], (i, run.status)
        assert result.t_end[i] == pytest.approx(run.t[-1], abs=1e-12)
        np.testing.assert_allclose(result.peak_tilt[i], run.tilt.max(), rtol=1e-12)
        np.testing.assert_allclose(result.peak_torque[i], np.abs(run.tau[:len(run.t) - 1]).max(), rtol=1e-12)
        if run.status == "completed":
            settle = run.settling_time()
            assert (settle is None and np.isnan(result.settling_time[i])) or \
                result.settling_time[i] == pytest.approx(settle, abs=1e-12)
    assert "completed" in words and len(set(words)) > 1, words  # both outcomes compared


def test_the_extended_lanes_with_every_extension_zero_are_table_1s_lanes():
    """sweep_linear_ext of a zero x (no friction, no rotor, no lag) gives sweep_linear's records to round-off."""
    model = sipfbm.SIPFBM()
    z0s = sw.random_tilts(40, math.radians(14.0), seed=2)
    x = np.zeros(16)
    x[15] = sipfbm.Parameters().v_s
    n = 800
    table, ext = ({k: np.zeros(40, t) for k, t in (("code", np.int64), ("done", np.int64), ("peak_tilt", float),
                                                  ("peak_tau", float), ("last_out", np.int64))} for _ in range(2))
    _lockstep.sweep_linear(z0s, model.parameter_array, model.branch, 1e-3, n, PAPER.K, PAPER.z_eq, PAPER.tau_limit, FALL_LIMIT,
                           SINGULARITY_LIMIT, SETTLING_BAND, *table.values())
    _lockstep.sweep_linear_ext(z0s, model.parameter_array, x, model.branch, 1e-3, n, (PAPER.K, PAPER.z_eq, PAPER.tau_limit),
                               (FALL_LIMIT, SINGULARITY_LIMIT, SETTLING_BAND), tuple(ext.values()))
    ok = table["code"] == 0
    assert ok.any() and (~ok).any()
    np.testing.assert_array_equal(ext["code"], table["code"])
    np.testing.assert_array_equal(ext["done"], table["done"])
    np.testing.assert_array_equal(ext["last_out"][ok], table["last_out"][ok])
    np.testing.assert_allclose(ext["peak_tilt"], table["peak_tilt"], rtol=1e-12)
    np.testing.assert_allclose(ext["peak_tau"][ok], table["peak_tau"][ok], rtol=1e-12)


def test_table_1s_rig_runs_table_1s_kernel_and_zero_extensions_are_table_1(monkeypatch):
    z0s = sw.random_tilts(6, math.radians(20.0), seed=1)
    default = sw.sweep(sipfbm.SIPFBM(), PAPER, z0s, t_final=1.0, dt=1e-3, workers=1)

    def refuse(*args):
        raise AssertionError("Table 1's rig ran the extended kernel")

    monkeypatch.setattr(_lockstep, "sweep_linear_ext", refuse)
    zeros = sipfbm.Parameters(b_q1=0.0, Fc_q2=0.0, Jr1=0.0, T_act=0.0)
    again = sw.sweep(sipfbm.SIPFBM(zeros), PAPER, z0s, t_final=1.0, dt=1e-3, workers=1)
    for name, value in _records(default).items():
        np.testing.assert_array_equal(getattr(again, name), value)
    # ... and those records are the simulator's Table 1 runs
    for i, z0 in enumerate(z0s):
        run = sipfbm.simulate(sipfbm.SIPFBM(), PAPER, z0, 1.0, 1e-3)
        assert default.code[i] == _WORD[run.status]
        np.testing.assert_allclose(default.peak_tilt[i], run.tilt.max(), rtol=1e-12)


@pytest.mark.parametrize("field", ["b_q1", "Jr1", "T_act"])
def test_each_extension_changes_the_sweeps_results(field):
    level = {"b_q1": 0.05, "Jr1": 0.005, "T_act": 0.02}[field]
    z0s = sw.random_tilts(4, math.radians(3.0), seed=4)
    nominal = sw.sweep(sipfbm.SIPFBM(), PAPER, z0s, t_final=3.0, dt=1e-3, workers=1)
    rig = sw.sweep(sipfbm.SIPFBM(sipfbm.Parameters(**{field: level})), PAPER, z0s, t_final=3.0, dt=1e-3,
                   workers=1)
    assert np.all(rig.balanced) and np.all(nominal.balanced)
    assert np.all(np.abs(rig.settling_time - nominal.settling_time) >= 1e-3), field  # a sample or more apart


def test_the_sweep_command_runs_a_rig_file(tmp_path, capsys):
    path = tmp_path / "rig.toml"
    RIG.save_toml(path)
    args = ["sweep", "--runs", "4", "--t-final", "2", "--max-tilt-deg", "2", "--json"]
    assert main(args + ["--params", str(path)]) == 0
    rig = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    table = json.loads(capsys.readouterr().out)
    assert rig["runs"] == table["runs"] == 4 and rig["balanced"] == 4
    assert rig["peak_torque_max_Nm"] != table["peak_torque_max_Nm"]  # the rig's file was used
    expect = sw.sweep(sipfbm.SIPFBM(RIG), PAPER, sw.random_tilts(4, math.radians(2.0), 0), 2.0, 1e-3)
    assert rig["peak_torque_max_Nm"] == expect.summary()["peak_torque_max_Nm"]
