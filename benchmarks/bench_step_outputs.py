"""Does the compiled step lose speed on large batches, and would reused output buffers
win it back?  ``WMRBatch.step`` on one thread (N = 3, default config, zero actions) at
several batch sizes, as it is (eleven fresh output arrays per step: observations,
rewards, flags and infos) and with every output buffer allocated once and reused (a
stand-in ``np.empty`` in the core's module that hands back the buffer of the same shape
and dtype: what a step writing into preallocated outputs would cost), agent-steps/s,
interleaved.

    python benchmarks/bench_step_outputs.py [--repeats 7] [--sizes 256 1024 4096] [--steps 100] [--json OUT]

The reuse variant only measures: the step's outputs stay fresh arrays, which the envs
hand to callers (nothing the env does later writes to them).  Ratios: reused / fresh at
each size, and the per-agent rate at the largest size over the smallest (below 1: a
fall-off).
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, run, single_thread, positive_int, step_rate  # noqa: E402

single_thread()

import numpy as np  # noqa: E402


def _numpy_with_reused_empty():
    """A copy of the NumPy namespace whose ``empty`` returns one cached buffer per
    (shape, dtype); every other name is NumPy's own."""
    import types

    ns = types.ModuleType("numpy_reused_empty")
    ns.__dict__.update(np.__dict__)
    cache = {}

    def empty(shape, dtype=float):
        key = (shape, dtype)  # the step passes the same shape objects and dtypes every call
        buf = cache.get(key)
        if buf is None:
            buf = cache[key] = np.empty(shape, dtype)
        return buf

    ns.empty = empty
    return ns


def case(B: int, reuse: bool, steps: int) -> Case:
    name = f"WMRBatch.step B={B}, {'reused' if reuse else 'fresh'} outputs"

    def setup():
        import ftform_env.simulation as sim
        from ftform_env.config import WMRConfig
        from ftform_env.simulation import spawn_streams
        from ftform_env.wmr import WMRBatch

        core = WMRBatch(WMRConfig.from_options(num_threads=1), batch=B)
        core.reset(None, [spawn_streams(s) for s in range(B)])
        a = np.zeros((B, core.n, core.action_dim))
        proxy = _numpy_with_reused_empty()

        def measure() -> float:
            sim.np = proxy if reuse else np
            try:
                return step_rate(lambda: core.step(a), steps, B * core.n)
            finally:
                sim.np = np

        return measure

    return Case(name, setup, "agent-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=7)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[256, 1024, 4096], help="batch sizes B")
    p.add_argument("--steps", type=positive_int, default=100, help="steps per measured run")
    args = p.parse_args(argv)
    sizes = [8, 32] if args.smoke else sorted(set(args.sizes))
    steps = 5 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    cases, ratios = [], []
    for B in sizes:
        fresh, reused = case(B, False, steps), case(B, True, steps)
        cases += [fresh, reused]
        ratios.append(Ratio(f"reused / fresh, B={B}", reused.name, fresh.name))
    if len(sizes) > 1:
        ratios.append(Ratio(f"fresh B={sizes[-1]} / fresh B={sizes[0]} (per agent)", cases[-2].name, cases[0].name))
    res = run(cases, repeats, title=f"Step outputs, one thread, {steps} steps per run, {repeats} interleaved runs",
              ratios=ratios)
    return res.report(args.json)


if __name__ == "__main__":
    main()
