#!/usr/bin/env bash
# Pure RL that learns (docs/results.md, "Pure RL"): PPO with no baseline, its action 0.1 of
# the input range (--alpha 0.1), the training reward scaled by 0.01 (--reward-scale 0.01),
# the body-frame features (--body-frame) and the hold penalty, 10 M timesteps (× the scale) on
# SEEDS training seeds per scenario; then ftform compare on the 20 held-out seeds (with the
# zero-input row: the pure agents' initial policy), ftform aggregate (rliable) and the curves.
#   bash scripts/pure_rl.sh [OUT] [TIMESTEPS_SCALE]     (default OUT=docs/results/pure, scale 1)
#   SEEDS="0 1 2" SCENARIOS="ideal qbot_realistic" JOBS=2 bash scripts/pure_rl.sh
#   EVAL_SEEDS=8 COMPARE_SEEDS=20: episodes per training evaluation and per compared policy
#   BODY=0: the ablation without --body-frame (runs named ppo_pure_world_*, OUT default docs/results/pure_world)
#   ALPHA=0.1 RSCALE=0.01: the action scale (--alpha) and the reward scale (--reward-scale), for the probes
# A run whose directory holds a finished run (last/) is skipped; an interrupted one is
# retrained; the comparisons and aggregates are replaced.  JOBS trainings run at once (one
# torch thread each; default 1).
set -euo pipefail
BODY=${BODY:-1}
if [ "$BODY" = 1 ]; then FRAME=body FLAG=--body-frame; else FRAME=world FLAG=; fi
OUT=${1:-docs/results/pure$([ "$BODY" = 1 ] || echo _world)}
SCALE=${2:-1}
SEEDS=${SEEDS:-0 1 2}
SCENARIOS=${SCENARIOS:-ideal qbot_realistic}
JOBS=${JOBS:-1}
EVAL_SEEDS=${EVAL_SEEDS:-8}
COMPARE_SEEDS=${COMPARE_SEEDS:-20}
ALPHA=${ALPHA:-0.1}
RSCALE=${RSCALE:-0.01}
FTFORM=${FTFORM:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
# shellcheck source=scripts/train_run.sh
. "$(dirname "$0")/train_run.sh"
name() { echo "ppo_pure_${FRAME}_$1"; }
one() {  # one() SCENARIO SEED
  # shellcheck disable=SC2086
  train_run "$OUT/$(name "$1")_seed$2" $FTFORM train --algo ppo --pure-rl --alpha "$ALPHA" --reward-scale "$RSCALE" $FLAG \
    --divergence-penalty hold --scenario "$1" --timesteps "$(steps 10000000)" --seed "$2" --eval-every "$(steps 1000000)" \
    --eval-seeds "$EVAL_SEEDS"
}
running=0
for scen in $SCENARIOS; do
  for seed in $SEEDS; do
    one "$scen" "$seed" &
    running=$((running + 1))
    if [ "$running" -ge "$JOBS" ]; then wait -n; running=$((running - 1)); fi
  done
done
while [ "$running" -gt 0 ]; do wait -n; running=$((running - 1)); done  # a failed training stops the script
for scen in $SCENARIOS; do
  best=() last=() runs=()
  for s in $SEEDS; do
    best+=("$OUT/$(name "$scen")_seed$s/best"); last+=("$OUT/$(name "$scen")_seed$s/last"); runs+=("$OUT/$(name "$scen")_seed$s")
  done
  $FTFORM compare --scenario "$scen" --seeds "$COMPARE_SEEDS" --out "$OUT/compare_$scen" --overwrite --no-progress "${best[@]}"
  $FTFORM compare --scenario "$scen" --seeds "$COMPARE_SEEDS" --out "$OUT/compare_${scen}_last" --overwrite --no-progress --no-plots "${last[@]}"
  $FTFORM aggregate "$OUT/compare_$scen/compare.json" --out "$OUT/aggregate_$scen" --overwrite
  $FTFORM curves "${runs[@]}" --out "$OUT/curves_$scen" --overwrite
done
