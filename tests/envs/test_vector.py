"""The native vector env: the same trajectories as N single environments (SyncVectorEnv), autoreset included."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode  # noqa: E402

import sipfbm  # noqa: E402
from sipfbm import Knock, Sensors, SettingsError, StateError  # noqa: E402
from sipfbm.envs import BalanceEnv, BalanceVectorEnv  # noqa: E402

NOISY = Sensors(counts_per_rev=(4096,) * 4, noise_std=(1e-3,) * 4, velocity="filtered")


def run(vec, seed, actions, options=None):
    """Stack of (obs, reward, terminated, truncated) of a run with the given actions, and the infos."""
    obs, _ = vec.reset(seed=seed, options=options)
    rows, infos = [(obs, np.zeros(vec.num_envs), np.zeros(vec.num_envs, bool), np.zeros(vec.num_envs, bool))], []
    for a in actions:
        obs, r, term, trunc, info = vec.step(a)
        rows.append((obs, r, term, trunc))
        infos.append(info)
    return [np.array(x) for x in zip(*rows)], infos


def assert_same(a, b):
    np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(a[3], b[3])


NOMINAL = sipfbm.Parameters()
RANGES = {"mp": (0.5 * NOMINAL.mp, 1.5 * NOMINAL.mp), "lcp": (0.8 * NOMINAL.lcp, 1.2 * NOMINAL.lcp),
          "L": (0.95 * NOMINAL.L, 1.05 * NOMINAL.L), "I2": (0.5 * NOMINAL.I2, 2.0 * NOMINAL.I2)}
KNOCKS = [Knock(t=0.015, duration=0.012, force=(1.5, -2.0)).to_dict()]


@pytest.mark.parametrize("kwargs, options", [
    ({"init_tilt": 0.3, "time_limit": 0.3}, None),
    ({"sensors": NOISY, "control_dt": 0.002, "init_tilt": 0.3, "time_limit": 0.2, "delay": 1}, None),
    ({"init_tilt": 0.3, "time_limit": 0.3, "randomize": RANGES}, None),
    ({"sensors": NOISY, "init_tilt": 0.3, "time_limit": 0.2, "delay": 1}, {"knocks": KNOCKS, "randomize": RANGES}),
    ({"sensors": NOISY, "init_tilt": 0.3, "time_limit": 0.2}, {"knocks": KNOCKS, "z0": sipfbm.PAPER_EQUILIBRIUM}),
])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_same_trajectories_as_single_envs_with_the_same_seeds(kwargs, options, mode):
    n, steps = 37, 120  # more than a block of lanes, not a multiple; episodes end by falls and by the time limit
    actions = np.random.default_rng(2).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    native = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, **kwargs)
    sync = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kwargs)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    (a, ia), (b, ib) = run(native, 11, actions, options), run(sync, 11, actions, options)
    assert a[2].any() and a[3].any()  # both kinds of end, hence autoresets, happened
    assert_same(a, b)
    if mode == AutoresetMode.SAME_STEP:
        ends = [k for k, info in enumerate(ib) if "final_obs" in info]
        assert ends and ends == [k for k, info in enumerate(ia) if "final_obs" in info]
        for k in ends:
            np.testing.assert_array_equal(ia[k]["_final_obs"], ib[k]["_final_obs"])
            for i in np.flatnonzero(ib[k]["_final_obs"]):
                np.testing.assert_allclose(ia[k]["final_obs"][i], ib[k]["final_obs"][i], rtol=1e-6, atol=1e-6)
                assert ia[k]["final_info"]["t"][i] == pytest.approx(ib[k]["final_info"]["t"][i])


def test_each_copy_draws_its_own_rig_at_each_reset():
    vec = BalanceVectorEnv(num_envs=5, randomize=RANGES, init_tilt=0.3, time_limit=0.05)
    vec.reset(seed=3)
    first = vec._P.copy()
    assert len({tuple(row) for row in first}) == 5
    singles = [BalanceEnv(randomize=RANGES, init_tilt=0.3, time_limit=0.05) for _ in range(5)]
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
        np.testing.assert_array_equal(first[i], env.params.as_array())
    for _ in range(6):  # the time limit ends every episode on step 5: step 6 autoresets them all
        vec.step(np.zeros((5, 2), np.float32))
    assert not np.any(np.all(vec._P == first, axis=1))
    lo = np.array([RANGES[k][0] for k in RANGES])
    hi = np.array([RANGES[k][1] for k in RANGES])
    cols = [sipfbm.core.params.PARAM_NAMES.index(k) for k in RANGES]
    assert np.all((vec._P[:, cols] >= lo) & (vec._P[:, cols] <= hi))


def test_a_knock_pushes_every_copy_in_the_episode_of_the_reset_only():
    kw = {"init_tilt": 0.0, "time_limit": 0.05}
    calm = BalanceVectorEnv(num_envs=3, **kw)
    hit = BalanceVectorEnv(num_envs=3, **kw)
    a, _ = run(calm, 0, np.zeros((12, 3, 2), np.float32))
    b, _ = run(hit, 0, np.zeros((12, 3, 2), np.float32), {"knocks": KNOCKS})
    np.testing.assert_array_equal(a[0][:2], b[0][:2])  # before the knock
    assert np.all(np.abs(b[0][5] - a[0][5]).max(axis=1) > 1e-3)  # every copy pushed
    np.testing.assert_array_equal(a[0][7:], b[0][7:])  # step 6 autoreset them: the next episode is calm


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
    with pytest.raises(SettingsError, match="knock"):
        vec.reset(options={"knocks": 3})
    with pytest.raises(SettingsError, match="same point"):
        vec.reset(options={"knocks": [Knock(0.0, 0.01, (1, 0), arm=0.1), Knock(0.1, 0.01, (1, 0), arm=0.2)]})
    with pytest.raises(SettingsError, match="randomize"):
        BalanceVectorEnv(num_envs=2, randomize={"mp": (-0.1, 0.2)})
    with pytest.raises(SettingsError, match="randomize"):
        vec.reset(options={"randomize": {"L": (0.1, 0.2), "lc1": (0.05, 0.15)}})  # lc1 > L inside the box
    with pytest.raises(SettingsError, match="z0"):
        vec.reset(options={"z0": [np.nan] * 8})
    with pytest.raises(SettingsError, match="autoreset_mode"):
        BalanceVectorEnv(num_envs=2, autoreset_mode="Disabled")
    with pytest.raises(SettingsError, match="seed"):
        vec.reset(seed=[1, 2])
    with pytest.raises(SettingsError, match="reset"):
        BalanceVectorEnv(num_envs=3).step(np.zeros((3, 2), np.float32))
    obs, *_ = vec.step(np.zeros((3, 2), np.float32))  # the env still works after refused input
    assert np.all(np.isfinite(obs))
    with pytest.raises(SettingsError, match="num_envs"):
        BalanceVectorEnv(num_envs=0)
