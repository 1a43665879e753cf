"""A learned policy as a controller: PPO balances the pendulum from random tilts, then runs wherever LQR runs.

PPO (Stable-Baselines3) trains on the native vector environment
(:class:`sipfbm.envs.BalanceVectorEnv`, 16 copies, starts tilted up to 10 deg in phi
and theta, 10 ms control period, 1 N m per unit of action). The policy is saved
(Stable-Baselines3's zip and its observation normalization), exported to a small
``.npz`` that :class:`sipfbm.control.MLPPolicy` evaluates with NumPy alone (no torch),
wrapped as a controller (:class:`sipfbm.control.PolicyController`) and run in
``sipfbm.simulate`` from 100 seeded tilts beside discrete LQR with the same torque
limit, then for 2 s on the simulated rig's real-time loop.

Not run in CI (training takes minutes). Install, in a separate environment::

    pip install -e '.[rl]' torch==2.13.0 stable-baselines3

(``torch==2.13.0`` is pinned so that pip takes the CPU wheel; a plain ``pip install torch``
may pull the CUDA build, gigabytes.) torch is in no extra of sipfbm.

Run::

    python examples/ppo_balance.py train --minutes 25 --out ppo_balance   # one core
    python examples/ppo_balance.py export --out ppo_balance               # -> ppo_balance.npz
    python examples/ppo_balance.py evaluate --policy ppo_balance.npz      # no torch needed

Stable-Baselines3 has its own vector API (``VecEnv``: auto-reset in the step that ends an
episode, the last observation in ``info["terminal_observation"]``); :class:`SB3VecEnv` adapts
the native vector env in its ``"SameStep"`` autoreset mode to it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

#: The task: tilts up to 10 deg (LQR at 1 N m fails from some of them), 10 ms control, 5 s episodes.
TILT = math.radians(10.0)
ENV_KW = {"init_tilt": TILT, "control_dt": 0.01, "time_limit": 5.0, "torque_limit": 1.0}
#: A run is a success when it lasts the 5 s without a stop and ends within this tilt, rad.
SUCCESS_TILT = math.radians(1.0)


def sb3_vec_env(num_envs: int, seed: int):
    """The native vector env as a Stable-Baselines3 ``VecEnv`` (needs stable-baselines3)."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    from sipfbm.envs import BalanceVectorEnv

    class SB3VecEnv(VecEnv):
        """Stable-Baselines3's VecEnv over :class:`BalanceVectorEnv` in ``"SameStep"`` autoreset mode."""

        def __init__(self) -> None:
            self.vec = BalanceVectorEnv(num_envs=num_envs, autoreset_mode="SameStep", **ENV_KW)
            super().__init__(num_envs, self.vec.single_observation_space, self.vec.single_action_space)
            self._seed_next, self._actions = seed, None

        def reset(self):
            obs, _ = self.vec.reset(seed=self._seed_next)
            self._seed_next = None  # later resets continue the generators
            return obs

        def step_async(self, actions) -> None:
            self._actions = np.asarray(actions, dtype=np.float32)

        def step_wait(self):
            obs, rew, term, trunc, info = self.vec.step(self._actions)
            infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(term | trunc):
                infos[i] = {"terminal_observation": info["final_obs"][i], "TimeLimit.truncated": bool(trunc[i])}
            return obs, rew.astype(np.float32), term | trunc, infos

        def close(self) -> None:
            self.vec.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.vec, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None) -> None:
            setattr(self.vec, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise NotImplementedError("the native vector env has no sub-environments")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

        def seed(self, seed=None):
            self._seed_next = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

    return SB3VecEnv()


def train(minutes: float, out: str, num_envs: int = 16, seed: int = 0) -> dict:
    """PPO on the native vector env for ``minutes`` of wall time on one thread; saves ``out``.zip and .pkl."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # one core: the env's lanes too
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)
    venv = VecNormalize(VecMonitor(sb3_vec_env(num_envs, seed)), norm_obs=True, norm_reward=True, gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=512, n_epochs=10, gamma=0.99, gae_lambda=0.95,
                learning_rate=3e-4, ent_coef=0.0, clip_range=0.2, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0})

    class WallBudget(BaseCallback):
        """Stop at the wall-time budget; print progress every rollout."""

        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < 60.0 * minutes

        def _on_rollout_end(self) -> None:
            ep = [e["r"] for e in self.model.ep_info_buffer]
            print(f"{time.perf_counter() - self.t0:7.0f} s {self.num_timesteps:9d} steps, "
                  f"mean episode reward {np.mean(ep) if ep else float('nan'):7.1f}", flush=True)

    budget = WallBudget()
    model.learn(total_timesteps=10**9, callback=budget)
    wall = time.perf_counter() - budget.t0
    model.save(f"{out}.zip")
    model.get_env().save(f"{out}.pkl")
    summary = {"steps": int(model.num_timesteps), "wall_s": round(wall, 1), "num_envs": num_envs, "seed": seed,
               "env": {k: v for k, v in ENV_KW.items()}}
    Path(f"{out}.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))
    return summary


def export(out: str) -> str:
    """``out``.zip (+ .pkl) -> ``out``.npz for :class:`sipfbm.control.MLPPolicy` (the deterministic action)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from sipfbm.control.policy import save_mlp
    from sipfbm.envs import BalanceEnv

    model = PPO.load(f"{out}.zip", device="cpu")
    norm = VecNormalize.load(f"{out}.pkl", sb3_vec_env(1, 0))
    linears = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    linears.append(model.policy.action_net)
    weights = [(m.weight.detach().numpy().astype(np.float64), m.bias.detach().numpy().astype(np.float64))
               for m in linears]
    cfg = BalanceEnv(**ENV_KW).config
    low, high = cfg.observation_bounds()
    path = save_mlp(f"{out}.npz", weights, activation="tanh", obs_mean=norm.obs_rms.mean,
                    obs_scale=1.0 / np.sqrt(norm.obs_rms.var + norm.epsilon), obs_clip=norm.clip_obs,
                    torque_limit=cfg.torque_limit, obs_low=low, obs_high=high, period=cfg.control_dt)
    # The export is the policy: its actions are torch's to float32 round-off.
    rng = np.random.default_rng(0)
    from sipfbm.control.policy import MLPPolicy

    mlp = MLPPolicy.load(path)
    for _ in range(100):
        obs = np.clip(rng.normal(0, 0.3, 8) + [0, 0, 0, math.pi / 2, 0, 0, 0, 0], low, high).astype(np.float32)
        a_torch = model.predict(norm.normalize_obs(obs), deterministic=True)[0]
        a_np = np.clip(mlp.predict(obs)[0], -1, 1)
        assert np.allclose(a_torch, a_np, atol=1e-5), (a_torch, a_np)
    print(f"exported {path} ({os.path.getsize(path)} bytes), matches torch on 100 observations")
    return path


def evaluate(controller, n: int = 100, seed: int = 1, tilt: float = TILT) -> dict:
    """Success rate of ``controller`` in ``simulate`` from ``n`` seeded tilts (the env's start rule)."""
    import sipfbm

    model = sipfbm.SIPFBM()
    rng = np.random.default_rng(seed)
    ok, stops = 0, {}
    for _ in range(n):
        z0 = np.array(sipfbm.PAPER_EQUILIBRIUM, dtype=float)
        z0[1:3] = rng.uniform(-tilt, tilt, 2)
        traj = sipfbm.simulate(model, controller, z0, ENV_KW["time_limit"], ENV_KW["control_dt"], substeps=10)
        ok += traj.status == "completed" and traj.tilt[-1] < SUCCESS_TILT
        stops[traj.status] = stops.get(traj.status, 0) + 1
    return {"success": ok / n, "runs": n, "stops": stops}


def on_the_rig(controller, duration: float = 2.0) -> dict:
    """The controller on the simulated rig's real-time loop (1 kHz; the policy holds its action 10 ms)."""
    import sipfbm
    from sipfbm.realtime.runner import run_loop
    from sipfbm.realtime.sim import RigConfig, SimPlant
    from sipfbm.realtime.supervisor import Limits, Supervisor

    z0 = list(sipfbm.PAPER_EQUILIBRIUM + np.radians([0, 3, -3, 0, 0, 0, 0, 0]))
    limits = Limits(read_timeout=0.2, max_late_periods=200)
    rig = SimPlant(RigConfig(z0=z0, watchdog_s=limits.read_timeout))
    result = run_loop(rig, controller, Supervisor(limits, params=sipfbm.Parameters()), duration_s=duration)
    return {"status": result.stop_reason, "final_tilt_deg": result.final_tilt_deg, "peak_tilt_deg": result.max_tilt_deg}


def compare(policy_path: str, n: int = 100, tilt: float = TILT) -> dict:
    """The exported policy against LQR (the paper's K; discrete LQR at 10 ms), both at 1 N m, in simulate,
    then the policy on the simulated rig."""
    import sipfbm
    from sipfbm.control import PolicyController, design_controller

    policy = PolicyController.from_file(policy_path)
    out = {"policy": evaluate(policy, n, tilt=tilt)}
    for gains in ("dlqr", "paper"):
        lqr = design_controller(gains, sipfbm.Parameters(), dt=ENV_KW["control_dt"], tau_limit=ENV_KW["torque_limit"])
        out[gains] = evaluate(lqr, n, tilt=tilt)
    for name, r in out.items():
        print(f"{name:>7}: success {r['success']:.0%} of {r['runs']} tilts up to {math.degrees(tilt):.0f} deg, "
              f"stops {r['stops']}")
    out["rig"] = on_the_rig(policy)
    print(f"    rig: {out['rig']}")
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["train", "export", "evaluate"])
    parser.add_argument("--minutes", type=float, default=25.0)
    parser.add_argument("--out", default="ppo_balance")
    parser.add_argument("--policy", default="ppo_balance.npz")
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--tilt-deg", type=float, default=math.degrees(TILT), help="largest start tilt (evaluate)")
    args = parser.parse_args(argv)
    if args.what == "train":
        return train(args.minutes, args.out)
    if args.what == "export":
        return {"path": export(args.out)}
    return compare(args.policy, args.runs, math.radians(args.tilt_deg))


if __name__ == "__main__":
    main()
