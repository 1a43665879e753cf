"""A learned policy as a controller (sipfbm.control.policy): scaling, holding, the NumPy MLP, bad input.

No torch: the policies here are a linear policy equal to LQR in the environments' scaled
coordinates (Stable-Baselines3's ``predict`` form and a plain callable) and MLPs with hand-set weights.
"""

# rtol 1e-14 below: np.tanh and a dot product against math.tanh by hand differ by an ulp.
import math

import numpy as np
import pytest

import sipfbm
from sipfbm import SettingsError, StateError
from sipfbm.core import state as S
from sipfbm.control import MLPPolicy, PolicyController, save_mlp

LIMIT = 0.5  # N m; a power of two, so that (tau / LIMIT) * LIMIT == tau exactly
K = sipfbm.PAPER_K


class LinearPolicy:
    """``a = -K (obs - z_eq) / LIMIT``: LQR in scaled coordinates, in Stable-Baselines3's ``predict`` form."""

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, obs, deterministic=True):
        self.calls += 1
        assert deterministic
        return -K @ (np.asarray(obs, dtype=float) - S.PAPER_EQUILIBRIUM) / LIMIT, None


def tilted(deg: float) -> np.ndarray:
    z = np.array(S.PAPER_EQUILIBRIUM, dtype=float)
    z[[S.PHI, S.THETA]] = math.radians(deg), -math.radians(0.6 * deg)
    return z


def test_a_linear_policy_reproduces_the_lqr_trajectory_exactly():
    model, z0 = sipfbm.SIPFBM(), tilted(6.0)
    lqr = sipfbm.LQRController(K, tau_limit=LIMIT)
    ref = sipfbm.simulate(model, lqr, z0, 1.0, 0.01, substeps=10)
    for policy in (LinearPolicy(), lambda obs: LinearPolicy().predict(obs)[0]):  # predict form, plain callable
        wrapped = PolicyController(policy, torque_limit=LIMIT, dtype=np.float64)
        got = sipfbm.simulate(model, wrapped, z0, 1.0, 0.01, substeps=10)
        np.testing.assert_array_equal(got.z, ref.z)
        np.testing.assert_array_equal(got.tau, ref.tau)
    assert np.max(np.abs(ref.tau)) == LIMIT  # the torque saturated: the clip of [-1, 1] was exercised


def test_float32_observations_as_in_training_stay_within_their_rounding():
    model, z0 = sipfbm.SIPFBM(), tilted(6.0)
    ref = sipfbm.simulate(model, sipfbm.LQRController(K, tau_limit=LIMIT), z0, 1.0, 0.01, substeps=10)
    got = sipfbm.simulate(model, PolicyController(LinearPolicy(), torque_limit=LIMIT), z0, 1.0, 0.01, substeps=10)
    assert got.status == ref.status == "completed"
    np.testing.assert_allclose(got.z, ref.z, atol=1e-5)  # float32 holds ~7 digits of each measurement
    assert not np.array_equal(got.z, ref.z)


def test_the_wrapped_policy_in_simulate_is_the_policy_in_the_env():
    gym = pytest.importorskip("gymnasium")
    from sipfbm.envs import BalanceEnv

    env = BalanceEnv(torque_limit=LIMIT, init_tilt=math.radians(6.0))
    obs, _ = env.reset(seed=5)
    policy, states = LinearPolicy(), [env.state]
    for _ in range(100):
        obs, _, term, trunc, _ = env.step(policy.predict(obs)[0])  # float64, as the wrapper applies it
        states.append(env.state)
        assert not (term or trunc)
    wrapped = PolicyController.from_env(LinearPolicy(), gym.make("sipfbm/Balance-v0", torque_limit=LIMIT))
    assert wrapped.period == env.config.control_dt and wrapped.torque_limit == LIMIT
    traj = sipfbm.simulate(sipfbm.SIPFBM(), wrapped, states[0], 1.0, env.config.control_dt,
                           substeps=env.config.substeps)
    np.testing.assert_allclose(traj.z, np.array(states), rtol=0, atol=1e-12)  # two RK4 kernels, round-off


