#!/usr/bin/env bash
# Mutation testing of the modules that decide results, with mutmut 3 (pip install -e .[mutation]).
#
#   scripts/mutation.sh                 # every module below
#   scripts/mutation.sh metrics reward  # some of them
#
# Each module runs in its own copy of the working tree (under $MUTATION_WORKDIR, default a
# fresh temporary folder) with its own [mutmut] section in setup.cfg: only that module is
# mutated and only the test files that exercise it are run (mutmut then runs, per mutant,
# the tests among those that execute the mutated function).  One process at a time
# (--max-children, default 1: MUTATION_JOBS).  Results: <workdir>/<module>/results.txt
# (every mutant and its status), survivors.diff (the diff of every surviving mutant) and
# a summary line per module on stdout and in <workdir>/summary.txt.
#
# Not part of CI.  Decorated functions (numba kernels, properties) are not mutated by
# mutmut; docs/testing.md lists them with the hand-made mutations that cover them.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-python}
MUTMUT=${MUTMUT:-$(dirname "$(command -v "$PY")")/mutmut}
JOBS=${MUTATION_JOBS:-1}
WORK=${MUTATION_WORKDIR:-$(mktemp -d -t ftform-mutation.XXXXXX)}
mkdir -p "$WORK"

# module key | file to mutate | mutant-name filter (empty: all of the file) | test files
MODULES=(
  "metrics|agents/metrics.py||tests/agents/test_metrics_extra.py tests/agents/test_reference_metrics.py tests/agents/test_agents_adapter.py"
  "residual|agents/residual.py||tests/agents/test_agents_residual.py tests/agents/test_agents_adapter.py tests/agents/test_residual_baseline_params.py"
  "vec_adapter|agents/vec_adapter.py||tests/agents/test_vec_adapter_behaviour.py tests/agents/test_adapter_overflow.py tests/agents/test_divergence_penalty.py tests/agents/test_agents_adapter.py tests/agents/test_agents_residual.py tests/agents/test_residual_baseline_params.py"
  "conditions|ftform_env/conditions.py||tests/ftform_env/test_conditions.py tests/ftform_env/test_stream_independence.py"
  "channels|ftform_env/channels.py||tests/ftform_env/test_channels_behaviour.py tests/ftform_env/test_conditions.py tests/ftform_env/test_locality_exhaustive.py tests/ftform_env/test_stream_independence.py tests/ftform_env/test_envs_behaviour.py"
  "reward_wmr|ftform_env/wmr.py|ftform_env.wmr.xǁWMRModelǁcost__mutmut_*|tests/ftform_env/test_reference_reward.py"
  "reward_hmas|ftform_env/hmas.py|ftform_env.hmas.xǁHMASModelǁcost__mutmut_*|tests/ftform_env/test_reference_reward.py"
  "fixed_time|baselines/fixed_time.py||tests/baselines/test_fixed_time.py tests/baselines/test_fixed_time_formulas.py"
)

want=("$@")
selected() {
  [ ${#want[@]} -eq 0 ] && return 0
  local k
  for k in "${want[@]}"; do [ "$k" = "$1" ] && return 0; done
  return 1
}

: > "$WORK/summary.txt"
for spec in "${MODULES[@]}"; do
  IFS='|' read -r key file filter tests <<< "$spec"
  selected "$key" || continue
  dir="$WORK/$key"
  rm -rf "$dir"
  mkdir -p "$dir"
  # the working tree as it is (tracked and untracked, not ignored files)
  (cd "$ROOT" && git ls-files -co --exclude-standard -z | xargs -0 cp --parents -t "$dir")
  {
    echo "[mutmut]"
    echo "source_paths ="
    echo "    ftform_env/"
    echo "    agents/"
    echo "    baselines/"
    echo "only_mutate ="
    echo "    $file"
    echo "pytest_add_cli_args ="
    echo "    -p"
    echo "    no:cacheprovider"
    echo "    -q"
    echo "pytest_add_cli_args_test_selection ="
    for t in $tests; do echo "    $t"; done
  } > "$dir/setup.cfg"
  start=$(date +%s)
  names=()
  [ -n "$filter" ] && names=("$filter")
  # the copy's own modules only (an editable install elsewhere must not be imported)
  if ! (cd "$dir" && env -u PYTHONPATH OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \
      "$MUTMUT" run --max-children "$JOBS" "${names[@]}" > run.log 2>&1); then
    echo "$key: mutmut run failed (see $dir/run.log)" | tee -a "$WORK/summary.txt"
    continue
  fi
  (cd "$dir" && env -u PYTHONPATH "$MUTMUT" results --all true > results.all.txt 2>/dev/null) || true
  # keep the module's mutants (the name filter for the reward functions)
  pat="${filter:-}"
  "$PY" - "$dir" "$key" "$pat" "$(( $(date +%s) - start ))" "$MUTMUT" <<'EOF' | tee -a "$WORK/summary.txt"
import fnmatch, subprocess, sys
d, key, pat, secs, mutmut = sys.argv[1:]
rows = []
for line in open(f"{d}/results.all.txt", encoding="utf-8"):
    line = line.strip()
    if ": " not in line:
        continue
    name, status = line.rsplit(": ", 1)
    if pat and not fnmatch.fnmatch(name, pat):
        continue
    rows.append((name, status))
count = {}
for _, s in rows:
    count[s] = count.get(s, 0) + 1
killed = count.get("killed", 0) + count.get("timeout", 0)
tested = sum(v for k, v in count.items() if k not in ("skipped", "not checked"))
with open(f"{d}/results.txt", "w", encoding="utf-8") as f:
    for n, s in rows:
        f.write(f"{s}\t{n}\n")
surv = [n for n, s in rows if s in ("survived", "no tests", "suspicious")]
with open(f"{d}/survivors.diff", "w", encoding="utf-8") as f:
    for n in surv:
        out = subprocess.run([mutmut, "show", n], cwd=d, capture_output=True, text=True).stdout
        f.write(f"# {n} ({dict(rows)[n]})\n{out}\n")
score = 100.0 * killed / tested if tested else float("nan")
detail = ", ".join(f"{k} {v}" for k, v in sorted(count.items()))
print(f"{key}: {killed}/{tested} killed = {score:.1f} % ({detail}; {secs} s) -> {d}/survivors.diff")
EOF
done
echo "summary: $WORK/summary.txt"
