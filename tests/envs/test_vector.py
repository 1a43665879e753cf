"""The native vector env: the same trajectories as N single environments (SyncVectorEnv), autoreset included."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode  # noqa: E402

from sipfbm import Sensors, SettingsError, StateError  # noqa: E402
from sipfbm.envs import BalanceVectorEnv  # noqa: E402

NOISY = Sensors(counts_per_rev=(4096,) * 4, noise_std=(1e-3,) * 4, velocity="filtered")


def run(vec, seed, actions):
    """Stack of (obs, reward, terminated, truncated) of a run with the given actions."""
    obs, _ = vec.reset(seed=seed)
    rows = [(obs, np.zeros(vec.num_envs), np.zeros(vec.num_envs, bool), np.zeros(vec.num_envs, bool))]
    for a in actions:
        obs, r, term, trunc, _ = vec.step(a)
        rows.append((obs, r, term, trunc))
    return [np.array(x) for x in zip(*rows)]


@pytest.mark.parametrize("kwargs", [{"init_tilt": 0.3, "time_limit": 0.3},
                                    {"sensors": NOISY, "control_dt": 0.002, "init_tilt": 0.3, "time_limit": 0.2,
                                     "delay": 1}])
def test_same_trajectories_as_single_envs_with_the_same_seeds(kwargs):
    n, steps = 37, 120  # more than a block of lanes, not a multiple; episodes end by falls and by the time limit
    actions = np.random.default_rng(2).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    native = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    a, b = run(native, 11, actions), run(sync, 11, actions)
    assert a[2].any() and a[3].any()  # both kinds of end, hence autoresets, happened
    np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(a[3], b[3])


def test_spaces_and_checker_style_contract():
    vec = BalanceVectorEnv(num_envs=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs, info = vec.reset(seed=0)
        assert obs.dtype == np.float32 and obs in vec.observation_space
        obs, r, term, trunc, info = vec.step(vec.action_space.sample())
    assert obs in vec.observation_space and r.shape == term.shape == trunc.shape == (4,)
    assert set(info) == {"t", "_t", "stop", "_stop"}


def test_bad_input_is_refused():
    vec = BalanceVectorEnv(num_envs=3)
    vec.reset(seed=0)
    for bad in (np.zeros((2, 2), np.float32), np.zeros((3, 2), np.int32), np.full((3, 2), np.nan)):
        with pytest.raises(StateError, match="action"):
            vec.step(bad)
    with pytest.raises(SettingsError, match="unknown reset option"):
        vec.reset(options={"foo": 1})
    with pytest.raises(SettingsError, match="knocks"):
        vec.reset(options={"knocks": []})
    with pytest.raises(SettingsError, match="randomize"):
        BalanceVectorEnv(num_envs=2, randomize={"mp": (0.1, 0.2)})
    with pytest.raises(SettingsError, match="num_envs"):
        BalanceVectorEnv(num_envs=0)
