#!/usr/bin/env bash
# The other discrete families of issue 12 against Storm, end to end: two queues with one
# server, a random walk with resets, the peg scaled up (bench/families/*.hyb, each also
# written by hand in PRISM beside it, as a Storm user would write it). Each run is a whole
# process under /usr/bin/time; hybridc with 2 threads at tolerance 1e-6 (proven), Storm at
# relative precision 1e-6 with its default method (topological, value iteration inside each
# strongly connected component) and with policy iteration, each stopped after STORM_LIMIT
# seconds (default 600); the reference is hybridc at tolerance 1e-10. Needs the venv of
# tests/storm/check.sh (/tmp/storm).
#
# Usage: bench/families_vs_storm.sh [BIN]   (BIN: a hybridc binary; built in release if absent)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-}
if [ -z "$BIN" ]; then
  cargo build --release -q
  BIN=target/release/hybridc
fi
PY=${PY:-/tmp/storm/bin/python}
STORM_LIMIT=${STORM_LIMIT:-600}
# name | hybridc --set flags | PRISM constants | the state whose value is compared
cases=(
  "queues|--set C=300|CAP=300|x1=150,x2=150"
  "reset_walk|--set N=100000|N=100000,RESET=0.000002|x=0"
  "peg_large|--set W=1001 --set H=1000|W=1001,H=1000|x=1,z=1000"
)
value_of() { grep -E '^  \(' | head -1 | sed -E 's/.*= //'; }
for case in "${cases[@]}"; do
  IFS='|' read -r name sets consts at <<<"$case"
  model=bench/families/$name.hyb
  echo "== $name ($sets)"
  # shellcheck disable=SC2086
  ref=$("$BIN" run "$model" $sets --tolerance 1e-10 --threads 2 | value_of)
  echo "   reference (hybridc, tolerance 1e-10): $ref"
  # shellcheck disable=SC2086
  /usr/bin/time -f "   process: %e s wall, peak %M KiB" \
    "$BIN" run "$model" $sets --tolerance 1e-6 --threads 2 2>&1 |
    grep -E "iterations|error|seconds|^  \(|process"
  for method in default policy_iteration; do
    echo "   Storm, precision 1e-6 relative, $method"
    extra=(); [ "$method" = default ] || extra=("$method")
    /usr/bin/time -f "   process: %e s wall, peak %M KiB" \
      timeout "$STORM_LIMIT" "$PY" bench/storm_solve.py "bench/families/$name.prism" \
      "bench/families/$name.props" 1e-6 "$consts" "$at" "${extra[@]}" 2>&1 |
      grep -E "storm:|process|status" || true
  done
done
