"""The cost of calling a compiled kernel with the step's arguments, flat or grouped: an
empty numba kernel called through its dispatcher with 33 flat arguments, through the
compiled entry point bound for those argument types (numba internals: ``overloads``,
``entry_point``), and through the dispatcher with the arguments grouped into five tuples
(model state, team state, parameters, outputs; the form the step kernels take); then a
whole ``wmr_formation_v0`` PettingZoo step (N = 3, zero actions) with its core calling
the dispatcher (what ``TeamBatch`` does) and with the entry point bound.  µs per call,
interleaved.

    python benchmarks/bench_kernel_dispatch.py [--repeats 7] [--calls 20000] [--json OUT]
"""
from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, run, single_thread, positive_int  # noqa: E402

single_thread()

import numpy as np  # noqa: E402


def _arrays():
    f = np.zeros
    i = lambda *s: np.zeros(s, np.int64)  # noqa: E731
    state = (f((1, 3, 5)), f((1, 3)))
    team = (f(1), i(1), f((1, 3, 2)), f((1, 3, 2)), f((1, 3, 2)), f((1, 1, 1)), f((1, 1, 1)), i(1), i(1, 2), i(1, 3),
            f((1, 3, 5)), f((1, 8)))
    params = (f(40), i(33), i(10), f(10), f((3, 3)), f((1, 1)), f(100))
    out = (np.zeros((1, 3, 30), np.float32), f((1, 3)), np.zeros(1, np.bool_), np.zeros(1, np.bool_), f((1, 3, 3)),
           f((1, 3, 3)), f((1, 3, 2)), f((1, 3, 2)), f((1, 3, 2)), f((1, 3)), f((1, 3)))
    return f((1, 3, 4)), state, team, params, out


def _kernels():
    from numba import njit

    @njit(nogil=True)
    def flat(a, x, l, t, s, m, c, ap, lg, g, gi, sa, ss, o, lp, fp, ip, si, sf, dp, rp, w,
             ob, rw, te, tr, i1, i2, i3, i4, i5, i6, i7):
        return 0

    @njit(nogil=True)
    def grouped(a, state, team, params, out):
        return 0

    return flat, grouped


def _timer(call, calls):
    def measure():
        t0 = time.perf_counter()
        for _ in range(calls):
            call()
        return (time.perf_counter() - t0) / calls * 1e6
    return measure


def main(argv=None):
    p = base_parser(__doc__, repeats=7)
    p.add_argument("--calls", type=positive_int, default=20000, help="calls per measured run")
    args = p.parse_args(argv)
    calls = 200 if args.smoke else args.calls
    repeats = 2 if args.smoke else args.repeats
    a, state, team, params, out = _arrays()
    flat_args = (a,) + state + team + params + out

    def flat_dispatcher():
        flat, _ = _kernels()
        flat(*flat_args)
        return _timer(lambda: flat(*flat_args), calls)

    def flat_entry_point():
        flat, _ = _kernels()
        flat(*flat_args)
        (cres,) = flat.overloads.values()
        entry = cres.entry_point
        return _timer(lambda: entry(*flat_args), calls)

    def grouped_dispatcher():
        _, grouped = _kernels()
        grouped(a, state, team, params, out)
        return _timer(lambda: grouped(a, state, team, params, out), calls)

    def env_step(bind):
        def setup():
            from ftform_env import wmr_formation_v0

            env = wmr_formation_v0.parallel_env(max_cycles=10**7)
            env.reset(seed=0)
            acts = {ag: np.zeros(2, np.float32) for ag in env.agents}
            env.step(acts)
            if bind:
                (cres,) = env.core._kstep.overloads.values()
                env.core._kstep = cres.entry_point

            def step():
                if not env.agents:
                    env.reset()
                env.step(acts)

            return _timer(step, max(1, calls // 10))
        return setup

    cases = [Case("33 flat arguments, dispatcher", flat_dispatcher, "µs/call", higher_is_better=False),
             Case("33 flat arguments, bound entry point", flat_entry_point, "µs/call", higher_is_better=False),
             Case("5 tuples, dispatcher", grouped_dispatcher, "µs/call", higher_is_better=False),
             Case("env.step, core calls the dispatcher", env_step(False), "µs/call", higher_is_better=False),
             Case("env.step, core calls the bound entry point", env_step(True), "µs/call", higher_is_better=False)]
    ratios = [Ratio("tuples dispatcher / bound entry point", cases[2].name, cases[1].name),
              Ratio("flat dispatcher / bound entry point", cases[0].name, cases[1].name),
              Ratio("env.step: dispatcher / bound entry point", cases[3].name, cases[4].name)]
    res = run(cases, repeats, title=f"Empty kernel with the step's arguments, {calls} calls per run", ratios=ratios)
    return res.report(args.json)


if __name__ == "__main__":
    main()
