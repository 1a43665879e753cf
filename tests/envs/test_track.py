"""sipfbm/Track-v0: Gymnasium's checker, seeding, the reference in the observation, the reward."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from sipfbm import SettingsError
from sipfbm.model import kinematics
from sipfbm.core import state as S  # noqa: E402
from sipfbm.envs import TrackEnv  # noqa: E402
from sipfbm.tracking.references import Hold  # noqa: E402


def test_check_env_passes_without_warnings():
    env = gym.make("sipfbm/Track-v0", control_dt=0.005)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_starts_at_the_reference_and_observes_it():
    env = TrackEnv()
    obs, _ = env.reset(seed=1)
    r0 = env.reference.evaluate(0.0)
    p = kinematics.direct(env.state[S.Q1], env.state[S.Q2], env.params)
    np.testing.assert_allclose(p, r0.position, atol=1e-12)
    np.testing.assert_allclose(obs[S.N_STATE:], np.concatenate([r0.position, r0.velocity]), atol=1e-7)
    assert env.config.time_limit == pytest.approx(env.reference.end + 1.0)


def test_same_seed_same_run_and_reward_is_one_on_the_reference_at_rest():
    a, b = TrackEnv(), TrackEnv()
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    act = np.array([0.2, -0.1], np.float32)
    np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    env = TrackEnv(reference=Hold((0.127, 0.127)), init_tilt=0.0)
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(2, np.float32))
    assert r == pytest.approx(1.0, abs=1e-9)


def test_bad_references_are_refused():
    with pytest.raises(SettingsError, match="reference"):
        TrackEnv(reference="circle")
    with pytest.raises(SettingsError, match="reference"):
        TrackEnv(scenario="paper-simulation")
