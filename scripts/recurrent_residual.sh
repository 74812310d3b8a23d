#!/usr/bin/env bash
# The recurrent residual of docs/results.md ("A residual with memory"): sb3-contrib's
# RecurrentPPO (an LSTM of 32 units before the actor's and the critic's 64×64 MLPs) on the
# residual over the TUNED fixed-time baseline in qbot_realistic, with the budget and the
# settings of ppo_residual_tuned_realistic in scripts/train_and_compare.sh (3 M timesteps,
# evaluation every 300 000, lr 1e-4, log-std −3, GAE λ = 1, the hold penalty), on SEEDS
# training seeds; then ftform compare on the 20 held-out seeds and ftform aggregate (rliable).
#   bash scripts/recurrent_residual.sh [OUT] [TIMESTEPS_SCALE]   (default OUT=docs/results/recurrent, scale 1)
#   SEEDS="0 1 2" bash scripts/recurrent_residual.sh
# A seed whose run directory holds a finished run (last/) is skipped; an interrupted one is
# retrained; the comparison and the aggregate are replaced.  One training at a time.
set -euo pipefail
OUT=${1:-docs/results/recurrent}
SCALE=${2:-1}
SEEDS=${SEEDS:-0 1 2}
FTFORM=${FTFORM:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
# shellcheck source=scripts/train_run.sh
. "$(dirname "$0")/train_run.sh"
NAME=rppo_residual_tuned_realistic
for seed in $SEEDS; do
  # shellcheck disable=SC2086
  train_run "$OUT/${NAME}_seed${seed}" $FTFORM train --algo recurrent_ppo --baseline-params tuned --divergence-penalty hold \
    --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0 \
    --scenario qbot_realistic --timesteps "$(steps 3000000)" --seed "$seed" --eval-every "$(steps 300000)"
done
best=()
for s in $SEEDS; do best+=("$OUT/${NAME}_seed$s/best"); done
$FTFORM compare --scenario qbot_realistic --seeds 20 --out "$OUT/compare_realistic" --overwrite --no-progress "${best[@]}"
# the final checkpoints too: where training ends, not only its best evaluation
last=()
for s in $SEEDS; do last+=("$OUT/${NAME}_seed$s/last"); done
$FTFORM compare --scenario qbot_realistic --seeds 20 --out "$OUT/compare_realistic_last" --overwrite --no-progress --no-plots \
  "${last[@]}"
$FTFORM aggregate "$OUT/compare_realistic/compare.json" --out "$OUT/aggregate" --overwrite
runs=()
for s in $SEEDS; do runs+=("$OUT/${NAME}_seed$s"); done
$FTFORM curves "${runs[@]}" --out "$OUT/curves" --overwrite
