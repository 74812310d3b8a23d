"""Start-up and step time of a model with a generated integrator (the test-only bicycle,
``tests/ftform_env/bicycle_model.py``), each start-up in a fresh process:

* ``in memory``: the disk cache off (``FTFORM_KERNEL_CACHE=off``), the integrator compiled
  in the process (the generic kernel, the rhs a dispatcher argument);
* ``cold cache``: an empty cache directory, the module generated and compiled, then saved;
* ``warm cache``: the same directory again, the machine code loaded.

It prints the seconds from the first ``import ftform_env`` to the end of the first
``core.step`` (medians over ``--repeats`` interleaved rounds), and the step time of the
bicycle core (B teams of 3, µs per agent-step, median of ``--repeats``) on the numba
backend (generated integrator + NumPy step) and the NumPy backend.

    python benchmarks/bench_kernel_cache.py [--repeats 3] [--batch 256]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import ftform_env
from ftform_env import kernels
from ftform_env.model_registry import get_model
from ftform_env.simulation import TeamBatch, spawn_streams
from tests.ftform_env.bicycle_model import BicycleConfig
B, backend, steps = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
with kernels.use(backend):
    core = TeamBatch(get_model("bicycle"), BicycleConfig(max_cycles=10**6), batch=B)
core.reset(None, [spawn_streams(b) for b in range(B)])
a = np.full((B, core.n, core.action_dim), 0.1)
core.step(a)
first = time.perf_counter() - t0
times = []
for _ in range(steps):
    s = time.perf_counter(); core.step(a); times.append(time.perf_counter() - s)
us = 1e6 * sorted(times)[len(times) // 2] / (B * core.n) if times else None
print(json.dumps(dict(first=first, us_per_agent_step=us)))
"""


def child(cache, B=1, backend="numba", steps=0):
    env = dict(os.environ, FTFORM_KERNEL_CACHE=cache, PYTHONPATH=ROOT, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, str(B), backend, str(steps)], env=env, cwd=ROOT,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--batch", type=int, default=256)
    args = p.parse_args(argv)
    if args.repeats < 1 or args.batch < 1:
        p.error("--repeats and --batch must be >= 1")
    start = {"in memory": [], "cold cache": [], "warm cache": []}
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            start["in memory"].append(child("off")["first"])
            start["cold cache"].append(child(d)["first"])
            start["warm cache"].append(child(d)["first"])
    for k, v in start.items():
        print(f"start-up to the first step, {k}: {statistics.median(v):.2f} s  ({', '.join(f'{x:.2f}' for x in v)})")
    with tempfile.TemporaryDirectory() as d:
        for backend in ("numba", "numpy"):
            r = child(d, args.batch, backend, 200)
            print(f"bicycle core step, B={args.batch}, {backend}: {r['us_per_agent_step']:.3f} µs per agent-step")


if __name__ == "__main__":
    main()
