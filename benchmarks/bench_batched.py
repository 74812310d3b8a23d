"""Speed target 2: the batched core ``WMRBatch`` (N = 3, default config, zero
actions; observations, rewards and disturbances included, i.e. just ``core.step``) and
the native ``VectorEnv`` vs VMAS ``simple_spread`` on CPU with 1 torch thread, agent-
steps/s at the same number of envs, interleaved.

    python benchmarks/bench_batched.py [--repeats 5] [--sizes 1024 4096] [--steps 30] [--json OUT]

Target: ours ≥ 3× VMAS at B = 1024 and B = 4096.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, core_step_rate, step_rate, run, single_thread, vmas_simple_spread, positive_int  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

N = 3


def core_case(B, steps):
    def setup():
        from ftform_env.config import WMRConfig
        from ftform_env.wmr import WMRBatch

        return core_step_rate(WMRBatch(WMRConfig.from_options(), batch=B), steps)

    return Case(f"ours: WMRBatch.step B={B}", setup, "agent-steps/s")


def vector_case(B, steps):
    def setup():
        import gymnasium

        import ftform_env  # noqa: F401

        env = gymnasium.make_vec("ftform/WMRFormation-v0", num_envs=B, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        a = np.zeros(env.action_space.shape, np.float32)
        n = env.unwrapped.core.n
        return lambda: step_rate(lambda: env.step(a), steps, B * n)

    return Case(f"ours: VectorEnv.step B={B}", setup, "agent-steps/s")


def vmas_case(B, steps):
    def setup():
        env, acts = vmas_simple_spread(B, N)
        return lambda: step_rate(lambda: env.step(acts), steps, B * N)

    return Case(f"VMAS simple_spread B={B} (cpu, 1 thread)", setup, "agent-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=5)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[1024, 4096])
    p.add_argument("--steps", type=positive_int, default=30, help="steps per measured run")
    args = p.parse_args(argv)
    sizes = [8, 32] if args.smoke else args.sizes
    steps = 3 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    cases, ratios = [], []
    for B in sizes:
        c, v, m = core_case(B, steps), vector_case(B, steps), vmas_case(B, steps)
        cases += [c, v, m]
        ratios += [Ratio(f"core / VMAS at B={B} (target 2)", c.name, m.name, 3.0),
                   Ratio(f"VectorEnv / VMAS at B={B}", v.name, m.name, 3.0),
                   Ratio(f"VectorEnv / core at B={B} (wrapper overhead)", v.name, c.name)]
    res = run(cases, repeats, title=f"Batched, N={N}, {steps} steps per run, {repeats} interleaved runs", ratios=ratios)
    return res.report(args.json)


if __name__ == "__main__":
    main()
