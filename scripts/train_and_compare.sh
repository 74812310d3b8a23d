#!/usr/bin/env bash
# The learned-agent study of docs/results.md ("Learned residual agents"): train every
# configuration on SEEDS training seeds (default 0 1 2), compare every checkpoint with the
# default AND the tuned scripted baselines (baselines/presets, bash scripts/tune_baselines.sh)
# on 20 held-out seeds per scenario, then aggregate over the training seeds with rliable
# (IQM, stratified-bootstrap CIs, probability of improvement over the tuned fixed-time row).
#   bash scripts/train_and_compare.sh [OUT] [TIMESTEPS_SCALE]   (default OUT=docs/results/agents, scale 1)
#   SEEDS="0 1 2" bash scripts/train_and_compare.sh             (the training seeds; >= 3 for reported agents)
# TIMESTEPS_SCALE < 1 shortens every run (a smoke: 0.001).  Runs one process at a time
# (torch on one thread); JOBS=2 runs two trainings at once (one per core).
# Finished training runs of OUT are never replaced: a configuration/seed whose run directory
# holds a finished run (its last/ checkpoint) is skipped (remove it to retrain); an
# interrupted one is retrained; the comparisons, aggregates and curves are replaced.
set -euo pipefail
OUT=${1:-docs/results/agents}
SCALE=${2:-1}
SEEDS=${SEEDS:-0 1 2}
FTFORM=${FTFORM:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
# shellcheck source=scripts/train_run.sh
. "$(dirname "$0")/train_run.sh"

# name scenario timesteps eval_every extra flags...
# The residual on the tuned baseline (docs/results.md: with PPO's defaults it drifts away from
# the tuned optimum; Monte-Carlo returns and a small exploration noise keep it near it).
# The committed runs were trained before ftform train's PPO defaults became the no-drift recipe
# (docs/drift.md): V0 pins the PPO settings they used (agents.train.PPO_V0_HYPERPARAMS).
V0="--hp n_steps=256 --hp gae_lambda=0.95 --hp clip_range=0.2"
NEAR_OPT="$V0 --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0"
CONFIGS=(
  "ppo_residual_tuned_realistic qbot_realistic 3000000 300000 --algo ppo --baseline-params tuned --divergence-penalty hold $NEAR_OPT"
  "ppo_residual_tuned_ideal ideal 3000000 300000 --algo ppo --baseline-params tuned --divergence-penalty hold $NEAR_OPT"
  # the residual on the default (untuned) baseline, PPO's defaults
  "ppo_residual_default_realistic qbot_realistic 4000000 400000 --algo ppo --divergence-penalty hold $V0"
  # pure RL (the network's action is the whole input; evaluated often: in the probes its
  # only improvement came early, docs/results/probes)
  "ppo_pure_ideal ideal 2000000 100000 --algo ppo --pure-rl --divergence-penalty hold"
  "ppo_pure_realistic qbot_realistic 2000000 100000 --algo ppo --pure-rl --divergence-penalty hold"
)
JOBS=${JOBS:-1}
running=0
for cfg in "${CONFIGS[@]}"; do
  read -r name scenario ts every extra <<<"$cfg"
  for seed in $SEEDS; do
    run="$OUT/${name}_seed${seed}"
    if [ -d "$run/last" ]; then echo "skip $run (already trained)"; continue; fi
    # shellcheck disable=SC2086
    train_run "$run" $FTFORM train $extra --scenario "$scenario" --timesteps "$(steps "$ts")" --seed "$seed" \
      --eval-every "$(steps "$every")" &
    running=$((running + 1))
    if [ "$running" -ge "$JOBS" ]; then wait -n; running=$((running - 1)); fi
  done
done
wait
best() { for s in $SEEDS; do echo "$OUT/$1_seed$s/best"; done; }
runs() { for c in "$@"; do for s in $SEEDS; do echo "$OUT/${c}_seed$s"; done; done; }
# shellcheck disable=SC2046
$FTFORM compare --scenario qbot_realistic --seeds 20 --out "$OUT/compare_realistic" --overwrite --no-progress \
  $(best ppo_residual_tuned_realistic) $(best ppo_residual_default_realistic) $(best ppo_pure_realistic)
# shellcheck disable=SC2046
$FTFORM compare --scenario ideal --seeds 20 --out "$OUT/compare_ideal" --overwrite --no-progress \
  $(best ppo_residual_tuned_ideal) $(best ppo_pure_ideal)
$FTFORM aggregate "$OUT/compare_realistic/compare.json" "$OUT/compare_ideal/compare.json" --out "$OUT/aggregate" --overwrite
# shellcheck disable=SC2046
$FTFORM curves $(runs ppo_residual_tuned_realistic ppo_residual_tuned_ideal ppo_residual_default_realistic ppo_pure_ideal ppo_pure_realistic) \
  --out "$OUT/curves" --overwrite
