"""The report of ``sipfbm identify`` is the library's: ``--json`` prints ``Identification.to_dict()``, the
plain output is ``Identification.report()``, ``-o`` writes ``Identification.to_toml()`` (the CLI only
parses options and prints).
"""

import json

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.cli.commands import main
from sipfbm.core.outputs import dumps
from sipfbm.core.params import Parameters
from sipfbm.scenario.excitation import ExcitationSpec, Excited

P0 = Parameters()
#: The rig: Table 1 with heavier five-bar links and viscous friction at q1.
RIG = P0.replace(I1=P0.I1 * 1.25, I2=P0.I2 * 1.25, I3=P0.I3 * 1.25, I4=P0.I4 * 1.25, b_q1=0.002)
#: The keys of ``to_dict()`` in their order, then those only there when given.
KEYS = ["base_parameters", "condition_number", "identifiable_alone", "fields_alone", "fixed", "samples",
        "row_rms_Nm", "validation", "actuator_lag_s", "encoder_offsets_rad"]
OPTIONAL = ["figure", "parameter_file"]


@pytest.fixture(scope="module")
def csv_log(tmp_path_factory):
    model = sipfbm.SIPFBM(RIG)
    ctrl = Excited(sipfbm.LQRController(sipfbm.lqr(*model.linearize()).K),
                   ExcitationSpec(amplitude=0.05, band=(0.2, 6.0), period=10.0, seed=1, phases="random"))
    traj = sipfbm.simulate(model, ctrl, sipfbm.core.state.PAPER_EQUILIBRIUM.copy(), 10.0, 1e-3)
    assert traj.status == "completed"
    path = tmp_path_factory.mktemp("report") / "log.csv"
    traj.to_csv(path)
    return path


def _library(path, **options):
    """What the CLI does with one log: fit its first 75 %, validate on the rest."""
    first, val = idn.read_logs([str(path)], P0)[0].split(0.75)
    result = idn.identify([first], P0, eps=P0.v_s, **options)
    return result, result.validate(val), first.name


def _cli(capsys, *args):
    code = main(["identify", *map(str, args)])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_json_is_to_dict_and_the_file_is_to_toml(capsys, csv_log, tmp_path):
    rig = tmp_path / "rig.toml"
    printed = json.loads(_cli(capsys, csv_log, "--friction", "viscous", "--lag", "fit", "--fit-offsets",
                              "-o", rig, "--json"))
    result, validation, source = _library(csv_log, friction="viscous", lag="fit", offsets=True)
    report = result.to_dict(validation=validation, parameter_file=str(rig))
    assert list(report) == KEYS + ["parameter_file"]
    assert printed == json.loads(dumps(report))
    # the lag and the offsets were fitted: their entries are filled, not None
    assert report["actuator_lag_s"]["fitted"] and report["actuator_lag_s"]["stderr"] is not None
    assert set(report["encoder_offsets_rad"]) == {"phi", "theta", "stderr"}
    assert [row["name"] for row in report["base_parameters"]] == list(result.base.names)
    assert report["validation"]["log"] == f"{csv_log} (last 25%)" and min(report["validation"]["r2"]) > 0.99
    assert rig.read_text(encoding="utf-8") == result.to_toml(sources=[source])
    assert Parameters.from_toml(rig).b_q1 == pytest.approx(RIG.b_q1, rel=1e-6)


def test_plain_output_is_report_and_to_dict_keys(capsys, csv_log):
    printed = _cli(capsys, csv_log, "--friction", "none")
    result, validation, _ = _library(csv_log, friction="none")
    lines = result.report(validation=validation)
    assert printed == "\n".join(lines) + "\n"
    assert lines[0].startswith("base parameter") and lines[-1].startswith("validation        ")
    assert len(lines) == 1 + len(result.base.names) + 3       # the table, condition, alone, validation
    report = result.to_dict()
    assert list(report) == KEYS and report["validation"] is None and report["encoder_offsets_rad"] is None
    assert report["actuator_lag_s"] == {"value": P0.T_act, "fitted": False, "stderr": None}
    assert list(result.to_dict(figure="f.png", parameter_file="p.toml"))[-2:] == OPTIONAL
    assert np.allclose(report["row_rms_Nm"], result.row_rms) and report["samples"] == result.n_samples
