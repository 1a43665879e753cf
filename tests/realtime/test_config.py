"""RunConfig: one real-time run as data, checked once; the pieces it builds."""

import math

import pytest

import sipfbm
from sipfbm.scenario import spec as sc
from sipfbm.control.schedule import TrackingController
from sipfbm.core.errors import SettingsError
from sipfbm.realtime.config import RunConfig
from sipfbm.tracking.references import InfeasibleReferenceError


def test_a_tracking_scenario_runs_its_tracking_controller_and_records_its_reference():
    config = RunConfig(scenario=sc.load("track-circle"), period_s=1e-3, duration_s=1.0)
    controller = config.controller()
    assert isinstance(controller, TrackingController)
    described = config.description()
    assert described["reference"]["kind"] == "circle" and described["params"]["mp"] == sipfbm.Parameters().mp


def test_an_infeasible_reference_is_refused_before_the_plant(tmp_path):
    path = tmp_path / "far.toml"
    path.write_text('[reference]\nkind = "circle"\ncenter_mm = [127, 127]\nradius_mm = 88\nperiod = 4\n')
    # refused when the scenario is read (its start) or when the controller is built (the path), never later
    with pytest.raises((sc.ScenarioError, InfeasibleReferenceError)) as info:
        RunConfig(scenario=sc.load(path), duration_s=1.0).controller()
    assert "\n" not in str(info.value)


def test_a_scenario_without_reference_gets_the_named_gains():
    config = RunConfig(scenario=sc.load("paper-experiment"), gains="dlqr", duration_s=1.0)
    assert isinstance(config.controller(), sipfbm.LQRController) and config.description()["reference"] is None


@pytest.mark.parametrize("field, value, setting", [
    ("duration_s", -1.0, "duration_s"), ("period_s", 1e-9, "period_s"), ("tilt_limit", math.nan, "tilt_limit"),
    ("spin_s", 1e308, "spin_s"), ("loss", 1.0, "loss"), ("seed", -1, "seed"), ("plant", "x", "plant"),
    ("gains", "pid", "gains"), ("latency_s", 1e-3, "latency_s"), ("rt_priority", 100, "rt_priority"),
])
def test_each_bad_setting_is_named(field, value, setting):
    with pytest.raises(SettingsError) as info:
        RunConfig(scenario=sc.load("paper-experiment"), **{field: value})
    assert setting in info.value.settings
