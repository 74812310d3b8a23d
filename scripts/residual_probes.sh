#!/usr/bin/env bash
# Single-seed probes behind the training settings of scripts/train_and_compare.sh
# (docs/results.md, "What was tried"): PPO on the residual over the TUNED fixed-time
# baseline, and pure RL, under several hyperparameters; training seed 0, evaluation J on
# the 8 evaluation seeds every 300 000 transitions (ftform curves summarises them).
#   bash scripts/residual_probes.sh [OUT]      (default OUT=docs/results/probes; ≈ 3–5 min per run on one core)
# A run whose directory already holds a run is skipped.  The committed directories hold
# config.json and eval.json only (no checkpoints); runs stopped early hold the
# evaluations up to where they stopped.
set -euo pipefail
OUT=${1:-docs/results/probes}
FTFORM=${FTFORM:-ftform}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
# the probes were run with the PPO settings before the no-drift recipe became the default
# (docs/drift.md; agents.train.PPO_V0_HYPERPARAMS): pinned here so that a rerun reproduces them
V0="--hp n_steps=256 --hp gae_lambda=0.95 --hp clip_range=0.2"
T="--baseline-params tuned --divergence-penalty hold --timesteps 3000000 --eval-every 300000 --seed 0 --no-progress $V0"
P="--pure-rl --divergence-penalty hold --seed 0 --no-progress"
# name | flags
PROBES=(
  "ideal_ppo_defaults_seed0|--scenario ideal $T"
  "ideal_lr3e-5_seed0|--scenario ideal $T --hp learning_rate=3e-5"
  "ideal_lr3e-5_bigbatch_kl0.01_seed0|--scenario ideal $T --hp learning_rate=3e-5 --hp n_steps=1024 --hp batch_size=4096 --hp target_kl=0.01"
  "ideal_lr1e-4_logstd-4_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp log_std_init=-4"
  "ideal_lr1e-4_gsde_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp use_sde=true --hp sde_sample_freq=50"
  "ideal_lr1e-4_logstd-4_gamma0.999_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp log_std_init=-4 --hp gamma=0.999"
  "ideal_logstd-3_gamma0.999_lambda0.98_seed0|--scenario ideal $T --hp log_std_init=-3 --hp gamma=0.999 --hp gae_lambda=0.98"
  "ideal_lr1e-4_logstd-3_lambda1_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0"
  "ideal_lr1e-4_logstd-3_lambda1_gamma0.999_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0 --hp gamma=0.999"
  "ideal_lr1e-4_logstd-3_seed0|--scenario ideal $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=0.95"
  # the previous-input feature left out (the critic-shortcut hypothesis of docs/results.md)
  "ideal_ppo_defaults_no_prev_input_seed0|--scenario ideal $T --no-prev-input"
  "ideal_lr1e-4_logstd-3_no_prev_input_seed0|--scenario ideal $T --no-prev-input --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=0.95"
  "realistic_ppo_defaults_seed0|--scenario qbot_realistic --baseline-params tuned --divergence-penalty hold --timesteps 4000000 --eval-every 400000 --seed 0 --no-progress"
  "realistic_lr1e-4_logstd-3_lambda1_seed0|--scenario qbot_realistic $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0"
  # the reward scale and the body-frame features that make pure RL learn (scripts/pure_rl.sh), on the residual
  "realistic_lr1e-4_logstd-3_lambda1_rscale0.1_seed0|--scenario qbot_realistic $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0 --reward-scale 0.1"
  # the reward without its chattering term: is the drift (IAE up, chattering down) the reward's doing?
  "realistic_lr1e-4_logstd-3_lambda1_no_chatter_seed0|--scenario qbot_realistic $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0 --chattering-weight 0"
  "realistic_lr1e-4_logstd-3_lambda1_body_seed0|--scenario qbot_realistic $T --hp learning_rate=1e-4 --hp log_std_init=-3 --hp gae_lambda=1.0 --body-frame"
  "pure_realistic_bound_seed0|--pure-rl --scenario qbot_realistic --timesteps 2000000 --eval-every 200000 --seed 0 --no-progress"
  "pure_realistic_hold_seed0|--scenario qbot_realistic $P --timesteps 2000000 --eval-every 250000"
  "pure_ideal_hold_seed0|--scenario ideal $P --timesteps 2000000 --eval-every 250000"
  "pure_ideal_lr1e-4_logstd-1_gamma0.99_seed0|--scenario ideal $P --timesteps 2000000 --eval-every 250000 --hp learning_rate=0.0001 --hp log_std_init=-1.0 --hp gamma=0.99"
  "pure_ideal_logstd-2.5_seed0|--scenario ideal $P --timesteps 3000000 --eval-every 300000 --hp log_std_init=-2.5"
  "pure_ideal_alpha0.3_logstd-1.5_seed0|--scenario ideal $P --alpha 0.3 --timesteps 3000000 --eval-every 300000 --hp log_std_init=-1.5"
)
runs=()
for p in "${PROBES[@]}"; do
  name=${p%%|*}
  flags=${p#*|}
  runs+=("$OUT/$name")
  if [ -f "$OUT/$name/config.json" ]; then echo "skip $OUT/$name (already run)"; continue; fi
  # shellcheck disable=SC2086
  $FTFORM train --algo ppo $flags --out "$OUT/$name"
done
$FTFORM curves "${runs[@]}" --out "$OUT/curves" --overwrite
