"""The vector env's one compiled step against independent formulations, rule by rule.

``step_envs`` (the native vector env's whole step) is checked here against the
pieces it replaces, each computed another way: the physics against
``kernels.dynamics_rows`` row by row, the stop code against the simulator's
``events.check_events`` (libm sines and atan2 passive angles), the reward
against the quadratic form in NumPy, the observation against
``sensing.measure`` then ``numpy.clip``.
"""

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium")

import sipfbm  # noqa: E402
from sipfbm.engine import kernels as _kernels  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.engine.events import check_events  # noqa: E402
from sipfbm.engine.sensing import measure  # noqa: E402
from sipfbm.control.lqr import PAPER_G, PAPER_Q  # noqa: E402
from sipfbm.envs import BalanceVectorEnv  # noqa: E402
from sipfbm.envs._lanes import settings, step_envs  # noqa: E402
from sipfbm.envs._rows import stop_rows  # noqa: E402
from sipfbm.envs.config import Q_BOUND, make_config  # noqa: E402
from sipfbm.model.kinematics import W_COINCIDE, W_MERGED, W_UNREACHABLE  # noqa: E402
from sipfbm.scenario.sensors import Sensors  # noqa: E402
from sipfbm.core.stops import SINGULARITY_LIMIT, StopCode  # noqa: E402

EQ = np.asarray(S.PAPER_EQUILIBRIUM, dtype=float)
FALL = math.radians(30.0)


def expected_code(z, p, status):
    """The simulator's events (check_events), then the workspace bound of the env (|q1|, |q2| < 2 pi)."""
    if status != StopCode.OK:
        return status
    c = int(check_events(z, p, 1, FALL, SINGULARITY_LIMIT, np.empty(2)))
    if c == StopCode.OK and (abs(z[0]) >= Q_BOUND or abs(z[3]) >= Q_BOUND):
        c = int(StopCode.UNREACHABLE)
    return c


def near_a_limit(z):
    """Within 1e-9 of a limit of the rule (where round-off may decide either way)."""
    s1, c1, s2, c2 = math.sin(z[0]), math.cos(z[0]), math.sin(z[3]), math.cos(z[3])
    w = (2.0 + c2 - c1) ** 2 + (s2 - s1) ** 2
    near = [abs(abs(z[1]) - FALL), abs(abs(z[2]) - FALL), abs(w - W_UNREACHABLE), abs(w - W_MERGED),
            abs(w - W_COINCIDE), abs(abs(z[0]) - Q_BOUND), abs(abs(z[3]) - Q_BOUND)]
    return min(near) < 1e-9


def test_the_stop_code_is_the_simulators_events_then_the_workspace_bound():
    rng = np.random.default_rng(5)
    n = 20_000
    z = np.tile(EQ, (n, 1))
    z[:, [S.Q1, S.Q2]] = rng.uniform(-7.5, 7.5, (n, 2))  # past 2 pi, unreachable and singular poses too
    z[:, [S.PHI, S.THETA]] = rng.uniform(-0.7, 0.7, (n, 2))
    z[:, 4:] = rng.normal(0, 3, (n, 4))
    status = np.where(rng.random(n) < 0.05, int(StopCode.NOT_PD), int(StopCode.OK)).astype(np.int64)
    p = sipfbm.Parameters().as_array()
    codes = np.zeros(n, dtype=np.int64)
    stop_rows(z, status, np.broadcast_to(p, (n, 18)), 1, FALL, SINGULARITY_LIMIT, Q_BOUND, codes)
    want = np.array([expected_code(z[i], p, status[i]) for i in range(n)])
    differ = [i for i in np.flatnonzero(codes != want) if not near_a_limit(z[i])]
    assert differ == []
    kinds = set(want.tolist())
    assert {int(StopCode.OK), int(StopCode.FELL), int(StopCode.NEAR_SINGULAR), int(StopCode.UNREACHABLE),
            int(StopCode.NOT_PD)} <= kinds


def lanes(n, rng, sensors, delay):
    """A vector env's arrays for ``step_envs`` with random states, rigs, actions, noise and filter memory."""
    cfg = make_config(sensors=sensors, control_dt=0.002, physics_dt=0.001, delay=delay, time_limit=0.1)
    nominal = sipfbm.Parameters()
    P = np.array([nominal.replace(mp=nominal.mp * f, I2=nominal.I2 * g).as_array()
                  for f, g in rng.uniform(0.6, 1.4, (n, 2))])
    z = np.tile(EQ, (n, 1))
    z[:, [S.Q1, S.Q2]] += rng.uniform(-0.3, 0.3, (n, 2))
    z[:, [S.PHI, S.THETA]] = rng.uniform(-0.6, 0.6, (n, 2))  # some past the fall limit after the step
    z[:, 4:] = rng.normal(0, 1, (n, 4))
    low, high = cfg.observation_bounds()
    return dict(
        cfg=cfg, z=z, action=rng.uniform(-1.5, 1.5, (n, 2)), held=rng.uniform(-1, 1, (n, 2)), P=P,
        arm=np.zeros(n), pushed=np.zeros(n, dtype=bool), fresh=rng.random(n) < 0.2,
        force=np.zeros((cfg.substeps, 3)), noise=rng.normal(0, 1e-3, (n, 4)) * np.any(sensors.noise_std),
        y_prev=z[:, :4] + rng.normal(0, 1e-3, (n, 4)), v=rng.normal(0, 1, (n, 4)),
        steps=rng.integers(0, cfg.max_steps, n).astype(np.int64), s=settings(cfg, 1, SINGULARITY_LIMIT, Q_BOUND),
        consts=(EQ.copy(), PAPER_Q.astype(float), PAPER_G.astype(float), np.asarray(cfg.sensors.steps, float),
                low.astype(float), high.astype(float)))


