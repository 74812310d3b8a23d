#!/usr/bin/env bash
# The learned-agent study of docs/results.md ("Learned residual agents"): train every
# configuration on SEEDS training seeds (default 0 1 2), compare every checkpoint with the
# default AND the tuned scripted baselines (baselines/presets, bash scripts/tune_baselines.sh)
# on 20 held-out seeds per scenario, then aggregate over the training seeds with rliable
# (IQM, stratified-bootstrap CIs, probability of improvement over the tuned fixed-time row).
#   bash scripts/train_and_compare.sh [OUT] [TIMESTEPS_SCALE]   (default OUT=docs/results/agents, scale 1)
#   SEEDS="0 1 2" bash scripts/train_and_compare.sh             (the training seeds; >= 3 for reported agents)
# TIMESTEPS_SCALE < 1 shortens every run (a smoke: 0.001).  Runs one process at a time
# (torch on one thread); at scale 1 about 75 minutes per seed on a 2-core CPU.
# Training runs of OUT are never replaced: a configuration/seed whose run directory already
# holds a run is skipped (remove it to retrain); the comparisons and aggregates are replaced.
set -euo pipefail
OUT=${1:-docs/results/agents}
SCALE=${2:-1}
SEEDS=${SEEDS:-0 1 2}
FTFORM=${FTFORM:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
steps() { python3 -c "import sys; print(max(1, int(float(sys.argv[1]) * float(sys.argv[2]))))" "$1" "$SCALE"; }

# name scenario timesteps eval_every extra flags...
CONFIGS=(
  "ppo_residual_realistic qbot_realistic 10000000 500000 --algo ppo"
  "sac_residual_realistic qbot_realistic 1200000 100000 --algo sac"
  "ppo_pure_realistic qbot_realistic 10000000 500000 --algo ppo --pure-rl"
  "ppo_residual_ideal ideal 5000000 500000 --algo ppo"
  # the position error weighted 4x in the training reward (J unchanged)
  "ppo_residual_realistic_w4 qbot_realistic 10000000 500000 --algo ppo --tracking-weight 4"
  "ppo_residual_ideal_w4 ideal 5000000 500000 --algo ppo --tracking-weight 4"
)
for cfg in "${CONFIGS[@]}"; do
  read -r name scenario ts every extra <<<"$cfg"
  for seed in $SEEDS; do
    run="$OUT/${name}_seed${seed}"
    if [ -f "$run/config.json" ]; then echo "skip $run (already trained)"; continue; fi
    # shellcheck disable=SC2086
    $FTFORM train $extra --scenario "$scenario" --timesteps "$(steps "$ts")" --seed "$seed" \
      --eval-every "$(steps "$every")" --out "$run" --no-progress
  done
done
best() { for s in $SEEDS; do echo "$OUT/$1_seed$s/best"; done; }
# shellcheck disable=SC2046
$FTFORM compare --scenario qbot_realistic --seeds 20 --out "$OUT/compare_realistic" --overwrite --no-progress \
  $(best ppo_residual_realistic) $(best ppo_residual_realistic_w4) $(best sac_residual_realistic) $(best ppo_pure_realistic)
# shellcheck disable=SC2046
$FTFORM compare --scenario ideal --seeds 20 --out "$OUT/compare_ideal" --overwrite --no-progress \
  $(best ppo_residual_ideal) $(best ppo_residual_ideal_w4)
$FTFORM aggregate "$OUT/compare_realistic/compare.json" "$OUT/compare_ideal/compare.json" --out "$OUT/aggregate" --overwrite
