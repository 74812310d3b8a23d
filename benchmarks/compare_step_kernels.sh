#!/usr/bin/env bash
# The step and act kernels of two commits against each other: bench_step_kernels.py (this
# tree's copy, so both sides time the same cases) runs alternately on each (old, new,
# old, new, ...), ROUNDS times, each run in a fresh process.  Prints per case the median
# over all runs of µs per call on each side and new / old.
#
#   bash benchmarks/compare_step_kernels.sh OLD_REV [NEW_REV] [ROUNDS]     (NEW_REV: the work tree)
set -euo pipefail
default_rounds=5
source "$(dirname "$0")/_two_commits.sh"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg
bench=$repo/benchmarks/bench_step_kernels.py
for r in $(seq "$rounds"); do
  for side in old new; do
    root=$work/old; [ "$side" = new ] && root=$newroot
    echo "round $r/$rounds: $side" >&2
    (cd "$root" && PYTHONPATH=$root "$py" "$bench" --repeats 5 --json "$work/${side}_$r.json" >/dev/null)
  done
done
"$py" - "$work" "$old" "${new:-work tree}" "$rounds" <<'PY'
import glob, json, statistics, sys
work, old, new, rounds = sys.argv[1:]
print(f"{old} (old) vs {new} (new), {rounds} rounds x 5 repeats, µs per call (medians)")
print("| case | old | new | new / old |")
print("|---|---|---|---|")
runs = {side: [json.load(open(f)) for f in sorted(glob.glob(f"{work}/{side}_*.json"))] for side in ("old", "new")}
for case in runs["new"][0]:
    o = statistics.median([t for run in runs["old"] for t in run[case]])
    n = statistics.median([t for run in runs["new"] for t in run[case]])
    print(f"| {case} | {o:.1f} | {n:.1f} | {n / o:.3f} |")
PY
