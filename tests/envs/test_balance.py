"""sipfbm/Balance-v0: Gymnasium's checker, seeding, bad input, options, randomization, physics."""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import sipfbm  # noqa: E402
from sipfbm import Knock, Sensors, SettingsError, StateError
from sipfbm.core import state as S  # noqa: E402
from sipfbm.envs import BalanceEnv  # noqa: E402
from sipfbm.envs import config as C  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

NOISY = Sensors(counts_per_rev=(4096,) * 4, noise_std=(1e-3,) * 4, velocity="filtered")


def rollout(env, seed, n, actions=None, options=None):
    """Observations and rewards of ``n`` steps from ``reset(seed)``."""
    obs, _ = env.reset(seed=seed, options=options)
    out, rewards = [obs], []
    for k in range(n):
        a = np.zeros(2, np.float32) if actions is None else actions[k]
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize("kwargs", [{}, {"sensors": NOISY, "control_dt": 0.001}])
def test_check_env_passes_without_warnings(kwargs):
    env = gym.make("sipfbm/Balance-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_importing_sipfbm_does_not_import_gymnasium():
    code = "import sys, sipfbm; assert 'gymnasium' not in sys.modules; import sipfbm.envs; assert 'gymnasium' in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_without_gymnasium_the_error_names_the_extra():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "try:\n    import sipfbm.envs\nexcept ImportError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert "pip install 'sipfbm[rl]'" in out


def test_same_seed_same_trajectory_with_noise():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (50, 2)).astype(np.float32)
    a = rollout(BalanceEnv(sensors=NOISY), 7, 50, actions)
    b = rollout(BalanceEnv(sensors=NOISY), 7, 50, actions)
    c = rollout(BalanceEnv(sensors=NOISY), 8, 50, actions)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], c[0][0])


def test_ideal_observation_is_the_state_and_physics_is_the_kernel():
    env = BalanceEnv(control_dt=0.005, physics_dt=0.0005)
    env.reset(seed=3)
    z0 = env.state
    tau = np.array([0.3, -0.2])
    obs, *_ = env.step((tau / env.config.torque_limit).astype(np.float32))
    np.testing.assert_array_equal(obs, env.state.astype(np.float32))
    from sipfbm.engine import kernels as _kernels

    out, st = z0[None].copy(), np.zeros(1, np.int64)
    _kernels.dynamics_rows(z0[None], tau[None], np.zeros((1, 3)), 0.0, env.params.as_array(), 1, 0.0005, 10, out,
                           st, _kernels.new_work())
    np.testing.assert_allclose(env.state, out[0], rtol=1e-6, atol=1e-7)  # float32 actions


@pytest.mark.parametrize("bad", [np.zeros(3, np.float32), np.zeros((1, 2), np.float32), np.zeros(2, np.int64),
                                 np.array([np.nan, 0.0]), np.array([0.0, np.inf]), "up"])
def test_bad_actions_are_refused_and_leave_the_state(bad):
    env = BalanceEnv()
    env.reset(seed=0)
    z = env.state
    with pytest.raises(StateError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.state, z)
    obs, *_ = env.step(np.zeros(2, np.float32))
    assert np.all(np.isfinite(obs))


def test_large_actions_saturate():
    a, b = BalanceEnv(), BalanceEnv()
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.step(np.array([5.0, -9.0]))[0], b.step(np.array([1.0, -1.0]))[0])


def test_unknown_options_and_bad_settings_are_refused():
    env = BalanceEnv()
    with pytest.raises(SettingsError, match="unknown reset option"):
        env.reset(options={"tilt": 0.1})
    with pytest.raises(SettingsError, match="control_dt"):
        BalanceEnv(control_dt=0.0005)
    with pytest.raises(SettingsError, match="physics_dt"):
        BalanceEnv(physics_dt=0.002)
    with pytest.raises(SettingsError, match="multiple"):
        BalanceEnv(control_dt=0.001, physics_dt=0.0003)
    with pytest.raises(SettingsError, match="z0"):
        env.reset(options={"z0": [0.0] * 7})


@pytest.mark.parametrize("ranges", [{"m1": (-1.0, 1.0)}, {"nope": (1, 2)}, {"m1": (2.0, 1.0)},
                                    {"m1": (0.1, math.nan)}, {"m1": 0.3}, [("m1", (0.1, 0.2))],
                                    {"L": (0.1, 0.2), "lc1": (0.05, 0.15)}])  # valid at both ends, lc1 > L inside
