# Sourced by the compare_* scripts: "$1" OLD_REV, "$2" NEW_REV (empty: the work tree),
# "$3" ROUNDS (default $default_rounds).  Sets old, new, rounds, repo, py, work (a temp dir,
# removed on exit with the worktrees) and newroot; checks OLD_REV (and NEW_REV) out in
# worktrees under $work.
old=${1:?usage: $(basename "$0") OLD_REV [NEW_REV] [ROUNDS]}
new=${2:-}
rounds=${3:-$default_rounds}
repo=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-python}
work=$(mktemp -d)
trap 'git -C "$repo" worktree remove --force "$work/old" >/dev/null 2>&1 || true; [ -n "$new" ] && git -C "$repo" worktree remove --force "$work/new" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git -C "$repo" worktree add -q --detach "$work/old" "$old"
if [ -n "$new" ]; then git -C "$repo" worktree add -q --detach "$work/new" "$new"; newroot=$work/new; else newroot=$repo; fi
