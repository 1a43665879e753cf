"""The environments on a rig with model extensions (``params=``): friction, rotor inertia, actuator lag.

An extended rig follows the sampled simulator's extended step (:func:`sipfbm.engine.simloop.advance_ext`)
under the same held commands; the native vector env's copies follow single environments; Table 1's
rig keeps Table 1's kernels; ``params`` takes a Parameters or its TOML file, and refuses anything else
by name.
"""

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the environments need the [rl] extra (Gymnasium)")

import sipfbm  # noqa: E402
import sipfbm.envs  # noqa: E402,F401 - registers the environments
from sipfbm import Knock, Parameters, SettingsError  # noqa: E402
from sipfbm.engine import simloop as _simloop  # noqa: E402
from sipfbm.envs import BalanceEnv, BalanceVectorEnv  # noqa: E402

#: A rig with every kind of extension: viscous and Coulomb friction, rotors, a lag of 15 ms.
RIG = Parameters(b_q1=0.05, b_phi=2e-4, b_q2=0.04, Fc_q1=0.01, Fc_theta=1e-3, Jr1=4e-4, Jr2=3e-4, T_act=0.015)
#: Seeded actions, small enough that the pendulum stays up for a while.
ACTIONS = (0.3 * np.random.default_rng(4).uniform(-1, 1, (40, 2))).astype(np.float32)


def rollout(env, actions, seed=0, options=None):
    """Observations, rewards and true states of a seeded run (stops at the episode's end)."""
    obs, _ = env.reset(seed=seed, options=options)
    rows, rewards, states = [obs], [], [env.unwrapped.state]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        rows.append(obs)
        rewards.append(r)
        states.append(env.unwrapped.state)
        if term or trunc:
            break
    return np.array(rows), np.array(rewards), np.array(states)


# ------------------------------------------------------------------ (a) the simulator's extended step
@pytest.mark.parametrize("delay", [0, 1])
def test_an_extended_rig_follows_the_simulators_extended_step_under_the_same_commands(delay):
    env = BalanceEnv(params=RIG, torque_limit=0.5, delay=delay, init_tilt=0.02, time_limit=1.0)
    env.reset(seed=1)
    z = start = env.state
    p, x = RIG.as_array(), np.array(RIG.extensions())
    applied, held, znew = np.zeros(2), np.zeros(2), np.empty(8)
    for k, action in enumerate(ACTIONS):
        u = np.clip(action.astype(float), -1.0, 1.0) * 0.5
        if delay:
            u, held = held, u
        st = _simloop.advance_ext(z, np.ascontiguousarray(u), applied, np.zeros(3), 0.0, p, x, 1,
                                  env.config.control_dt, env.config.substeps, znew)
        assert st == 0
        z = znew.copy()
        _, _, term, trunc, _ = env.step(action)
        assert not (term or trunc), k
        np.testing.assert_allclose(env.state, z, rtol=0, atol=1e-12)
        np.testing.assert_allclose(env.applied_torque, applied, rtol=0, atol=1e-12)
    assert np.abs(z - start).max() > 1e-3  # the run went somewhere


def test_an_extended_rig_knocked_follows_the_extended_step_one_rk4_step_at_a_time():
    # Under a knock the force changes within a period: the env steps each RK4 step with its own force,
    # the lag exact from the period's start, as advance_ext's stages are.
    knock = Knock(t=0.02, duration=0.013, force=(1.0, -1.5))
    rig = RIG.replace(T_act=0.0)  # without a lag, one RK4 step at a time is advance_ext of h
    env = BalanceEnv(params=rig, init_tilt=0.02, time_limit=1.0)
    env.reset(seed=2, options={"knocks": [knock]})
    z, h, n = env.state, env.config.physics_dt, env.config.substeps
    p, x = rig.as_array(), np.array(rig.extensions())
    arm = sipfbm.scenario.disturbances.knock_arm((knock,), rig.lcp)
    applied, znew = np.zeros(2), np.empty(8)
    for k, action in enumerate(ACTIONS[:8]):
        u = np.clip(action.astype(float), -1.0, 1.0)
        force = sipfbm.scenario.disturbances.force_schedule((knock,), k * env.config.control_dt + h * np.arange(n), h)
        for j in range(n):
            assert _simloop.advance_ext(z, u, applied, np.ascontiguousarray(force[j]), arm, p, x, 1, h, 1, znew) == 0
            z = znew.copy()
        env.step(action)
        np.testing.assert_allclose(env.state, z, rtol=0, atol=1e-12)
    free = BalanceEnv(params=rig, init_tilt=0.02, time_limit=1.0)
    assert not np.allclose(rollout(free, ACTIONS[:8], seed=2)[2][-1], z, rtol=0, atol=1e-6)  # the knock acted


# ------------------------------------------------------------------ (b) the native vector env
def _run_vec(vec, seed, actions, options=None):
    obs, _ = vec.reset(seed=seed, options=options)
    out = [(obs, np.zeros(vec.num_envs), np.zeros(vec.num_envs, bool), np.zeros(vec.num_envs, bool))]
    for a in actions:
        obs, r, term, trunc, _ = vec.step(a)
        out.append((obs, r, term, trunc))
    return [np.array(col) for col in zip(*out)]


