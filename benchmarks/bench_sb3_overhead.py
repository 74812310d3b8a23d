"""SB3 PPO wall time per timestep on the ftform batch adapter vs on Pendulum-v1.

    python benchmarks/bench_sb3_overhead.py [--repeats 3] [--teams 16] [--n-steps 128] [--smoke]

Both contenders use the same number of rows (adapter: teams × 3 followers; Pendulum:
a ``DummyVecEnv`` with as many copies), the same n_steps, batch size, epochs and
network, so PPO's own work is identical and the ratio measures what the env side
costs (the WMR RK4 step, the fixed-time baseline, the residual features) against the
cheapest classic-control env.  Runs are interleaved (A B C A B C …) and medians
reported; torch uses one thread.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time


def _ppo(venv, args, seed=0):
    import torch
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs, seed=seed,
               device="cpu", verbose=0, policy_kwargs=dict(net_arch=dict(pi=args.net, vf=args.net), activation_fn=torch.nn.Tanh))


def run_adapter(args, mode):
    from agents.common import DEFAULT_ENV
    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(dict(DEFAULT_ENV), teams=args.teams, mode=mode)
    model = _ppo(venv, args)
    steps = args.rollouts * args.n_steps * venv.num_envs
    t0 = time.perf_counter()
    model.learn(steps)
    return (time.perf_counter() - t0) / model.num_timesteps


def run_pendulum(args, rows):
    import gymnasium
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gymnasium.make("Pendulum-v1") for _ in range(rows)])
    model = _ppo(venv, args)
    steps = args.rollouts * args.n_steps * rows
    t0 = time.perf_counter()
    model.learn(steps)
    return (time.perf_counter() - t0) / model.num_timesteps


def run_collect(args, mode):
    """Env side alone: adapter steps with a zero residual (no PPO), per row-step."""
    import numpy as np

    from agents.common import DEFAULT_ENV
    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(dict(DEFAULT_ENV), teams=args.teams, mode=mode)
    venv.seed(0)
    venv.reset()
    a = np.zeros((venv.num_envs, venv.action_space.shape[0]), np.float32)
    n = args.n_steps
    t0 = time.perf_counter()
    for _ in range(n):
        venv.step(a)
    return (time.perf_counter() - t0) / (n * venv.num_envs)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--teams", type=int, default=16)
    p.add_argument("--n-steps", type=int, default=128)
    p.add_argument("--batch-size", type=int, default=2048)
    p.add_argument("--n-epochs", type=int, default=5)
    p.add_argument("--rollouts", type=int, default=3, help="PPO rollouts per run")
    p.add_argument("--net", type=int, nargs="+", default=[64, 64])
    p.add_argument("--smoke", action="store_true", help="tiny sizes: checks that the script runs (seconds)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    args = p.parse_args(argv)
    if args.smoke:
        args.repeats, args.teams, args.n_steps, args.batch_size, args.n_epochs, args.rollouts, args.net = 1, 2, 16, 32, 1, 1, [16]
    import torch

    torch.set_num_threads(1)
    rows = args.teams * 3
    res = {"ppo_adapter_residual_s_per_step": [], "ppo_adapter_pure_s_per_step": [], "ppo_pendulum_s_per_step": [],
           "adapter_residual_env_only_s_per_step": []}
    for _ in range(args.repeats):
        res["ppo_adapter_residual_s_per_step"].append(run_adapter(args, "residual"))
        res["ppo_adapter_pure_s_per_step"].append(run_adapter(args, "pure"))
        res["ppo_pendulum_s_per_step"].append(run_pendulum(args, rows))
        res["adapter_residual_env_only_s_per_step"].append(run_collect(args, "residual"))
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"rows = {rows} ({args.teams} teams × 3), n_steps = {args.n_steps}, batch = {args.batch_size}, "
          f"epochs = {args.n_epochs}, net = {args.net}, {args.repeats} interleaved repeats (median)")
    for k, v in med.items():
        print(f"  {k:40s} {1e6 * v:9.1f} µs  ({1 / v:8.0f} steps/s)")
    ratio = med["ppo_adapter_residual_s_per_step"] / med["ppo_pendulum_s_per_step"]
    ratio_pure = med["ppo_adapter_pure_s_per_step"] / med["ppo_pendulum_s_per_step"]
    print(f"ratio PPO time per timestep, adapter (residual) / Pendulum-v1: {ratio:.2f}")
    print(f"ratio PPO time per timestep, adapter (pure RL)  / Pendulum-v1: {ratio_pure:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "runs": res, "median": med, "ratio_residual": ratio, "ratio_pure": ratio_pure}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
