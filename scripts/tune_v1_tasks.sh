#!/usr/bin/env bash
# The per-task presets of ftform-bench v1's references (docs/benchmark.md, "The reference of
# each v1 task"): one Optuna study of a scripted law (LAW, default tracking; fixed-time and
# linear work the same way) per WMR task of v1, inside the QBot 2e
# limits (ftform tune prunes every sample that leaves them from the 512 box corners or sits at
# an acceleration limit on more than 2 % of the steps), on the task's 8 selection seeds
# 5100000-5100007, warm-started from the default set and the two scenario presets; the best
# set is re-evaluated on 1000000-1000019 and written to baselines/presets/<task>.json
# (registered as <law>:tuned:<task>).  One job at a time.
#   [LAW=tracking] bash scripts/tune_v1_tasks.sh [OUT] [TRIALS] [TASK ...]   (default OUT=docs/results/tune/v1, TRIALS=80, every WMR task)
# The Optuna studies are the SQLite files OUT/<task>_<law>/study.db (not committed).
set -euo pipefail
OUT=${1:-docs/results/tune/v1}
TRIALS=${2:-80}
LAW=${LAW:-tracking}
shift $(( $# > 2 ? 2 : $# ))
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
FTFORM=${FTFORM:-ftform}
TASKS=${*:-$(python -c "from agents.tune import tune_tasks; print(' '.join(tune_tasks()))")}
for task in $TASKS; do
  start=$(date +%s)
  $FTFORM tune --task "$task" --law "$LAW" --trials "$TRIALS" --seeds 8 --seed-base 5100000 \
    --eval-seeds 20 --eval-seed-base 1000000 --sampler-seed 0 --out "$OUT/${task}_${LAW}" \
    --preset-dir baselines/presets --overwrite --no-progress > /dev/null
  echo "$task $LAW: $(( $(date +%s) - start )) s, $(python -c "import json,sys; d=json.load(open(sys.argv[1])); print(f\"best J {d['best']['value']:.4f} (default {d['best']['default_value']:.4f}) on the selection seeds\")" "$OUT/${task}_${LAW}/tune.json")"
done
