"""The generated integrator (``ftform_env.kernel_factory``) against the hand-written step
kernel and the NumPy reference: the HMAS (order 3, dim 2, N = 3, default config, zero
actions) stepped by ``TeamBatch.step`` as

* the hand-written fused step kernel (the default),
* ``GeneratedHMASModel``: the integrator generated from ``hmas_agent_rhs``, the rest of
  the step (actuation, links, observation, cost, infos) in NumPy,
* the NumPy reference step (``FTFORM_BACKEND=numpy``),

in agent-steps/s, interleaved (A B C … per round).

    python benchmarks/bench_kernel_factory.py [--repeats 7] [--sizes 1 1024] [--steps 40] [--json OUT]

The ratio generated / hand-written is the measured cost of generating the integrator
only: it is why the built-in models keep their hand-written step kernels.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, core_step_rate, run, single_thread, positive_int  # noqa: E402

single_thread()


KINDS = ("hand-written step kernel", "generated integrator + NumPy step", "NumPy reference")


def case(kind, B, steps):
    def setup():
        from ftform_env import kernels
        from ftform_env.config import HMASConfig
        from ftform_env.hmas import HMAS, GeneratedHMASModel
        from ftform_env.simulation import TeamBatch

        model = GeneratedHMASModel() if kind == KINDS[1] else HMAS
        with kernels.use("numpy" if kind == KINDS[2] else "numba"):
            core = TeamBatch(model, HMASConfig.from_options(order=3, dim=2), batch=B)
        return core_step_rate(core, steps)

    return Case(f"HMAS B={B}: {kind}", setup, "agent-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=7)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[1, 1024])
    p.add_argument("--steps", type=positive_int, default=40, help="steps per measured run")
    args = p.parse_args(argv)
    sizes = [4] if args.smoke else args.sizes
    steps = 3 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    cases, ratios = [], []
    for B in sizes:
        c = {k: case(k, B, steps) for k in KINDS}
        cases += list(c.values())
        ratios.append(Ratio(f"generated / hand-written, B={B}", c[KINDS[1]].name, c[KINDS[0]].name))
        ratios.append(Ratio(f"generated / NumPy reference, B={B}", c[KINDS[1]].name, c[KINDS[2]].name))
    res = run(cases, repeats, title=f"HMAS step, order 3, N=3, {steps} steps per run, {repeats} interleaved runs", ratios=ratios)
    return res.report(args.json)


if __name__ == "__main__":
    main()