@pytest.mark.parametrize("sensors, delay", [(Sensors(), 0),
                                            (Sensors(counts_per_rev=(2048,) * 4, noise_std=(1e-3,) * 4,
                                                     velocity="filtered"), 1)])
def test_one_compiled_step_is_the_pieces_it_replaces(sensors, delay):
    rng = np.random.default_rng(8)
    n = 77  # two full blocks of 32 lanes and a partial one
    d = lanes(n, rng, sensors, delay)
    cfg = d["cfg"]
    before = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
    y, obs = np.empty((n, 8)), np.empty((n, 8), np.float32)
    reward, term, trunc, codes = np.empty(n), np.empty(n, bool), np.empty(n, bool), np.empty(n, np.int64)
    step_envs(d["z"], d["action"], d["held"], d["P"], d["arm"], d["pushed"], d["fresh"], d["force"], d["noise"],
              d["y_prev"], d["v"], d["steps"], d["s"], d["consts"], y, obs, reward, term, trunc, codes)
    low, high = cfg.observation_bounds()
    for i in range(n):
        b = {k: v[i] for k, v in before.items() if isinstance(v, np.ndarray) and v.shape[:1] == (n,)}
        a = np.clip(b["action"], -1, 1) * cfg.torque_limit
        tau = b["held"] if delay else a
        if before["fresh"][i]:  # just reset: not stepped, observed as a first sample, no reward, no end
            zi, tau_kept, steps, code, r = b["z"], b["held"], b["steps"], 0, 0.0
        else:
            zz, st = b["z"][None].copy(), np.zeros(1, np.int64)
            for _ in range(cfg.substeps):  # step by step, so that a failed step keeps the state before it
                _kernels.dynamics_rows(zz, tau[None], np.zeros((1, 3)), 0.0, b["P"], 1, cfg.physics_dt, 1, zz, st,
                                       ())
                if st[0] != StopCode.OK:
                    break
            zi, tau_kept, steps = zz[0], (a if delay else b["held"]), b["steps"] + 1
            code = expected_code(zi, b["P"], int(st[0]))
            e = zi - EQ
            c = e @ PAPER_Q @ e + tau @ PAPER_G @ tau
            r = 1.0 - min(c / cfg.cost_ref, 1.0)
            np.testing.assert_allclose(d["z"][i], zi, rtol=1e-12, atol=1e-12)
        assert reward[i] == pytest.approx(r, rel=1e-9, abs=1e-12)
        if not near_a_limit(zi):
            assert codes[i] == code and term[i] == (code != 0)
        assert trunc[i] == (codes[i] == 0 and steps >= cfg.max_steps)
        assert d["steps"][i] == steps
        np.testing.assert_array_equal(d["held"][i], tau_kept)
        yp, v, yi = b["y_prev"].copy(), b["v"].copy(), np.empty(8)
        measure(d["z"][i], np.asarray(cfg.sensors.steps, float), b["noise"], sensors.velocity == "filtered",
                sensors.alpha(cfg.control_dt), cfg.control_dt, bool(before["fresh"][i]), yp, v, yi)
        np.testing.assert_array_equal(y[i], yi)
        np.testing.assert_array_equal(obs[i], np.clip(yi, low, high).astype(np.float32))
        np.testing.assert_array_equal(d["v"][i], v)
    assert before["fresh"].any() and term.any() and (~term).any()


def test_observations_are_new_arrays_each_step():
    vec = BalanceVectorEnv(num_envs=4, init_tilt=0.2)
    first, _ = vec.reset(seed=0)
    kept = first.copy()
    obs, rewards, *_ = vec.step(np.full((4, 2), 0.5, np.float32))
    vec.step(np.full((4, 2), -0.5, np.float32))
    np.testing.assert_array_equal(first, kept)  # a later step never writes into an observation handed out
    assert obs is not first and not np.shares_memory(obs, first)


def test_any_float_action_layout_reuses_the_one_compiled_step():
    vec = BalanceVectorEnv(num_envs=3)
    vec.reset(seed=0)
    for a in (np.zeros((3, 2), np.float32), np.zeros((2, 3)).T, np.broadcast_to(np.zeros(2), (3, 2)),
              np.zeros((3, 4))[:, ::2]):
        vec.step(a)
    assert len(step_envs.signatures) == 1  # a compile takes a minute: no second specialisation for a layout