def test_randomization_that_makes_an_invalid_rig_is_refused(ranges):
    with pytest.raises(SettingsError, match="randomize"):
        BalanceEnv(randomize=ranges)
    with pytest.raises(SettingsError, match="randomize"):
        BalanceEnv().reset(options={"randomize": ranges})


def test_randomization_is_sampled_from_the_seeded_generator():
    nominal = sipfbm.Parameters()
    ranges = {"mp": (0.5 * nominal.mp, 1.5 * nominal.mp), "lcp": (0.9 * nominal.lcp, 1.1 * nominal.lcp)}
    env = BalanceEnv(randomize=ranges)
    env.reset(seed=4)
    first = env.params
    env.reset(seed=4)
    assert env.params == first
    env.reset()
    assert env.params != first
    for name, (lo, hi) in ranges.items():
        assert lo <= getattr(first, name) <= hi


def test_a_knock_pushes_the_pendulum():
    knock = Knock(t=0.02, duration=0.005, force=(0.0, 2.0))
    calm, _ = rollout(BalanceEnv(), 0, 10, options={"z0": S.PAPER_EQUILIBRIUM})
    hit, _ = rollout(BalanceEnv(), 0, 10, options={"z0": S.PAPER_EQUILIBRIUM, "knocks": [knock.to_dict()]})
    np.testing.assert_array_equal(calm[:3], hit[:3])
    assert np.max(np.abs(hit[-1] - calm[-1])) > 1e-3
    with pytest.raises(SettingsError, match="knock"):
        BalanceEnv().reset(options={"knocks": 3})


def test_a_fall_terminates_with_a_finite_reward_and_observation():
    env = BalanceEnv(init_tilt=math.radians(20))
    env.reset(seed=0)
    for _ in range(500):
        obs, r, term, trunc, info = env.step(np.array([1.0, -1.0], np.float32))
        assert np.all(np.isfinite(obs)) and 0.0 <= r <= 1.0
        if term:
            break
    assert term and not trunc and info["stop"] in ("fell", "singular", "unreachable")
    with pytest.raises(SettingsError, match="reset"):
        env.step(np.zeros(2, np.float32))


def test_truncated_at_the_time_limit():
    env = BalanceEnv(time_limit=0.05, init_tilt=0.0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


def test_reward_is_one_at_the_equilibrium_and_zero_at_the_fall_limit():
    cfg = C.EnvConfig()
    z = np.array(S.PAPER_EQUILIBRIUM)
    assert C.reward(cfg, z, np.zeros(2)) == 1.0
    z[S.PHI] = cfg.fall_limit
    assert C.reward(cfg, z, np.zeros(2)) == pytest.approx(0.0)
    assert C.reward(cfg, np.full(8, np.nan), np.zeros(2)) == 0.0


def test_scenario_sensors_and_limits():
    env = BalanceEnv(scenario="paper-experiment", sensors="scenario")
    sc = sipfbm.scenario.spec.load("paper-experiment")
    assert env.config.sensors == sc.sensors and env.config.fall_limit == sc.fall_limit
    with pytest.raises(SettingsError, match="scenario"):
        BalanceEnv(sensors="scenario")


def test_render_rgb_array():
    env = BalanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    try:
        img = env.render()
    except gym.error.DependencyNotInstalled as exc:
        assert "sipfbm[viz]" in str(exc)
        return
    finally:
        env.close()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("sipfbm/Balance-v0", render_mode="rgb_array").unwrapped)  # with its render check


def test_render_without_the_viz_packages_names_the_extra(monkeypatch):
    import sipfbm.viz.render as render

    def missing(*args, **kwargs):
        raise ImportError("No module named 'mujoco'")

    monkeypatch.setattr(render, "RigRenderer", missing)
    env = BalanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"pip install 'sipfbm\[viz\]'"):
        env.render()
    with pytest.raises(SettingsError, match="render_mode"):
        BalanceEnv(render_mode="human")


def test_a_delay_of_one_period_applies_the_previous_action():
    acts = np.random.default_rng(3).uniform(-1, 1, (20, 2)).astype(np.float32)
    late = rollout(BalanceEnv(delay=1), 2, 20, acts)
    now = rollout(BalanceEnv(delay=0), 2, 20, np.concatenate([np.zeros((1, 2), np.float32), acts[:-1]]))
    np.testing.assert_array_equal(late[0], now[0])
    assert BalanceEnv(scenario="paper-experiment", sensors="scenario").config.delay == 1
    assert BalanceEnv(scenario="paper-experiment").config.delay == 0
    with pytest.raises(SettingsError, match="delay"):
        BalanceEnv(delay=2)
