"""The threaded batch step: ``WMRBatch.step`` (N = 3, default config, zero actions;
observations, rewards and infos included) on 1 and T threads (``num_threads``), and
VMAS ``simple_spread`` on the CPU with the same torch thread counts, agent-steps/s,
interleaved (A B C … per round, so the other processes' load hits every case alike).

    python benchmarks/bench_parallel.py [--repeats 7] [--sizes 1024 4096] [--threads 1 2] [--steps 40] [--cpu] [--json OUT]

Targets: at B = 4096, T threads ≥ 1.7× one thread (T = 2 on a 2-core machine); ours
≥ 3× VMAS at B = 1024 and 4096 at the same thread count.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, core_step_rate, step_rate, peer_import, run, single_thread, positive_int  # noqa: E402

single_thread()

import time  # noqa: E402

import numpy as np  # noqa: E402

N = 3


def core_case(B, threads, steps):
    def setup():
        from ftform_env.config import WMRConfig
        from ftform_env.wmr import WMRBatch

        core = WMRBatch(WMRConfig.from_options(num_threads=threads), batch=B)
        if core.num_threads != threads:
            raise RuntimeError(f"B={B} runs on {core.num_threads} threads, not {threads}")
        return core_step_rate(core, steps)

    return Case(f"ours: WMRBatch.step B={B}, {threads} thread{'s' * (threads > 1)}", setup, "agent-steps/s")


def core_cpu_case(B, threads, steps):
    """A load-independent estimate for machines whose cores are busy with other
    processes (where wall time mostly measures the scheduler): agent-steps per second of
    the step's critical path in CPU time, with each thread running its own share of the
    chunk groups on a free core.  Per step: the CPU time of every group (whichever thread
    ran it), summed per thread's share (``threads.run_groups`` hands thread w its share
    first), the largest share, plus the calling thread's CPU time outside the groups
    (Python, allocations, the finiteness check, handing out the work).  An estimate, not
    a measurement: the other processes' cache and memory-bandwidth use stays in the CPU
    times; the workers' wake-up latency is not in them."""
    def setup():
        import threading

        from ftform_env.config import WMRConfig
        from ftform_env.simulation import spawn_streams
        from ftform_env.wmr import WMRBatch

        core = WMRBatch(WMRConfig.from_options(num_threads=threads), batch=B)
        core.reset(None, [spawn_streams(s) for s in range(B)])
        a = np.zeros((B, core.n, core.action_dim))
        main = threading.get_ident()
        inner = core._kstep_teams
        groups = len(core._kbounds) - 1
        share = np.zeros(groups, dtype=np.int64)
        for w in range(threads):
            share[(w * groups) // threads:((w + 1) * groups) // threads] = w
        index = {int(lo): g for g, lo in enumerate(core._kbounds[:-1])}
        cpu = np.zeros(groups)
        on_main = np.zeros(groups, dtype=bool)

        def timed(lo, hi, *args):
            c0 = time.thread_time()
            out = inner(lo, hi, *args)
            g = index[lo]
            cpu[g] = time.thread_time() - c0
            on_main[g] = threading.get_ident() == main
            return out

        core._kstep_teams = timed

        def measure():
            crit = 0.0
            for _ in range(steps):
                c0 = time.thread_time()
                core.step(a)
                total = time.thread_time() - c0
                if threads == 1:
                    crit += total
                else:
                    crit += total - cpu[on_main].sum() + np.bincount(share, cpu, threads).max()
            return steps * B * core.n / crit

        return measure

    return Case(f"ours: WMRBatch.step B={B}, {threads} thread{'s' * (threads > 1)}, CPU critical path (estimate)", setup,
                "agent-steps/s")


def vmas_case(B, threads, steps):
    def setup():
        torch = peer_import("torch")
        vmas = peer_import("vmas")
        env = vmas.make_env("simple_spread", num_envs=B, device="cpu", n_agents=N, continuous_actions=True, seed=0)
        env.reset()
        acts = [torch.zeros(B, env.get_agent_action_size(ag)) for ag in env.agents]

        def measure():
            torch.set_num_threads(threads)  # process-wide: set before each run of this case
            return step_rate(lambda: env.step(acts), steps, B * N)

        return measure

    return Case(f"VMAS simple_spread B={B} (cpu, {threads} torch thread{'s' * (threads > 1)})", setup, "agent-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=7)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[1024, 4096])
    p.add_argument("--threads", type=positive_int, nargs="+", default=[1, 2], help="thread counts (the first is the reference)")
    p.add_argument("--steps", type=positive_int, default=40, help="steps per measured run")
    p.add_argument("--cpu", action="store_true", help="also the CPU critical-path estimate of ours (see core_cpu_case)")
    args = p.parse_args(argv)
    sizes = [300] if args.smoke else args.sizes
    steps = 3 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    cases, ratios = [], []
    t0 = args.threads[0]
    for B in sizes:
        ours = {k: core_case(B, k, steps) for k in args.threads}
        peer = {k: vmas_case(B, k, steps) for k in args.threads}
        for k in args.threads:
            cases += [ours[k], peer[k]]
        for k in args.threads[1:]:
            ratios.append(Ratio(f"ours {k} threads / {t0} at B={B}", ours[k].name, ours[t0].name, 1.7 if B >= 4096 else None))
        for k in args.threads:
            ratios.append(Ratio(f"ours / VMAS at B={B}, {k} thread(s)", ours[k].name, peer[k].name, 3.0))
        for k in args.threads[1:]:
            ratios.append(Ratio(f"VMAS {k} threads / {t0} at B={B}", peer[k].name, peer[t0].name))
        if args.cpu:
            cpu = {k: core_cpu_case(B, k, steps) for k in args.threads}
            cases += list(cpu.values())
            for k in args.threads[1:]:
                ratios.append(Ratio(f"CPU estimate: ours {k} threads / {t0} at B={B}", cpu[k].name, cpu[t0].name))
    load_before = os.getloadavg()[0]
    res = run(cases, repeats, title=f"Threaded step, N={N}, {steps} steps per run, {repeats} interleaved runs", ratios=ratios)
    res.extra["1-min load average before / after"] = f"{load_before:.2f} / {os.getloadavg()[0]:.2f}"
    return res.report(args.json)


if __name__ == "__main__":
    main()
