"""Env-steps/s of the PettingZoo WMR env (N = 3) and agent-steps/s of the batched core
(B = 1024), with Gymnasium's Pendulum-v1 (raw) as the in-run reference.

    python benchmarks/bench_env_step.py [--repeats 5] [--steps 2000]

Runs are interleaved (A B C A B C …) and medians reported, so machine noise hits every
contender alike; compare ratios, not absolute numbers.
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium
import numpy as np

from baselines.cliargs import positive_int
from ftform_env import wmr_formation_v0
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch


def bench_pettingzoo(steps):
    env = wmr_formation_v0.parallel_env(max_cycles=steps + 1)
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(acts)
    return steps / (time.perf_counter() - t0)


def bench_batch(steps, batch=1024):
    cfg = wmr_formation_v0.parallel_env().config
    core = WMRBatch(cfg, batch=batch)
    core.reset(None, [spawn_streams(s) for s in range(batch)])
    a = np.zeros((batch, core.n, 2))
    t0 = time.perf_counter()
    for _ in range(steps):
        core.step(a)
    return steps * batch * core.n / (time.perf_counter() - t0)


def bench_pendulum(steps):
    env = gymnasium.make("Pendulum-v1").unwrapped
    env.reset(seed=0)
    a = np.zeros(1, np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return steps / (time.perf_counter() - t0)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=positive_int, default=5)
    p.add_argument("--steps", type=positive_int, default=2000)
    p.add_argument("--batch-steps", type=positive_int, default=100)
    args = p.parse_args(argv)
    res = {"pettingzoo_wmr_env_steps_s": [], "batch1024_agent_steps_s": [], "pendulum_raw_steps_s": []}
    for _ in range(args.repeats):
        res["pettingzoo_wmr_env_steps_s"].append(bench_pettingzoo(args.steps))
        res["batch1024_agent_steps_s"].append(bench_batch(args.batch_steps))
        res["pendulum_raw_steps_s"].append(bench_pendulum(args.steps))
    print(f"{'benchmark':32s} {'median':>12s} {'min':>12s} {'max':>12s}")
    for k, v in res.items():
        print(f"{k:32s} {statistics.median(v):12.0f} {min(v):12.0f} {max(v):12.0f}")
    ratio = statistics.median(res["pettingzoo_wmr_env_steps_s"]) / statistics.median(res["pendulum_raw_steps_s"])
    print(f"ratio PettingZoo WMR / Pendulum-v1 raw: {ratio:.3f}")
    return res


if __name__ == "__main__":
    main()
