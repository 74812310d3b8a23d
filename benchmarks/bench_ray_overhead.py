"""Where a local Ray run's fixed cost goes: importing Ray, ``ray.init`` with 2 CPUs, the
first task on each of the two workers (starting the worker, importing the package,
building an env: the cached kernels load), a second round of tasks (warm workers), and
``ray.shutdown``.  Seconds, one line per round.

    python benchmarks/bench_ray_overhead.py [--rounds 2]      (needs the ray extra)
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

_ROUND = r'''
import time
t0 = time.perf_counter()
import ray
t1 = time.perf_counter()
ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
t2 = time.perf_counter()

@ray.remote(num_cpus=1)
def task(i):
    from ftform_env import wmr_formation_v0
    import baselines.robustness  # noqa: F401  (what a sweep task imports)
    wmr_formation_v0.parallel_env().reset(seed=i)
    return i

ray.get([task.remote(i) for i in range(2)])
t3 = time.perf_counter()
ray.get([task.remote(i) for i in range(2)])
t4 = time.perf_counter()
ray.shutdown()
t5 = time.perf_counter()
print(f"| {t1 - t0:.2f} | {t2 - t1:.2f} | {t3 - t2:.2f} | {t4 - t3:.3f} | {t5 - t4:.2f} |")
'''


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=2, help="fresh processes to time (default 2)")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    print("| import ray [s] | ray.init [s] | first task per worker [s] | warm tasks [s] | ray.shutdown [s] |")
    print("|---|---|---|---|---|")
    for _ in range(args.rounds):
        done = subprocess.run([sys.executable, "-c", _ROUND], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"the round failed:\n{done.stderr[-2000:]}")
        print(done.stdout.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
