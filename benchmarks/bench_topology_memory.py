"""Peak resident memory (``ru_maxrss``) of a large team, each case in a fresh process:
``parallel_env(topology=T, n_followers=N)`` + reset + 3 steps, for both envs.

    python benchmarks/bench_topology_memory.py [--n 10000] [--topologies random chain] [--json OUT]

The topology and the switching schedule are stored sparse (CSR, O(N + E)), so N = 10 000
needs a few hundred MiB in either scenario, not the 800 MB of one dense N×N float64 array.  Not a timed test:
run it by hand; ``docs/reliability.md`` quotes its output.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CODE = """
import json, resource
from ftform_env import {mod}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
env = {mod}.parallel_env(topology={topo!r}, n_followers={n}, max_cycles=10, scenario={scenario!r})
env.reset(seed=0)
for _ in range(3):
    env.step({{a: env.action_space(a).sample() for a in env.agents}})
print(json.dumps(dict(after_import_kib=base, peak_kib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      edges=int(env.core.topology.csr[1].size))))
"""


def measure(mod: str, topo: str, n: int, scenario: str = "ideal") -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", CODE.format(mod=mod, topo=topo, n=n, scenario=scenario)], capture_output=True,
                         text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=10_000, help="followers N (default 10000)")
    p.add_argument("--topologies", nargs="+", default=["random", "chain"], help="topology presets (default: random chain)")
    p.add_argument("--scenarios", nargs="+", default=["ideal", "qbot_realistic"], help="scenarios (default: both)")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = p.parse_args(argv)
    rows = []
    for mod in ("wmr_formation_v0", "hmas_formation_v0"):
        for scenario in args.scenarios:
            for topo in args.topologies:
                r = measure(mod, topo, args.n, scenario)
                row = dict(env=mod, scenario=scenario, topology=topo, N=args.n, edges=r["edges"],
                           peak_mib=round(r["peak_kib"] / 1024, 1), after_import_mib=round(r["after_import_kib"] / 1024, 1))
                rows.append(row)
                print(f"{mod:18s} {scenario:14s} {topo:7s} N={args.n}  edges={row['edges']:7d}  peak RSS "
                      f"{row['peak_mib']:7.1f} MiB (after import {row['after_import_mib']:.1f} MiB)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return rows


if __name__ == "__main__":
    main()
