"""Time per call of the compiled step and act kernels' callers: the WMR and HMAS batch
cores (B = 1 and 1024, one thread; WMR B = 4096 on two threads) and the compiled
fixed-time WMR act (B = 1 and 1024, broadcast and jacobi modes), interleaved.

    python benchmarks/bench_step_kernels.py [--repeats 5] [--json OUT]

Each repeat is one pass over every case (an untimed warm-up pass compiles).  Times are
the process's CPU time (``time.process_time``, all threads), so the other jobs of a
shared machine slow a run less than its wall time; prints µs per call (median, min over
the repeats).  ``compare_step_kernels.sh`` runs it on two commits alternately.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _core(family, B, threads=1, **options):
    from ftform_env.config import HMASConfig, WMRConfig
    from ftform_env.simulation import spawn_streams

    if family == "wmr":
        from ftform_env.wmr import WMRBatch as Batch

        cfg = WMRConfig.from_options(num_threads=threads, **options)
    else:
        from ftform_env.hmas import HMASBatch as Batch

        cfg = HMASConfig.from_options(num_threads=threads, **options)
    core = Batch(cfg, batch=B)
    core.reset(None, [spawn_streams(s) for s in range(B)])
    return core


def core_case(family, B, steps, threads=1):
    def setup():
        core = _core(family, B, threads)
        a = np.zeros((B, core.n, core.action_dim))

        def measure():
            t0 = time.process_time()
            for _ in range(steps):
                core.step(a)
            return 1e6 * (time.process_time() - t0) / steps

        return measure

    return f"{family} core step B={B}, {threads} thread{'s' * (threads > 1)}", setup


def act_case(B, steps, mode):
    def setup():
        from baselines.policies import FixedTimeWMRPolicy
        from ftform_env import wmr_formation_v0

        env = wmr_formation_v0.vector_env(B, message_dim=2, max_cycles=100000)
        policy = FixedTimeWMRPolicy(env, mode=mode)
        policy.backend = "numba"
        obs, _ = env.reset(seed=0)
        policy.reset(seed=0)
        obs = obs.reshape(B, env.core.n, env.core.obs_dim).astype(np.float64)

        def measure():
            t0 = time.process_time()
            for _ in range(steps):
                policy.act(obs)
            return 1e6 * (time.process_time() - t0) / steps

        return measure

    return f"fixed-time WMR act B={B} ({mode})", setup


def cases():
    return [core_case("wmr", 1, 2000), core_case("wmr", 1024, 40), core_case("wmr", 4096, 10, threads=2),
            core_case("hmas", 1, 2000), core_case("hmas", 1024, 40),
            act_case(1, 1000, "broadcast"), act_case(1024, 20, "broadcast"), act_case(1024, 20, "jacobi")]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed passes over the cases (>= 1)")
    p.add_argument("--json", default=None, help="write {case: [µs per call, ...]} here")
    p.add_argument("--only", default=None, help="run only the cases whose name contains this text")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    measures = [(name, setup()) for name, setup in cases() if args.only is None or args.only in name]
    times = {name: [] for name, _ in measures}
    for r in range(args.repeats + 1):
        for name, m in measures:
            t = m()
            if r:
                times[name].append(t)
    for name, v in times.items():
        print(f"{name:40s} median {statistics.median(v):10.2f} µs  min {min(v):10.2f} µs")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(times, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
