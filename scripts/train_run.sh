# Sourced by the training scripts: one training run that survives reruns, and the scaled
# step counts.
#   steps N                    prints max(1, int(N × $SCALE)) (the caller's SCALE)
#   train_run RUN COMMAND...   runs COMMAND --out RUN --no-progress, unless RUN holds a
# finished run (its last/ checkpoint: skipped); a run that started but did not finish
# (config.json without last/) is retrained with --overwrite.
train_run() {
  local run=$1
  shift
  if [ -d "$run/last" ]; then echo "skip $run (already trained)"; return 0; fi
  local again=()
  if [ -e "$run/config.json" ]; then again=(--overwrite); echo "retrain $run (interrupted)" >&2; else echo "train $run" >&2; fi
  "$@" --out "$run" --no-progress "${again[@]}"
}

steps() { python3 -c "import sys; print(max(1, int(float(sys.argv[1]) * float(sys.argv[2]))))" "$1" "$SCALE"; }
