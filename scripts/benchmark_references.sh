#!/usr/bin/env bash
# The reference scores of docs/benchmark.md: the scripted baselines (and any checkpoints
# given) scored on ftform-bench v0 and on v0-smoke (the data tests/ftform_env/test_benchmark_suite.py
# re-scores), after checking that the suite's anchors still reproduce bit for bit.
#   bash scripts/benchmark_references.sh [CHECKPOINT_DIR ...]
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
# the anchors (zero and reference policy per task) must not have moved
for suite in $([ "${CHECK_ANCHORS:-1}" = 0 ] || echo v0-smoke v0); do
  python -c "import sys; from agents.benchmark import check_anchors; check_anchors(sys.argv[1])" "$suite"
done
for suite in v0-smoke v0; do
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
# the tables of docs/benchmark.md ("Reference scores (v0)")
python - "$OUT/v0" $BASELINES <<'PY'
import json, sys
from pathlib import Path
from agents.benchmark import reference_tables
out, names = Path(sys.argv[1]), sys.argv[2:]
print(reference_tables([json.loads((out / n.replace(":", "_") / "benchmark.json").read_text()) for n in names]))
PY
