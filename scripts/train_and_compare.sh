#!/usr/bin/env bash
# The learned-agent study of docs/results.md ("Learned residual agents"): train the
# residual PPO / SAC agents and a pure-RL PPO agent with the same budget, then compare
# them with both baselines on 20 held-out seeds in the realistic and the ideal scenario.
#   bash scripts/train_and_compare.sh [OUT]        (default OUT=docs/results/agents)
# Runs one process at a time (torch on one thread); about 75 minutes on a 2-core CPU.
set -euo pipefail
OUT=${1:-docs/results/agents}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
ftform train --algo ppo --scenario qbot_realistic --timesteps 10000000 --seed 0 --eval-every 500000 --out "$OUT/ppo_residual_realistic"
ftform train --algo sac --scenario qbot_realistic --timesteps 1200000 --seed 0 --eval-every 100000 --out "$OUT/sac_residual_realistic"
ftform train --algo ppo --scenario qbot_realistic --pure-rl --timesteps 10000000 --seed 0 --eval-every 500000 --out "$OUT/ppo_pure_realistic"
ftform train --algo ppo --scenario ideal --timesteps 5000000 --seed 0 --eval-every 500000 --out "$OUT/ppo_residual_ideal"
# the same with the position error weighted 4x in the training reward (J unchanged)
ftform train --algo ppo --scenario qbot_realistic --timesteps 10000000 --seed 0 --eval-every 500000 --tracking-weight 4 --out "$OUT/ppo_residual_realistic_w4"
ftform train --algo ppo --scenario ideal --timesteps 5000000 --seed 0 --eval-every 500000 --tracking-weight 4 --out "$OUT/ppo_residual_ideal_w4"
ftform compare --scenario qbot_realistic --seeds 20 --out "$OUT/compare_realistic" \
  "$OUT/ppo_residual_realistic/best" "$OUT/ppo_residual_realistic_w4/best" "$OUT/sac_residual_realistic/best" \
  "$OUT/ppo_pure_realistic/best"
ftform compare --scenario ideal --seeds 20 --out "$OUT/compare_ideal" "$OUT/ppo_residual_ideal/best" "$OUT/ppo_residual_ideal_w4/best"
