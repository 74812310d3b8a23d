#!/usr/bin/env bash
# Speed of two commits against each other: the single-env and batched benchmarks run
# alternately on each (old, new, old, new, ...), ROUNDS times; every run's ratios
# (ours / Pendulum, ours / VMAS) are within that run, so the load of the machine hits
# each side alike.  Prints the median ratio per side and new / old.
#
#   bash benchmarks/compare_commits.sh OLD_REV [NEW_REV] [ROUNDS]     (NEW_REV: the work tree)
set -euo pipefail
default_rounds=3
source "$(dirname "$0")/_two_commits.sh"
export OMP_NUM_THREADS=1 MPLBACKEND=Agg
for r in $(seq "$rounds"); do
  for side in old new; do
    root=$work/old; [ "$side" = new ] && root=$newroot
    echo "round $r/$rounds: $side" >&2
    (cd "$root" && PYTHONPATH=$root "$py" benchmarks/bench_single_env.py --repeats 5 --steps 2000 --json "$work/single_${side}_$r.json" >/dev/null)
    (cd "$root" && PYTHONPATH=$root "$py" benchmarks/bench_batched.py --repeats 3 --sizes 1024 4096 --steps 30 --json "$work/batched_${side}_$r.json" >/dev/null)
  done
done
"$py" - "$work" <<'PY'
import glob, json, statistics, sys
work = sys.argv[1]
print("| benchmark | ratio | old (median) | new (median) | new / old |")
print("|---|---|---|---|---|")
for kind in ("single", "batched"):
    rows = {}
    for side in ("old", "new"):
        for f in sorted(glob.glob(f"{work}/{kind}_{side}_*.json")):
            for r in json.load(open(f))["ratios"]:
                if r["value"] is not None:
                    rows.setdefault(r["label"], {}).setdefault(side, []).append(r["value"])
    for label, v in rows.items():
        if "old" in v and "new" in v:
            o, n = statistics.median(v["old"]), statistics.median(v["new"])
            print(f"| {kind} | {label} | {o:.3f} | {n:.3f} | {n / o:.3f} |")
PY
