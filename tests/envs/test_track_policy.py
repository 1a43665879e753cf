"""A policy of sipfbm/Track-v0 (12 observed numbers: state, then reference) as a controller in ``simulate``."""

import math

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import sipfbm  # noqa: E402
from sipfbm import SettingsError  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.control import MLPPolicy, PolicyController, save_mlp  # noqa: E402
from sipfbm.envs import TrackEnv  # noqa: E402
from sipfbm.tracking.references import Circle  # noqa: E402

LIMIT = 0.5
#: A linear map from the 12 observed numbers to actions: LQR on the state plus a feed of the reference.
W = np.zeros((2, 12))
W[:, :8] = -sipfbm.PAPER_K / LIMIT
W[:, 8:] = [[0.8, -0.3, 0.05, 0.02], [0.2, 0.6, -0.04, 0.03]]
B = (sipfbm.PAPER_K @ np.asarray(S.PAPER_EQUILIBRIUM, dtype=float)) / LIMIT


class SeenPolicy:
    """The linear map above, in Stable-Baselines3's ``predict`` form, keeping what it observed."""

    def __init__(self) -> None:
        self.seen = []

    def predict(self, obs, deterministic=True):
        self.seen.append(np.array(obs))
        return W @ np.asarray(obs, dtype=float) + B, None


def test_the_tracking_policy_in_simulate_is_the_policy_in_the_env():
    ref = Circle(center=(0.127, 0.127), radius=0.03, period=1.0, ramp=0.2)  # moving from t = 0
    env = TrackEnv(reference=ref, torque_limit=LIMIT, init_tilt=math.radians(2.0), time_limit=1.0)
    obs, _ = env.reset(seed=4)
    env_policy, states = SeenPolicy(), [env.state]
    for _ in range(60):
        obs, _, term, trunc, _ = env.step(env_policy.predict(obs)[0])
        states.append(env.state)
        assert not (term or trunc)
    env_policy.seen.append(obs)  # the observation after the last step (not acted on)
    wrapped_policy = SeenPolicy()
    ctrl = PolicyController.from_env(wrapped_policy, gym.make("sipfbm/Track-v0", reference=ref, torque_limit=LIMIT))
    assert ctrl.reference is ref and ctrl.obs_low.shape == (12,)
    traj = sipfbm.simulate(sipfbm.SIPFBM(), ctrl, states[0], 60 * env.config.control_dt, env.config.control_dt,
                           substeps=env.config.substeps)
    np.testing.assert_allclose(traj.z, np.array(states), rtol=0, atol=1e-12)  # two RK4 kernels: round-off
    got, want = np.array(wrapped_policy.seen), np.array(env_policy.seen[:len(wrapped_policy.seen)])
    assert got.shape[1] == 12 and got.dtype == np.float32 and len(got) >= 60
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)  # the same 12 numbers, float32 of the same states
    assert np.ptp(got[:, 8:10], axis=0).min() > 1e-3  # the reference moved: it was observed, not a constant


def test_a_saved_tracking_mlp_loads_and_needs_its_reference(tmp_path):
    path = save_mlp(tmp_path / "track.npz", [(W, B)], activation="identity", torque_limit=LIMIT,
                    obs_low=[-1.0] * 12, obs_high=[1.0] * 12, period=0.01)
    with pytest.raises(SettingsError, match="reference"):
        PolicyController.from_file(path)
    ref = Circle(center=(0.127, 0.127), radius=0.03, period=1.0, ramp=0.2)  # moving from t = 0
    ctrl = PolicyController.from_file(path, reference=ref)
    y = np.array(S.PAPER_EQUILIBRIUM, dtype=float)
    r = ref.evaluate(0.3)
    obs = np.clip(np.concatenate([y, r.position, r.velocity]), -1, 1).astype(np.float32).astype(float)
    np.testing.assert_allclose(ctrl(0.3, y), LIMIT * np.clip(W @ obs + B, -1, 1), rtol=1e-6, atol=1e-7)
    assert MLPPolicy.load(path).n_inputs == 12
    with pytest.raises(SettingsError, match="reference"):
        PolicyController(SeenPolicy(), torque_limit=1.0, reference="circle")
    with pytest.raises(SettingsError, match="12 numbers"):
        PolicyController(SeenPolicy(), torque_limit=1.0, reference=ref, obs_low=[-1.0] * 8)
