"""Speed target 4: per-agent step cost at N = 3 (the paper graph) vs N = 1024 (a
sparse random digraph, mean in-degree 3, spanning tree rooted at the leader:
``Topology.random(1024, seed=0, mean_in_degree=3)``), for the batched core at B = 1 and
B = 16 and for the PettingZoo env (B = 1 of the core plus the dict conversion), with the
sizes of the neighbour structures used.

    python benchmarks/bench_large_team.py [--repeats 5] [--n-large 1024] [--batches 1 16] [--json OUT]

Target: per-agent cost at N = 1024 within 2× of N = 3 (cost grows with edges, not N²).
Each measured run starts from a fresh reset (untimed) and steps with zero actions.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, core_step_timer, run, single_thread, positive_int  # noqa: E402

single_thread()

import time  # noqa: E402

import numpy as np  # noqa: E402

BUDGET = 200_000  # agent-steps per measured run (clamped to 5 … 400 steps)


def topology(n, seed=0):
    from ftform_env.topology import Topology

    return Topology.paper() if n == 3 else Topology.random(n, seed=seed, mean_in_degree=3.0)


def _steps(B, n, budget):
    return int(max(5, min(400, budget // (B * n))))


def core_case(n, B, budget, topo):
    steps = _steps(B, n, budget)

    def setup():
        from ftform_env.config import WMRConfig
        from ftform_env.wmr import WMRBatch

        return core_step_timer(WMRBatch(WMRConfig.from_options(topology=topo), batch=B), steps)

    return Case(f"core WMRBatch.step N={n} B={B}", setup, "µs per agent-step", higher_is_better=False, note=f"{steps} steps/run")


def pz_case(n, budget, topo):
    steps = _steps(1, n, budget // 4)

    def setup():
        from ftform_env import wmr_formation_v0

        env = wmr_formation_v0.parallel_env(topology=topo)
        acts = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.possible_agents}
        seed = [0]

        def measure():
            env.reset(seed=seed[0])
            seed[0] += 1
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(acts)
            return 1e6 * (time.perf_counter() - t0) / (steps * n)

        return measure

    return Case(f"PettingZoo parallel_env N={n}", setup, "µs per agent-step", higher_is_better=False, note=f"{steps} steps/run")


def structure_sizes(topo, core=None):
    indptr, indices, weights = topo.csr
    table = topo.neighbor_table
    out = dict(
        N=topo.n, edges=int(indices.size), mean_in_degree=round(indices.size / topo.n, 3),
        max_in_degree_K=int(topo.max_in_degree),
        csr_bytes=int(indptr.nbytes + indices.nbytes + weights.nbytes),
        neighbor_table_shape=list(table.shape), neighbor_table_bytes=int(table.nbytes + topo.neighbor_weights.nbytes),
        padding_fill=round(indices.size / table.size, 3),
        dense_A_bytes_if_built=8 * topo.n * topo.n,  # Topology.A is built on access, not held
    )
    if core is not None:
        out["obs_dim_per_agent"] = int(core.obs_dim)
        sched = getattr(core, "schedule", None)
        if sched is not None:
            for name in ("slot_edge", "slot_mask", "slot_weight", "src"):
                arr = getattr(sched, name, None)
                if isinstance(arr, np.ndarray):
                    out[f"schedule.{name}"] = f"{arr.shape} {arr.dtype} {arr.nbytes} B"
    return out


def main(argv=None):
    p = base_parser(__doc__, repeats=5)
    p.add_argument("--n-large", type=positive_int, default=1024)
    p.add_argument("--batches", type=positive_int, nargs="+", default=[1, 16])
    p.add_argument("--budget", type=positive_int, default=BUDGET, help="agent-steps per measured run")
    args = p.parse_args(argv)
    n_large = 64 if args.smoke else args.n_large
    batches = [1, 2] if args.smoke else args.batches
    budget = 2000 if args.smoke else args.budget
    repeats = 2 if args.smoke else args.repeats
    topos = {3: topology(3), n_large: topology(n_large)}
    cases, ratios = [], []
    for B in batches:
        small, large = core_case(3, B, budget, topos[3]), core_case(n_large, B, budget, topos[n_large])
        cases += [small, large]
        ratios.append(Ratio(f"core per-agent cost N={n_large} / N=3 at B={B} (target 4)", large.name, small.name, 2.0, "<="))
    # At B = 1 the N = 3 step is all fixed per-call overhead, which flatters N = 1024; the
    # same agent count (N = 3 teams, B = N_large / 3) compares the per-agent work itself.
    B_eq = max(1, round(n_large / 3))
    same, large1 = core_case(3, B_eq, budget, topos[3]), cases[1] if batches[0] == 1 else core_case(n_large, 1, budget, topos[n_large])
    cases.append(same)
    if large1 not in cases:
        cases.append(large1)
    ratios.append(Ratio(f"core per-agent cost N={n_large} B=1 / N=3 B={B_eq} (same agent count)", large1.name, same.name, 2.0, "<="))
    small, large = pz_case(3, budget, topos[3]), pz_case(n_large, budget, topos[n_large])
    cases += [small, large]
    ratios.append(Ratio(f"PettingZoo per-agent cost N={n_large} / N=3", large.name, small.name, 2.0, "<="))
    res = run(cases, repeats, title=f"Large teams, per-agent step cost, {repeats} interleaved runs", ratios=ratios)
    from ftform_env.config import WMRConfig
    from ftform_env.wmr import WMRBatch

    res.extra["neighbour structures"] = {
        f"N={n}": structure_sizes(topo, WMRBatch(WMRConfig.from_options(topology=topo), batch=1)) for n, topo in topos.items()
    }
    return res.report(args.json)


if __name__ == "__main__":
    main()
