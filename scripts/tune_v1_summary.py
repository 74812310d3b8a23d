"""The table of the per-task tuning studies of ftform-bench v1 (scripts/tune_v1_tasks.sh).

    python scripts/tune_v1_summary.py [DIR] [--overwrite]     (default DIR=docs/results/tune/v1)

Reads every ``DIR/<task>_<law>/tune.json`` and writes ``DIR/summary.md`` (the table of
docs/benchmark.md, "Per-task tuning"): the trials, the best set's J on the selection
seeds against the default set's, which trial won (the first four trials of a task's study
are its warm starts: the default set, the smoothed default, the ideal and the
qbot_realistic presets), and the held-out evaluation (paired ΔJ, tuned − default).
An existing summary is replaced only with ``--overwrite``; a directory without studies
exits 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: the enqueue order of agents.tune.tune's warm starts for a task
WARM_STARTS = ("the default set", "the smoothed default", "the ideal preset", "the qbot_realistic preset")


def rows(directory: Path):
    out = []
    for f in sorted(directory.glob("*_*/tune.json")):
        d = json.loads(f.read_text())
        b, ev, tr = d["best"], d.get("evaluation", {}), d["trials"]
        n = int(b["number"])
        won = f"#{n}" + (f" ({WARM_STARTS[n]})" if n < len(WARM_STARTS) else "")
        held = ""
        if ev:
            pd = ev["paired_delta_cost"]
            held = (f"{ev['default']['cost']['mean']:.4g} → {ev['tuned']['cost']['mean']:.4g} "
                    f"(ΔJ {pd['mean']:+.4g} ± {pd['ci95']:.2g})")
        out.append(f"| `{d['scenario']}` | {d['law']} | {tr['total']} ({tr['complete']} complete, "
                   f"{tr['pruned_infeasible']} outside the limits) | {b['default_value']:.4g} | {b['value']:.4g} | {won} | "
                   f"{held} | {d['wall_time_s_this_worker']:.0f} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("directory", nargs="?", type=Path, default=Path("docs/results/tune/v1"))
    ap.add_argument("--overwrite", action="store_true", help="replace an existing summary.md")
    args = ap.parse_args(argv)
    body = rows(args.directory)
    if not body:
        ap.exit(2, f"{ap.prog}: error: no <task>_<law>/tune.json under {args.directory}\n")
    target = args.directory / "summary.md"
    if target.exists() and not args.overwrite:
        ap.exit(2, f"{ap.prog}: error: {target} exists; pass --overwrite to replace it\n")
    head = ["| task | law | trials | J default (selection seeds) | J tuned (selection seeds) | best trial | "
            "held-out 1000000 … 1000019: J default → tuned (paired ΔJ, 95 % CI) | wall [s] |",
            "|---|---|---|---|---|---|---|---|"]
    target.write_text("\n".join(head + body) + "\n")
    print("\n".join(head + body))
    return 0


if __name__ == "__main__":
    sys.exit(main())
