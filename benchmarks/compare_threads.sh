#!/usr/bin/env bash
# The threaded batch step of two commits against each other: core.step of the WMR team at
# B = 4096 (N = 3) with 1 and 2 threads, µs per agent-step (median of 9 runs of 20 steps),
# in fresh processes, the commits alternated ROUNDS times.
#
#   bash benchmarks/compare_threads.sh OLD_REV [NEW_REV] [ROUNDS]     (NEW_REV: the work tree)
set -euo pipefail
default_rounds=5
source "$(dirname "$0")/_two_commits.sh"
export OMP_NUM_THREADS=1
cat > "$work/rate.py" <<'PY'
import time
import numpy as np
from ftform_env.config import WMRConfig
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch
B, out = 4096, []
for threads in (1, 2):
    core = WMRBatch(WMRConfig.from_options(num_threads=threads, max_cycles=10**8), batch=B)
    core.reset(None, [spawn_streams(s) for s in range(B)])
    a = np.zeros((B, core.n, core.action_dim))
    core.step(a)
    runs = []
    for _ in range(9):
        t0 = time.perf_counter()
        for _ in range(20):
            core.step(a)
        runs.append((time.perf_counter() - t0) / 20 / (B * core.n) * 1e6)
    out.append(sorted(runs)[4])
print(f"{out[0]:.4f} {out[1]:.4f}")
PY
for side in old new; do root=$work/old; [ "$side" = new ] && root=$newroot; (cd "$root" && PYTHONPATH=$root "$py" "$work/rate.py" >/dev/null); done  # compile
echo "| round | old 1 thread | old 2 threads | new 1 thread | new 2 threads |"
echo "|---|---|---|---|---|"
for r in $(seq "$rounds"); do
  o=$(cd "$work/old" && PYTHONPATH=$work/old "$py" "$work/rate.py")
  n=$(cd "$newroot" && PYTHONPATH=$newroot "$py" "$work/rate.py")
  echo "| $r | ${o% *} | ${o#* } | ${n% *} | ${n#* } |"
done