def test_a_period_holds_the_action_between_its_samples():
    policy = LinearPolicy()
    ctrl = PolicyController(policy, torque_limit=LIMIT, period=0.01)
    ctrl.reset()
    y = tilted(2.0)
    taus = [ctrl(k * 1e-3, y + k * 1e-4) for k in range(25)]  # a 1 kHz loop
    assert policy.calls == 3  # at 0, 10 and 20 ms
    np.testing.assert_array_equal(taus[0], taus[9])
    assert not np.array_equal(taus[9], taus[10])
    ctrl.reset()
    ctrl(5.0, y)
    assert policy.calls == 4


def test_observations_are_clipped_to_the_env_bounds():
    seen = []
    ctrl = PolicyController(lambda obs: seen.append(obs) or np.zeros(2), torque_limit=1.0,
                            obs_low=[-1.0] * 8, obs_high=[1.0] * 8)
    ctrl(0.0, np.array([5.0, -5.0, 0.5, 1.5, 0, 0, 0, 0]))
    assert seen[0].dtype == np.float32
    np.testing.assert_array_equal(seen[0], [1.0, -1.0, 0.5, 1.0, 0, 0, 0, 0])


def hand_net():
    """8 -> 2 (tanh) -> 2: h = tanh([2 phi + 0.5, -theta]), a = [h0 - h1, 0.25 h1 - 0.5]."""
    W0 = np.zeros((2, 8))
    W0[0, S.PHI], W0[1, S.THETA] = 2.0, -1.0
    b0 = np.array([0.5, 0.0])
    W1, b1 = np.array([[1.0, -1.0], [0.0, 0.25]]), np.array([0.0, -0.5])
    return [(W0, b0), (W1, b1)]


def by_hand(phi, theta):
    h0, h1 = math.tanh(2.0 * phi + 0.5), math.tanh(-theta)
    return np.array([h0 - h1, 0.25 * h1 - 0.5])


def test_the_numpy_mlp_is_its_definition(tmp_path):
    mlp = MLPPolicy(hand_net(), "tanh")
    obs = np.zeros(8)
    obs[S.PHI], obs[S.THETA] = 0.3, -0.7
    np.testing.assert_allclose(mlp(obs), by_hand(0.3, -0.7), rtol=1e-14)
    batch = np.zeros((3, 8))
    batch[:, S.PHI] = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(mlp(batch), [by_hand(p, 0.0) for p in (0.1, 0.2, 0.3)], rtol=1e-14)
    # Normalized input: x = clip((obs - mean) * scale, -clip, clip).
    mean, scale = np.full(8, 0.5), np.full(8, 4.0)
    norm = MLPPolicy(hand_net(), "tanh", obs_mean=mean, obs_scale=scale, obs_clip=1.0)
    np.testing.assert_allclose(norm(obs), by_hand(min((0.3 - 0.5) * 4.0, 1.0), max((-0.7 - 0.5) * 4.0, -1.0)),
                               rtol=1e-14)
    relu = MLPPolicy(hand_net(), "relu")
    np.testing.assert_allclose(relu(obs), [max(2 * 0.3 + 0.5, 0) - max(0.7, 0), 0.25 * 0.7 - 0.5], rtol=1e-14)


def test_a_saved_policy_loads_as_the_same_controller(tmp_path):
    path = save_mlp(tmp_path / "p.npz", hand_net(), activation="tanh", torque_limit=2.0, obs_mean=np.zeros(8),
                    obs_scale=np.ones(8), obs_clip=10.0, obs_low=[-3.0] * 8, obs_high=[3.0] * 8, period=0.01)
    ctrl = PolicyController.from_file(path)
    assert ctrl.torque_limit == 2.0 and ctrl.period == 0.01 and np.all(ctrl.obs_high == 3.0)
    y = np.zeros(8)
    y[S.PHI], y[S.THETA] = 0.1, 0.2
    expected = 2.0 * np.clip(by_hand(np.float32(0.1), np.float32(0.2)), -1, 1)
    np.testing.assert_allclose(ctrl(0.0, y), expected, rtol=1e-6)
    assert (tmp_path / "p.npz").stat().st_size < 5000
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]  # nothing half-written beside it


