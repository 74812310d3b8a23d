#!/usr/bin/env bash
# RLlib against SB3 on the same residual task over training seeds (docs/scale.md, "RLlib
# against SB3 over seeds"): PPO residual on the default fixed-time baseline, ideal scenario,
# TIMESTEPS each, evaluated every EVERY steps on the evaluation seeds; then both sets of
# best/ checkpoints compared on 20 held-out seeds, and the learning curves of both.
#   FTFORM_RAY=.venv-ray/bin/ftform bash scripts/rllib_vs_sb3.sh [OUT] [TIMESTEPS] [EVERY]
# FTFORM runs the SB3 trainings and the comparison (default: ftform), FTFORM_RAY the RLlib
# ones (a venv with the ray extra).  SEEDS (default "0 1 2") are the training seeds.
# Finished runs (their last/ checkpoint) are kept, interrupted ones retrained; comparisons and
# curves are replaced.
set -euo pipefail
OUT=${1:-docs/results/rllib_vs_sb3}
TS=${2:-300000}
EVERY=${3:-60000}
SEEDS=${SEEDS:-0 1 2}
FTFORM=${FTFORM:-ftform}
FTFORM_RAY=${FTFORM_RAY:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg
mkdir -p "$OUT"
# shellcheck source=scripts/train_run.sh
. "$(dirname "$0")/train_run.sh"
for seed in $SEEDS; do
  # shellcheck disable=SC2086
  train_run "$OUT/rllib_seed$seed" $FTFORM_RAY train --engine rllib --num-env-runners 2 --scenario ideal \
      --timesteps "$TS" --eval-every "$EVERY" --seed "$seed" > "$OUT/rllib_seed$seed.log" 2>&1
  echo "rllib seed $seed: $(python3 -c "import json,sys; c=json.load(open(sys.argv[1])); print(round(c.get('wall_time_s', float('nan')), 1), 's')" "$OUT/rllib_seed$seed/config.json")"
  # shellcheck disable=SC2086
  # the PPO settings of the committed comparison (before the no-drift recipe became the default, docs/drift.md)
  train_run "$OUT/sb3_seed$seed" $FTFORM train --algo ppo --scenario ideal --timesteps "$TS" --eval-every "$EVERY" \
      --hp n_steps=256 --hp gae_lambda=0.95 --hp clip_range=0.2 --seed "$seed" > "$OUT/sb3_seed$seed.log" 2>&1
  echo "sb3 seed $seed done"
done
best=()
for seed in $SEEDS; do best+=("$OUT/rllib_seed$seed/best" "$OUT/sb3_seed$seed/best"); done
$FTFORM compare "${best[@]}" --seeds 20 --out "$OUT/compare" --overwrite --no-progress > /dev/null
runs=()
for seed in $SEEDS; do runs+=("$OUT/rllib_seed$seed" "$OUT/sb3_seed$seed"); done
$FTFORM curves "${runs[@]}" --out "$OUT/curves" --overwrite > /dev/null
echo "wrote $OUT/compare and $OUT/curves"
