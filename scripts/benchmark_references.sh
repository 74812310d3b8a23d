#!/usr/bin/env bash
# The reference scores of docs/benchmark.md: the scripted baselines (and any checkpoints
# given) scored on ftform-bench v0 and on v0-smoke (the data tests/ftform_env/test_benchmark_suite.py
# re-scores), after checking that the suite's anchors still reproduce bit for bit; then the
# same for v1 and v1-smoke (tests/agents/test_benchmark_v1.py), with v1's ceilings.
#   bash scripts/benchmark_references.sh [CHECKPOINT_DIR ...]
# SUITES="v0 v1" chooses the suites (default both).  V1_BUILD=1 first rebuilds v1's data:
# the reference selection (docs/results/benchmark/v1/selection.json, the QBot-limit check of
# every candidate) and the anchors (printed as the literals of ftform_env/benchmarks.py),
# then, after the runs, the ceilings (docs/results/benchmark/v1/ceilings.json and literals).
# Output: docs/results/benchmark/<suite>/<name>/{benchmark.json,benchmark.md,scores.png};
# <name> is the baseline name with ':' -> '_' (fixed_time:tuned -> fixed_time_tuned), or
# for a checkpoint <run>_<best|last> (…/ppo_residual_ideal_seed0/best -> ppo_residual_ideal_seed0_best).
# Set FTFORM to choose the command (default: python -m agents.cli); CHECK_ANCHORS=0 skips the
# anchor check (a minute of CPU) when the anchors were just measured.
set -euo pipefail
OUT=${OUT:-docs/results/benchmark}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg
FTFORM=${FTFORM:-python -m agents.cli}
BASELINES="zero fixed_time fixed_time:tuned linear linear:tuned"
SUITES=${SUITES:-v0 v1}
if [[ " $SUITES " != *" v0 "* ]]; then V0=""; else V0=1; fi
# the anchors (zero and reference policy per task) must not have moved
for suite in $([ "${CHECK_ANCHORS:-1}" = 0 ] || [ -z "$V0" ] || echo v0-smoke v0); do
  python -c "import sys; from agents.benchmark import check_anchors; check_anchors(sys.argv[1])" "$suite"
done
for suite in $([ -z "$V0" ] || echo v0-smoke v0); do
  for policy in $BASELINES; do
    name=${policy//:/_}
    plots=$([ "$suite" = v0 ] && echo "" || echo "--no-plots")
    start=$(date +%s.%N)
    $FTFORM benchmark "$policy" --suite "$suite" --out "$OUT/$suite/$name" --overwrite --no-progress $plots > /dev/null
    echo "$suite $policy: $(python -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)") s wall"
  done
done
for ckpt in "$@"; do
  ckpt=${ckpt%/}
  name="$(basename "$(dirname "$ckpt")")_$(basename "$ckpt")"
  $FTFORM benchmark "$ckpt" --suite v0 --out "$OUT/v0/$name" --overwrite --no-progress > /dev/null
  echo "v0 $ckpt -> $OUT/v0/$name"
done
# the tables of docs/benchmark.md ("Reference scores (v0)") and the candidate score scales on v0
[ -z "$V0" ] || python - "$OUT/v0" $BASELINES <<'PY'
import json, sys
from pathlib import Path
from agents.benchmark import reference_tables, scale_comparison
out, names = Path(sys.argv[1]), sys.argv[2:]
docs = [json.loads((out / n.replace(":", "_") / "benchmark.json").read_text()) for n in names]
print(reference_tables(docs))
print()
print(scale_comparison([d for d in docs if d["policy"]["spec"] != "zero"]))
PY

[[ " $SUITES " == *" v1 "* ]] || exit 0
# ---------------------------------------------------------------- v1
V1_POLICIES="zero reference fixed_time fixed_time:tuned linear linear:tuned tracking tracking:tuned fixed_time:aggressive"
name_of() { local n=${1##*:}; case "$1" in *.*:*) echo "$n" ;; *) echo "${1//:/_}" ;; esac; }
if [ "${V1_BUILD:-0}" = 1 ]; then
  python - "$OUT/v1" <<'PY'
import json, sys, time
from pathlib import Path
from agents.benchmark import measure_draft_anchors, select_references, suite_literals
from baselines.io import write_json
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
t0 = time.time()
sel = select_references("v1", progress=True)
write_json(out / "selection.json", sel)
refs = {t: r["reference"] for t, r in sel["tasks"].items()}
anchors = {v: measure_draft_anchors(v, refs) for v in ("v1", "v1-smoke")}
write_json(out / "anchors.json", {"references": refs, "anchors": anchors})
print(suite_literals(sel, anchors))
print(f"selection and anchors: {time.time() - t0:.0f} s", file=sys.stderr)
PY
  echo "paste the literals above into ftform_env/benchmarks.py, then run again with V1_BUILD=0 (or CEILINGS=1)" >&2
  exit 0
fi
for suite in $([ "${CHECK_ANCHORS:-1}" = 0 ] || echo v1-smoke v1); do
  python -c "import sys; from agents.benchmark import check_anchors; check_anchors(sys.argv[1])" "$suite"
done
for policy in zero fixed_time; do
  $FTFORM benchmark "$policy" --suite v1-smoke --out "$OUT/v1-smoke/$(name_of "$policy")" --overwrite --no-progress \
    --no-plots > /dev/null
done
for policy in $V1_POLICIES; do
  start=$(date +%s.%N)
  $FTFORM benchmark "$policy" --suite v1 --out "$OUT/v1/$(name_of "$policy")" --overwrite --no-progress > /dev/null
  echo "v1 $policy: $(python -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)") s wall"
done
# re-scoring on other seeds: the anchors re-measured there
$FTFORM benchmark fixed_time --suite v1 --seed-base 7000000 --out "$OUT/v1/fixed_time_seed7000000" --overwrite \
  --no-progress > /dev/null
names=""; for p in $V1_POLICIES; do names="$names $(name_of "$p")"; done
CEILINGS=${CEILINGS:-0} python - "$OUT/v1" $names <<'PY'
import json, os, sys
from pathlib import Path
from agents.benchmark import measure_ceilings, reference_tables, seed_table, suite_literals
from baselines.io import write_json
out, names = Path(sys.argv[1]), sys.argv[2:]
docs = [json.loads((out / n / "benchmark.json").read_text()) for n in names]
if os.environ["CEILINGS"] == "1":  # the ceilings (relaxations run the strongest shipped laws)
    ceil = measure_ceilings("v1", docs, progress=True)
    write_json(out / "ceilings.json", ceil)
    print(suite_literals(None, {}, ceil))
print(reference_tables(docs))
by = dict(zip(names, docs))
other = json.loads((out / "fixed_time_seed7000000" / "benchmark.json").read_text())
print()
print(seed_table(by["fixed_time"], other, by["zero"], by["reference"]))
PY