def test_bad_policies_and_inputs_are_refused(tmp_path):
    with pytest.raises(SettingsError, match="policy"):
        PolicyController(42, torque_limit=1.0)
    with pytest.raises(SettingsError, match="torque_limit"):
        PolicyController(LinearPolicy(), torque_limit=-1.0)
    with pytest.raises(SettingsError, match="period"):
        PolicyController(LinearPolicy(), torque_limit=1.0, period=0.0)
    with pytest.raises(SettingsError, match="obs_low"):
        PolicyController(LinearPolicy(), torque_limit=1.0, obs_low=[0.0] * 3)
    for bad in (lambda obs: np.zeros(3), lambda obs: np.array([np.nan, 0.0]), lambda obs: "up"):
        with pytest.raises(StateError, match="policy"):
            PolicyController(bad, torque_limit=1.0)(0.0, np.zeros(8))
    with pytest.raises(StateError, match="measured state"):
        PolicyController(LinearPolicy(), torque_limit=1.0)(0.0, np.full(8, np.nan))
    with pytest.raises(SettingsError, match="layer 1"):
        MLPPolicy([(np.zeros((4, 8)), np.zeros(4)), (np.zeros((2, 3)), np.zeros(2))])
    with pytest.raises(SettingsError, match="last layer"):
        MLPPolicy([(np.zeros((4, 8)), np.zeros(4))])
    with pytest.raises(SettingsError, match="activation"):
        MLPPolicy(hand_net(), "sigmoid")
    with pytest.raises(SettingsError, match="cannot read"):
        MLPPolicy.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(SettingsError, match="not a sipfbm MLP policy"):
        MLPPolicy.load(tmp_path / "other.npz")


def test_a_tracking_policy_needs_its_reference():
    # A tracking env's 12-number observation is supported (tests/envs/test_track_policy.py); a 12-input
    # policy without the reference to observe, or an object that is no sipfbm env, is refused.
    net = MLPPolicy([(np.zeros((2, 12)), np.zeros(2))], "identity")
    with pytest.raises(SettingsError, match="reference"):
        PolicyController(net, torque_limit=1.0)
    with pytest.raises(SettingsError, match="env"):
        PolicyController.from_env(LinearPolicy(), object())


def test_the_wrapped_policy_balances_the_simulated_rig_on_the_real_time_loop():
    from sipfbm.realtime.runner import run_loop
    from sipfbm.realtime.sim import RigConfig, SimPlant
    from sipfbm.realtime.supervisor import Limits, Supervisor

    ctrl = PolicyController(LinearPolicy(), torque_limit=LIMIT, period=0.002)
    limits = Limits(read_timeout=0.2, max_late_periods=200)  # patient: a loaded machine stalls for tens of ms
    rig = SimPlant(RigConfig(z0=tilted(2.0).tolist(), watchdog_s=limits.read_timeout))
    result = run_loop(rig, ctrl, Supervisor(limits, params=sipfbm.Parameters()), duration_s=1.0)
    assert result.stop_reason == "completed" and result.final_tilt_deg < 5.0


def test_the_shipped_ppo_policy_loads_without_torch_and_balances_a_small_tilt():
    import subprocess
    import sys

    code = ("import sys; sys.modules['torch'] = None\n"
            "from sipfbm.control.policy import shipped_policy; print(shipped_policy())")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    ctrl = sipfbm.control.policy.ppo_balance(sipfbm.Parameters(), 1e-3)
    pytest.importorskip("gymnasium")
    from sipfbm.envs.config import EnvConfig

    low, high = EnvConfig().observation_bounds()
    assert ctrl.torque_limit == 1.0 and ctrl.period == 0.01
    np.testing.assert_array_equal(ctrl.obs_low, low)
    np.testing.assert_array_equal(ctrl.obs_high, high)
    traj = sipfbm.simulate(sipfbm.SIPFBM(), ctrl, tilted(3.0), 5.0, 0.01, substeps=10)
    assert traj.status == "completed" and traj.tilt[-1] < math.radians(1.0)
    assert np.max(np.abs(traj.tau)) <= 1.0
    with pytest.raises(SettingsError, match="shipped"):
        sipfbm.control.policy.shipped_policy("nope")


def test_a_policy_file_that_unpacks_to_gigabytes_is_refused(tmp_path):
    import numpy as np

    from sipfbm import SettingsError
    from sipfbm.control.policy import MLPPolicy

    bomb = tmp_path / "bomb.npz"
    np.savez_compressed(bomb, W0=np.zeros(10_000_000))
    with pytest.raises(SettingsError, match="bomb.npz"):
        MLPPolicy.load(bomb)
