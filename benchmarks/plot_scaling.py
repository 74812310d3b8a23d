"""Cost of the batched core step vs batch size B (N = 3, paper graph) and vs team
size N (B = 1; ``Topology.random(N, seed=0, mean_in_degree=3)`` for N > 3), for the
compiled kernels (numba) and the NumPy reference, with VMAS ``simple_spread`` (CPU, 1
torch thread) vs B as the peer when it is installed.  Interleaved runs, medians; saves a
PNG (two panels, µs per agent-step, log-log) and the numbers as JSON.

    python benchmarks/plot_scaling.py [--repeats 3] [--batches 1 16 256 1024 4096]
        [--teams 3 32 256 1024] [--out docs/results/benchmarks] [--smoke]

Each measured run starts from a reset (untimed) and steps with zero actions.
"""
from __future__ import annotations

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, base_parser, core_step_timer, machine_info, run, single_thread, vmas_simple_spread, positive_int  # noqa: E402

single_thread()

import time  # noqa: E402


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUDGET = 60_000  # agent-steps per measured run (clamped to 3 … 300 steps)


def _steps(agents_per_step, budget):
    return int(max(3, min(300, budget // agents_per_step)))


def _topology(n):
    from ftform_env.topology import Topology

    return Topology.paper() if n == 3 else Topology.random(n, seed=0, mean_in_degree=3.0)


def core_case(backend, B, n, budget):
    steps = _steps(B * n, budget)

    def setup():
        from ftform_env import kernels
        from ftform_env.config import WMRConfig
        from ftform_env.wmr import WMRBatch

        with kernels.use(backend):
            core = WMRBatch(WMRConfig.from_options(topology=_topology(n)), batch=B)
        if core.backend != backend:
            raise RuntimeError(f"backend {backend} not available")
        return core_step_timer(core, steps)

    return Case(f"{backend} B={B} N={n}", setup, "µs per agent-step", higher_is_better=False)


def vmas_case(B, budget, n=3):
    steps = _steps(B * n, budget)

    def setup():
        env, acts = vmas_simple_spread(B, n)

        def measure():
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(acts)
            return 1e6 * (time.perf_counter() - t0) / (steps * B * n)

        return measure

    return Case(f"vmas B={B} N={n}", setup, "µs per agent-step", higher_is_better=False)


def plot(data, b_grid, n_grid, path):
    """``data[(kind, B, N)]`` = µs per agent-step; left panel the (B, 3) points of
    ``b_grid`` (and every VMAS point), right panel the (1, N) points of ``n_grid``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_b, ax_n) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    style = {"numba": dict(marker="o", label="ours, compiled (numba)"), "numpy": dict(marker="s", ls="--", label="ours, NumPy reference"),
             "vmas": dict(marker="^", ls=":", label="VMAS simple_spread (CPU, 1 thread)")}
    for key, st in style.items():
        pts = sorted((B, v) for (k, B, n), v in data.items() if k == key and (key == "vmas" or (B, n) in b_grid))
        if pts:
            ax_b.plot(*zip(*pts), **st)
        pts = sorted((n, v) for (k, B, n), v in data.items() if k == key and (B, n) in n_grid)
        if pts and key != "vmas":
            ax_n.plot(*zip(*pts), **st)
    ax_b.set(xscale="log", yscale="log", xlabel="batch size B (teams), N = 3", ylabel="µs per agent-step",
             title="WMRBatch.step vs batch size")
    ax_n.set(xscale="log", yscale="log", xlabel="team size N (random digraph, mean in-degree 3), B = 1",
             ylabel="µs per agent-step", title="WMRBatch.step vs team size")
    for ax in (ax_b, ax_n):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    p = base_parser(__doc__, repeats=3)
    p.add_argument("--batches", type=positive_int, nargs="+", default=[1, 16, 256, 1024, 4096])
    p.add_argument("--teams", type=positive_int, nargs="+", default=[3, 32, 256, 1024])
    p.add_argument("--budget", type=positive_int, default=BUDGET, help="agent-steps per measured run")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "benchmarks"))
    p.add_argument("--no-vmas", action="store_true")
    args = p.parse_args(argv)
    batches = [1, 8] if args.smoke else args.batches
    teams = [3, 16] if args.smoke else args.teams
    budget = 500 if args.smoke else args.budget
    repeats = 1 if args.smoke else args.repeats
    b_grid = [(B, 3) for B in batches]
    n_grid = [(1, n) for n in teams]
    grid = list(dict.fromkeys(b_grid + n_grid))
    cases = [core_case(be, B, n, budget) for (B, n) in grid for be in ("numba", "numpy")]
    if not args.no_vmas:
        cases += [vmas_case(B, budget) for B in batches]
    res = run(cases, repeats, title=f"Cost vs B and N, {repeats} interleaved runs")
    res.report()
    data = {}
    table = []
    for c in cases:
        if c.name in res.samples:
            kind, rest = c.name.split(" ", 1)
            B, n = (int(x.split("=")[1]) for x in rest.split())
            data[(kind, B, n)] = res.median(c.name)
            table.append(dict(kind=kind, B=B, N=n, us_per_agent_step=res.median(c.name), samples=res.samples[c.name]))
    os.makedirs(args.out, exist_ok=True)
    png = os.path.join(args.out, "scaling.png")
    plot(data, b_grid, n_grid, png)
    with open(os.path.join(args.out, "scaling.json"), "w") as f:
        json.dump(dict(machine=machine_info(), rows=table, skipped=res.skipped), f, indent=2)
    print(f"wrote {png}")
    return res


if __name__ == "__main__":
    main()