EXT_RANGES = {"b_q1": (0.0, 0.08), "T_act": (0.005, 0.03), "Jr2": (0.0, 5e-4), "mp": (0.1, 0.15)}


@pytest.mark.parametrize("kwargs, options", [
    ({"params": RIG, "init_tilt": 0.3, "time_limit": 0.3, "delay": 1}, None),
    ({"params": RIG, "init_tilt": 0.3, "time_limit": 0.2},
     {"knocks": [Knock(t=0.015, duration=0.012, force=(1.5, -2.0)).to_dict()]}),
    ({"init_tilt": 0.3, "time_limit": 0.3, "randomize": EXT_RANGES}, None),  # Table 1 nominal, extended draws
    ({"init_tilt": 0.3, "time_limit": 0.3}, {"randomize": {"T_act": (0.01, 0.03), "b_q2": (0.0, 0.05)}}),
])
def test_the_vector_envs_copies_are_single_envs_on_the_same_extended_rig(kwargs, options):
    n, steps = 35, 90  # more than a block of lanes; falls and time limits, hence autoresets
    actions = np.random.default_rng(3).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    native = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("sipfbm/Balance-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    a, b = _run_vec(native, 7, actions, options), _run_vec(sync, 7, actions, options)
    assert a[2].any() and a[3].any()
    np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(a[3], b[3])
    singles = [e.unwrapped for e in sync.envs]
    np.testing.assert_allclose(native.unwrapped._z, [e.state for e in singles], rtol=0, atol=1e-12)
    np.testing.assert_allclose(native.unwrapped._applied, [e.applied_torque for e in singles], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(native.unwrapped._X, [e.params.extensions() for e in singles])


def test_randomized_extensions_give_each_copy_its_own_friction_and_lag():
    vec = BalanceVectorEnv(num_envs=4, randomize=EXT_RANGES, init_tilt=0.1, time_limit=0.05)
    vec.reset(seed=5)
    assert vec._extended and len({tuple(row) for row in vec._X}) == 4
    for i in range(4):
        env = BalanceEnv(randomize=EXT_RANGES, init_tilt=0.1, time_limit=0.05)
        env.reset(seed=5 + i)
        np.testing.assert_array_equal(vec._P[i], env.params.as_array())
        np.testing.assert_array_equal(vec._X[i], env.params.extensions())


# ------------------------------------------------------------------ (c) Table 1's rig is Table 1's path
def test_table_1s_rig_runs_table_1s_kernels_and_never_the_extended_ones(monkeypatch):
    from sipfbm.engine import kernels as _kernels
    from sipfbm.envs import balance, vector

    def refuse(*args):
        raise AssertionError("the extended kernel ran for Table 1's rig")

    kw = {"init_tilt": 0.2, "time_limit": 0.2}
    obs_default, rew_default, z_default = rollout(BalanceEnv(**kw), ACTIONS, seed=3)
    monkeypatch.setattr(balance, "advance_row_ext", refuse)
    monkeypatch.setattr(vector, "step_envs_ext", refuse)
    explicit = Parameters(**{name: 0.0 for name in sipfbm.core.params.EXTENSION_NAMES})
    obs, rew, z = rollout(BalanceEnv(params=explicit, **kw), ACTIONS, seed=3)
    np.testing.assert_array_equal(obs, obs_default)
    np.testing.assert_array_equal(rew, rew_default)
    # Table 1's kernel itself, the torque held over the period, gives the env's states bit for bit.
    zk, work, st = z_default[0][None].copy(), _kernels.new_work(), np.zeros(1, dtype=np.int64)
    for k in range(len(z_default) - 1):
        tau = np.clip(ACTIONS[k].astype(float), -1, 1)[None]
        _kernels.dynamics_rows(zk, tau, np.zeros((1, 3)), 0.0, explicit.as_array(), 1, 1e-3, 10, zk, st, work)
        assert st[0] == 0
        np.testing.assert_array_equal(zk[0], z[k + 1])
    vec = BalanceVectorEnv(num_envs=3, params=explicit, **kw)
    vec.reset(seed=3)
    vec.step(np.zeros((3, 2), dtype=np.float32))  # Table 1's lanes: the refusing stub is not called


@pytest.mark.parametrize("change", [{"b_q1": 0.05}, {"Fc_phi": 2e-3}, {"Jr2": 4e-4}, {"T_act": 0.01}])
def test_each_extension_changes_the_rollout(change):
    kw = {"init_tilt": 0.2, "time_limit": 0.2}
    obs0, rew0, z0 = rollout(BalanceEnv(**kw), ACTIONS, seed=3)
    obs1, rew1, z1 = rollout(BalanceEnv(params=Parameters(**change), **kw), ACTIONS, seed=3)
    np.testing.assert_array_equal(obs1[0], obs0[0])  # the same start
    n = min(len(z0), len(z1))
    assert np.abs(z1[:n] - z0[:n]).max() > 1e-6


@pytest.mark.parametrize("env_id", ["sipfbm/Balance-v0", "sipfbm/Track-v0"])
def test_check_env_passes_without_warnings_on_an_extended_rig(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, params=RIG)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


# ------------------------------------------------------------------ (d) params as a TOML file
@pytest.mark.parametrize("as_path", [str, lambda p: p])
def test_params_takes_a_parameters_toml_file(tmp_path, as_path):
    path = tmp_path / "identified.toml"
    RIG.save_toml(path)
    env = gym.make("sipfbm/Balance-v0", params=as_path(path))
    assert env.unwrapped.params == RIG
    track = gym.make("sipfbm/Track-v0", params=as_path(path))
    assert track.unwrapped.params == RIG
    track.reset(seed=0)
    track.step(np.array([0.2, -0.2], dtype=np.float32))
    assert np.all(track.unwrapped.applied_torque != 0.0) and track.unwrapped._extended
    vec = gym.make_vec("sipfbm/Balance-v0", num_envs=2, vectorization_mode="vector_entry_point", params=as_path(path))
    assert vec.unwrapped.config.params == RIG and vec.unwrapped._extended
    a = rollout(BalanceEnv(params=RIG), ACTIONS[:5], seed=1)
    b = rollout(env, ACTIONS[:5], seed=1)
    np.testing.assert_array_equal(a[0], b[0])


@pytest.mark.parametrize("content, match", [
    (None, "params: cannot read parameter file .*missing.toml.*No such file"),
    ("b_q1 = -0.1\n", "b_q1"),
    ("b_q1 = \n", "not valid TOML"),
    ("friction = 0.1\n", "unknown parameter 'friction'"),
])
def test_a_missing_or_bad_params_file_is_a_settings_error_naming_params(tmp_path, content, match):
    path = tmp_path / ("missing.toml" if content is None else "rig.toml")
    if content is not None:
        path.write_text(content)
    with pytest.raises(SettingsError, match=match) as info:
        gym.make("sipfbm/Balance-v0", params=str(path))
    assert info.value.settings == ("params",)


# ------------------------------------------------------------------ (e) the actuator lag
def test_the_applied_torque_trails_the_command_of_a_lag_rig():
    T, dt = 0.02, 0.01
    env = BalanceEnv(params=Parameters(T_act=T), control_dt=dt, init_tilt=0.0, time_limit=1.0)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.applied_torque, [0.0, 0.0])
    command = np.array([0.4, -0.3])
    env.step(command.astype(np.float32))
    u = command.astype(np.float32).astype(float)
    a1 = env.applied_torque
    assert np.all(np.abs(a1) < np.abs(u)) and np.all(np.sign(a1) == np.sign(u))
    np.testing.assert_allclose(a1, u * (1.0 - math.exp(-dt / T)), rtol=1e-14, atol=0)
    env.step(command.astype(np.float32))
    np.testing.assert_allclose(env.applied_torque, u * (1.0 - math.exp(-2 * dt / T)), rtol=1e-14, atol=0)
    # Without the lag the drives apply the command at once.
    plain = BalanceEnv(control_dt=dt, init_tilt=0.0, time_limit=1.0)
    plain.reset(seed=0)
    plain.step(command.astype(np.float32))
    np.testing.assert_array_equal(plain.applied_torque, u)
    assert np.abs(plain.state - env.state).max() > 0.0


@pytest.mark.parametrize("method, atol", [("fast", 1e-12), ("reference", 1e-7)])
def test_an_extended_rig_is_what_simulate_gives_under_the_same_command_sequence(method, atol):
    # sipfbm.simulate of the same rig with a controller replaying the commands: the compiled RK4 (the
    # same arithmetic) and solve_ivp's DOP853 with the lag in closed form (independent; RK4's error
    # at h = 0.5 ms is about 4e-9 rad here, 6e-8 at 1 ms).
    dt, limit = 0.01, 0.5
    env = BalanceEnv(params=RIG, torque_limit=limit, init_tilt=0.02, time_limit=1.0, physics_dt=5e-4)
    env.reset(seed=6)
    z0, states = env.state, [env.state]
    commands = np.clip(ACTIONS.astype(float), -1.0, 1.0) * limit
    for action in ACTIONS:
        env.step(action)
        states.append(env.state)
    replay = lambda t, y: commands[min(int(round(t / dt)), len(commands) - 1)]  # noqa: E731
    traj = sipfbm.simulate(sipfbm.SIPFBM(RIG), replay, z0, len(ACTIONS) * dt, dt=dt, substeps=20, method=method)
    assert traj.status == "completed" and traj.z.shape == (len(states), 8)
    assert np.abs(states[-1] - states[0]).max() > 0.1  # the run went somewhere
    np.testing.assert_allclose(traj.tau[:len(commands)], commands, rtol=0, atol=0)
    np.testing.assert_allclose(traj.z[:len(states)], np.array(states), rtol=0, atol=atol)
