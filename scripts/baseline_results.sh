#!/usr/bin/env bash
# Regenerates every baseline result of docs/results.md (one CPU-heavy job at a time).
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1 MPLBACKEND=Agg
R=docs/results
ftform paper --out "$R/paper" --overwrite
ftform paper --gain-set alternate --no-gif --out "$R/paper_alternate" --overwrite
ftform paper --mode jacobi --no-gif --out "$R/paper_jacobi" --overwrite
ftform paper --mode jacobi --gain-set aggressive --no-gif --out "$R/paper_jacobi_aggressive" --overwrite
ftform paper --gain-set tuned --no-gif --out "$R/paper_tuned" --overwrite
ftform paper --gain-set tuned:qbot_realistic --no-gif --out "$R/paper_tuned_qbot_realistic" --overwrite
ftform fixed-time --out "$R/fixed_time" --overwrite
ftform fixed-time --gain-set alternate --out "$R/fixed_time_alternate" --overwrite
ftform fixed-time --mode centralized --out "$R/fixed_time_centralized" --overwrite
ftform fixed-time --mode jacobi --max-decade 3 --duration 40 --out "$R/fixed_time_jacobi" --overwrite
ftform fixed-time --mode jacobi --relaxation 0.5 --max-decade 3 --duration 40 --out "$R/fixed_time_jacobi_relaxed" --overwrite
python -m baselines.printed_params_check | tee "$R/printed_params_check.txt"
ftform control-rate --out "$R/control_rate" --overwrite
ftform robustness --seeds 20 --duration 20 --out "$R/robustness" --overwrite
