"""An environment's options: an unknown one, or too many copies, is a SettingsError naming it."""

import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the environments need the [rl] extra (Gymnasium)")

import sipfbm.envs  # noqa: E402,F401 - registers the environments
from sipfbm import SettingsError  # noqa: E402
from sipfbm.envs.vector import MAX_NUM_ENVS  # noqa: E402


@pytest.mark.parametrize("make", [
    lambda: gymnasium.make("sipfbm/Balance-v0", foo=1),
    lambda: gymnasium.make("sipfbm/Track-v0", foo=1),
    lambda: gymnasium.make_vec("sipfbm/Balance-v0", num_envs=2, vectorization_mode="vector_entry_point", foo=1),
])
def test_an_unknown_option_is_named_with_the_known_ones(make):
    with pytest.raises(SettingsError, match=r"unknown option 'foo' \(the options are: scenario, .*control_dt"):
        make()


@pytest.mark.parametrize("n", [0, MAX_NUM_ENVS + 1, 10**8, 10**30])
def test_a_number_of_copies_out_of_range_is_refused_before_anything_is_allocated(n):
    with pytest.raises(SettingsError, match="num_envs must be an integer from 1 to"):
        gymnasium.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point")


@pytest.mark.parametrize("bad", [42, {"b_q1": 0.1}, b"rig.toml", "no/such/rig.toml", ["rig.toml"]])
@pytest.mark.parametrize("make", [
    lambda bad: gymnasium.make("sipfbm/Balance-v0", params=bad),
    lambda bad: gymnasium.make("sipfbm/Track-v0", params=bad),
    lambda bad: gymnasium.make_vec("sipfbm/Balance-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                   params=bad),
])
def test_params_neither_a_parameters_nor_a_valid_file_is_a_settings_error_naming_it(make, bad):
    with pytest.raises(SettingsError, match="params") as info:
        make(bad)
    assert info.value.settings == ("params",)
