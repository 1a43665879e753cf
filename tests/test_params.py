"""Parameters: Table 1 defaults, TOML round trip, and invalid values named."""

import math

import pytest

from sipfbm import ParameterError, Parameters
from sipfbm.params import PARAM_NAMES

TABLE_1 = {
    "L": 0.127, "lc1": 0.047, "lc2": 0.069, "lc3": 0.062, "lc4": 0.045,
    "m1": 0.126, "m2": 0.08535, "m3": 0.063, "m4": 0.121,
    "I1": 0.0017, "I2": 0.00001, "I3": 0.00001, "I4": 0.0014,
    "lcp": 0.155, "mp": 0.125, "Ipx": 0.0017, "Ipz": 0.000003, "g": 9.81,
}


def test_defaults_are_table_1():
    p = Parameters()
    assert {name: getattr(p, name) for name in PARAM_NAMES} == TABLE_1


def test_parameters_are_frozen():
    with pytest.raises(AttributeError):
        Parameters().L = 1.0  # type: ignore[misc]


def test_as_array_follows_param_names():
    p = Parameters()
    assert list(p.as_array()) == [TABLE_1[n] for n in PARAM_NAMES]


def test_toml_round_trip(tmp_path):
    p = Parameters(mp=0.2, lcp=0.2)
    path = tmp_path / "rig.toml"
    p.save_toml(path)
    assert Parameters.from_toml(path) == p


def test_partial_toml_keeps_table_1_for_missing_fields(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("mp = 0.2\nIpx = 0.002\n")
    p = Parameters.from_toml(path)
    assert p.mp == 0.2 and p.Ipx == 0.002 and p.L == TABLE_1["L"]


def test_parameters_table_is_accepted(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[parameters]\nm1 = 0.5\n")
    assert Parameters.from_toml(path).m1 == 0.5


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("m2", 0.0, "positive"),
        ("mp", -0.1, "positive"),
        ("L", -1.0, "positive"),
        ("Ipz", 0.0, "positive"),
        ("lc1", 0.2, "outside its link"),
        ("m1", math.nan, "finite"),
        ("I3", math.inf, "finite"),
        ("lcp", "0.1", "number"),
        ("m3", True, "number"),
        ("g", -9.81, ">= 0"),
    ],
)
def test_invalid_value_names_the_field(field, value, words):
    with pytest.raises(ParameterError, match=field) as info:
        Parameters(**{field: value})
    assert words in str(info.value)


def test_unknown_key_in_toml_is_named(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("mp = 0.2\nmass_pendulum = 1\n")
    with pytest.raises(ParameterError, match="mass_pendulum"):
        Parameters.from_toml(path)


def test_wrong_type_in_toml_is_named(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text('lc2 = "long"\n')
    with pytest.raises(ParameterError, match="lc2"):
        Parameters.from_toml(path)


def test_malformed_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("mp = = 1\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        Parameters.from_toml(bad)
    with pytest.raises(ParameterError, match="cannot read"):
        Parameters.from_toml(tmp_path / "missing.toml")


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


@pytest.mark.parametrize("bad", [{"L": 0.2}, "rig.toml", 0.127, None.__class__])
def test_the_model_refuses_params_of_a_wrong_type_with_a_parameter_error(bad):
    from sipfbm import SIPFBM

    with pytest.raises(ParameterError, match=rf"'params' must be a sipfbm.Parameters, got {type(bad).__name__}"):
        SIPFBM(params=bad)
