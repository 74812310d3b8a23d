"""Speed target 1: one PettingZoo WMR env (N = 3, default config) vs Gymnasium's
``Pendulum-v1`` raw (``.unwrapped``) and MPE2 ``simple_spread_v3`` (3 agents, parallel
API), env-steps/s, interleaved.

    python benchmarks/bench_single_env.py [--repeats 7] [--steps 2000] [--json OUT]

Target: ours ≥ 1.0× Pendulum-v1 raw (i.e. ≥ 25× MPE2).  Zero actions, each dict built
once; our env runs its default ``max_cycles`` (2000) and is reset (untimed) before
each measured run, MPE2 gets ``max_cycles`` above the run length so no run resets.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, peer_import, run, single_thread, positive_int  # noqa: E402

single_thread()

import time  # noqa: E402

import numpy as np  # noqa: E402

OURS = "ours: wmr_formation_v0.parallel_env() N=3"
PENDULUM = "Gymnasium Pendulum-v1 raw"
MPE = "MPE2 simple_spread_v3 (3 agents, parallel)"


def _loop(step, steps):
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - t0)


def ours(steps):
    def setup():
        from ftform_env import wmr_formation_v0

        env = wmr_formation_v0.parallel_env()
        acts = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.possible_agents}
        seed = [0]

        def measure():
            env.reset(seed=seed[0])
            seed[0] += 1
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(acts)
                if not env.agents:  # only when steps > max_cycles
                    env.reset()
            return steps / (time.perf_counter() - t0)

        return measure

    return Case(OURS, setup, "env-steps/s")


def pendulum(steps):
    def setup():
        import gymnasium

        env = gymnasium.make("Pendulum-v1").unwrapped
        env.reset(seed=0)
        a = np.zeros(1, np.float32)
        return lambda: _loop(lambda: env.step(a), steps)

    return Case(PENDULUM, setup, "env-steps/s")


def mpe2(steps):
    def setup():
        mod = peer_import("mpe2.simple_spread_v3", "mpe2")
        env = mod.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
        env.reset(seed=0)
        acts = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
        return lambda: _loop(lambda: env.step(acts), steps)

    return Case(MPE, setup, "env-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=7)
    p.add_argument("--steps", type=positive_int, default=2000, help="env steps per measured run")
    args = p.parse_args(argv)
    steps = 50 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    res = run(
        [ours(steps), pendulum(steps), mpe2(steps)], repeats,
        title=f"Single env, {steps} steps per run, {repeats} interleaved runs",
        ratios=[Ratio("ours / Pendulum-v1 raw (target 1)", OURS, PENDULUM, 1.0),
                Ratio("ours / MPE2 simple_spread (target 1: >= 25)", OURS, MPE, 25.0)],
    )
    return res.report(args.json)


if __name__ == "__main__":
    main()
