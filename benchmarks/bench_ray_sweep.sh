#!/usr/bin/env bash
# ftform robustness serially and on Ray (2 local CPUs), alternated ROUNDS times, wall time of
# the whole command (Ray's start included); checks that every run's rows are identical.
#
#   bash benchmarks/bench_ray_sweep.sh [ROUNDS] [SEEDS] [DURATION]   (needs the ray extra; FTFORM=path to ftform)
# DURATION: simulated seconds per run (default 20, the command's default); 0.5 with 1 seed
# measures the fixed costs (imports, figures, Ray's start).
set -euo pipefail
rounds=${1:-2}
seeds=${2:-10}
duration=${3:-20}
ftform=${FTFORM:-ftform}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
echo "| round | serial [s] | Ray, 2 CPUs [s] | serial / Ray | 1-min load before |"
echo "|---|---|---|---|---|"
for r in $(seq "$rounds"); do
  load=$(cut -d' ' -f1 /proc/loadavg)
  t0=$(date +%s.%N)
  "$ftform" robustness --out "$work/serial_$r" --seeds "$seeds" --duration "$duration" --overwrite > /dev/null 2>&1
  t1=$(date +%s.%N)
  "$ftform" robustness --out "$work/ray_$r" --seeds "$seeds" --duration "$duration" --overwrite --ray --ray-cpus 2 > /dev/null 2>&1
  t2=$(date +%s.%N)
  python3 - "$work/serial_$r" "$work/ray_$r" "$work/serial_1" <<'PY'
import json, pathlib, sys
def rows(d):
    f = next(pathlib.Path(d).glob("*.json"))
    doc = json.loads(f.read_text())
    return json.dumps(doc.get("rows", doc.get("results")), sort_keys=True)
a, b, c = (rows(d) for d in sys.argv[1:])
assert a == b == c, "the Ray and serial rows differ"
PY
  python3 -c "s=$t1-$t0; r=$t2-$t1; print(f'| $r | {s:.1f} | {r:.1f} | {s/r:.2f} | $load |')"
done
echo "every run's rows identical"
