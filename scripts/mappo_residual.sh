#!/usr/bin/env bash
# MAPPO with a centralised critic (BenchMARL, agents.benchmarl_train) on the residual over the
# TUNED fixed-time baseline, against the SB3 PPO residual of scripts/train_and_compare.sh on the
# same held-out seeds: the same budget (1 M team steps = 3 M agent transitions), reward (the
# comparison cost with the hold penalty), start (the baseline, log-std −3), GAE λ = 1 and
# learning rate 1e-4; SEEDS training seeds per scenario; then ftform compare on the 20
# held-out seeds (with the SB3 agents' best checkpoints where docs/results/agents has them;
# the final checkpoints in compare_<scenario>_last),
# ftform aggregate (rliable) and ftform curves.
#   bash scripts/mappo_residual.sh [OUT] [FRAMES_SCALE]     (default OUT=docs/results/mappo, scale 1)
#   SEEDS="0 1 2" SCENARIOS="qbot_realistic ideal" PY=.venv-marl/bin/python FTFORM=ftform bash scripts/mappo_residual.sh
# ALGO=ippo: IPPO (a critic per agent) instead of MAPPO, the same settings otherwise;
# MAPPO_ARGS: more flags of agents.benchmarl_train (e.g. "--teams 2 --frames-per-batch 200");
# COMPARE_SEEDS: the held-out episodes of the comparison (default 20).
# PY runs the training (a venv with the marl extra), FTFORM the evaluation (the main venv:
# compare, aggregate and curves need the plots and tune extras).  A seed whose run
# directory holds a finished run (last/) is skipped; an interrupted one is retrained; the
# comparison, the aggregate and the curves are replaced.  One training at a time.
set -euo pipefail
OUT=${1:-docs/results/mappo}
SCALE=${2:-1}
SEEDS=${SEEDS:-0 1 2}
SCENARIOS=${SCENARIOS:-qbot_realistic}
PY=${PY:-python}
FTFORM=${FTFORM:-ftform}
SB3=${SB3:-docs/results/agents}
COMPARE_SEEDS=${COMPARE_SEEDS:-20}
ALGO=${ALGO:-mappo}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
# shellcheck source=scripts/train_run.sh
. "$(dirname "$0")/train_run.sh"
frames=$(steps 1000000)
every=$(steps 100000)
for sc in $SCENARIOS; do
  short=${sc#qbot_}
  for seed in $SEEDS; do
    train_run "$OUT/${ALGO}_residual_tuned_${short}_seed${seed}" "$PY" -m agents.benchmarl_train --algorithm "$ALGO" --scenario "$sc" \
      --frames "$frames" --eval-every "$every" --seed "$seed" ${MAPPO_ARGS:-}  # word-split on purpose
  done
  best=()
  runs=()
  for s in $SEEDS; do
    best+=("$OUT/${ALGO}_residual_tuned_${short}_seed$s/best")
    runs+=("$OUT/${ALGO}_residual_tuned_${short}_seed$s")
  done
  sb3=()
  for s in 0 1 2; do
    if [ -d "$SB3/ppo_residual_tuned_${short}_seed$s/best" ]; then sb3+=("$SB3/ppo_residual_tuned_${short}_seed$s/best"); fi
  done
  $FTFORM compare --scenario "$sc" --seeds "$COMPARE_SEEDS" --out "$OUT/compare_$short" --overwrite --no-progress "${best[@]}" "${sb3[@]}"
  # the final checkpoints too: where training ends, not only its best evaluation
  last=()
  for s in $SEEDS; do last+=("$OUT/${ALGO}_residual_tuned_${short}_seed$s/last"); done
  $FTFORM compare --scenario "$sc" --seeds "$COMPARE_SEEDS" --out "$OUT/compare_${short}_last" --overwrite --no-progress --no-plots "${last[@]}"
  $FTFORM aggregate "$OUT/compare_$short/compare.json" --out "$OUT/aggregate_$short" --overwrite
  $FTFORM curves "${runs[@]}" --out "$OUT/curves_$short" --overwrite
done
