"""Parameters: Table 1 defaults, TOML round trip, and invalid values named."""

import math

import pytest

from sipfbm import ParameterError, Parameters
from sipfbm.core.params import PARAM_NAMES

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


# ------------------------------------------------------------------ the model extensions
def test_extensions_default_to_zero_and_table_1_files_are_unchanged():
    from sipfbm.core.params import EXTENSION_NAMES

    p = Parameters()
    assert all(getattr(p, n) == 0.0 for n in EXTENSION_NAMES) and p.v_s == 0.05
    assert not p.extended and p.extensions_set() == ()
    assert p.extensions() == (0.0,) * len(EXTENSION_NAMES) + (0.05,)
    names = [line.split(" = ")[0] for line in p.to_toml().splitlines()[1:]]
    assert names == list(PARAM_NAMES)  # a Table-1 file holds Table 1's fields only


def test_extension_names_follow_the_state_and_the_regressor():
    from sipfbm.core import state as S
    from sipfbm.identification.regressor import standard_names
    from sipfbm.core.params import COULOMB_NAMES, ROTOR_NAMES, VISCOUS_NAMES

    assert VISCOUS_NAMES == tuple("b_" + n for n in S.RHO_NAMES)
    assert COULOMB_NAMES == tuple("Fc_" + n for n in S.RHO_NAMES)
    assert set(VISCOUS_NAMES + COULOMB_NAMES + ROTOR_NAMES) <= set(standard_names())


def test_extensions_round_trip_through_toml(tmp_path):
    p = Parameters(b_q1=3e-3, Fc_phi=5e-4, Jr2=3e-4, T_act=0.002, v_s=0.1)
    assert p.extended and p.extensions_set() == ("b_q1", "Fc_phi", "Jr2", "T_act")
    path = tmp_path / "rig.toml"
    p.save_toml(path)
    assert Parameters.from_toml(path) == p
    x = p.extensions()
    assert len(x) == 16 and x[0] == 3e-3 and x[8] == 5e-4 and x[13] == 3e-4 and x[14] == 0.002 and x[15] == 0.1


@pytest.mark.parametrize("field, value, words", [
    ("b_q1", -1e-3, "must be >= 0"), ("Fc_beta2", math.nan, "finite"), ("Jr1", -1.0, "must be >= 0"),
    ("T_act", math.inf, "finite"), ("v_s", 0.0, "positive"), ("b_phi", 1e9, "implausibly large"),
])
def test_invalid_extensions_are_named(field, value, words, tmp_path):
    with pytest.raises(ParameterError, match=words) as info:
        Parameters(**{field: value})
    assert field in str(info.value)
    path = tmp_path / "rig.toml"
    path.write_text(f"{field} = {value!r}\n".replace("nan", "nan").replace("inf", "inf"))
    with pytest.raises(ParameterError, match=field):
        Parameters.from_toml(path)


def test_a_path_without_the_extensions_refuses_them_by_name():
    p = Parameters(Jr1=1e-4)
    p.require_table_model("the lockstep lanes", allow=("Jr1",))
    with pytest.raises(ParameterError, match="'Jr1'.*the lockstep lanes do not model rotor inertia") as info:
        p.require_table_model("the lockstep lanes")
    assert info.value.names == ("Jr1",)


def test_cli_refuses_a_bad_extension_in_a_parameter_file(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "rig.toml"
    path.write_text("b_q2 = -0.01\n")
    r = subprocess.run([sys.executable, "-m", "sipfbm.cli", "gains", "--params", str(path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "b_q2" in r.stderr and len(r.stderr.strip().splitlines()) == 1
