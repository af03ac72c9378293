#!/usr/bin/env bash
# The regression guard: two commits' release binaries side by side in one run.
#
#   bench/compare.sh COMMIT_A COMMIT_B [bench.py compare options: --reps N --only A,B --json F]
#
# Builds each commit's `hybridc` (release) in one git worktree under $COMPARE_DIR (default
# /tmp/hybridc-compare/wt, checked out at A, then at B: the second build is incremental) with
# CARGO_TARGET_DIR shared with this checkout (default: its target/), so the dependencies are
# built once and no target directory is copied. Each binary is kept as
# $COMPARE_DIR/bin/hybridc-SHA (a later compare of the same commit does not build it again);
# this checkout's own target/release/hybridc is put back afterwards. Then runs
# `bench/bench.py compare` with this checkout's models and workloads: A and B interleaved,
# B/A ratios, values compared (exit 1 on a value change beyond the tolerances, a correctness
# regression; speed never fails it). Builds run under `nice`.
set -euo pipefail
if (( $# < 2 )); then
  sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
repo=$(cd "$(dirname "$0")/.." && pwd)
a=$(git -C "$repo" rev-parse --verify "$1^{commit}")
b=$(git -C "$repo" rev-parse --verify "$2^{commit}")
shift 2
dir=${COMPARE_DIR:-/tmp/hybridc-compare}
wt=$dir/wt
target=${CARGO_TARGET_DIR:-$repo/target}
mkdir -p "$dir/bin"

# This checkout's binary, put back on exit (the shared target directory's release/hybridc is
# whichever commit was built last). Cargo hard-links it to its artifact under deps/, so it is
# removed before the copy is put back, never written through.
own=$target/release/hybridc
if [[ -e $own ]]; then
  cp -p "$own" "$dir/bin/own"
  trap 'rm -f "$own" && cp -p "$dir/bin/own" "$own"' EXIT
fi

if [[ ! -e $wt/.git ]]; then
  git -C "$repo" worktree add --detach "$wt" "$a" > /dev/null
fi
for sha in "$a" "$b"; do
  if [[ ! -x $dir/bin/hybridc-$sha ]]; then
    echo "building $(git -C "$repo" log --oneline -1 "$sha")" >&2
    git -C "$wt" checkout --quiet --detach "$sha"
    start=$SECONDS
    (cd "$wt" && CARGO_TARGET_DIR=$target nice cargo build --release --quiet --bin hybridc)
    echo "  built in $((SECONDS - start)) s" >&2
    cp "$target/release/hybridc" "$dir/bin/hybridc-$sha"
  fi
done

echo "A = $(git -C "$repo" log --oneline -1 "$a")"
echo "B = $(git -C "$repo" log --oneline -1 "$b")"
echo "machine: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
python3 "$repo/bench/bench.py" compare "$dir/bin/hybridc-$a" "$dir/bin/hybridc-$b" "$@"
