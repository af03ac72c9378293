#!/usr/bin/env bash
# Fast marching against value iteration, side by side in one run (BENCHMARKS.md): for each
# model, value iteration to 1e-12 (the converged reference), then value iteration and fast
# marching at the same tolerance (1e-6, then 1e-8), each a whole process under /usr/bin/time,
# each one's values compared with the reference (bench/compare_values.py). Release build.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
bin=target/release/hybridc
work=$(mktemp -d)
run() { # label method tolerance out model-args...
  local label=$1 method=$2 tol=$3 out=$4
  shift 4
  /usr/bin/time -f "   process: %e s wall, %U s user, peak %M KiB" \
    "$bin" run "$@" --method "$method" --tolerance "$tol" --precision full --out "$out" 2>&1 \
    | grep -E "^iterations|^seconds|process" | sed "s/^/$label: /"
}
bench() { # name model-args...
  local name=$1
  shift
  echo "== $name"
  "$bin" run "$@" --method value_iteration --tolerance 1e-12 --precision full \
    --out "$work/$name-ref" > /dev/null 2>&1 || true
  for tol in 1e-6 1e-8; do
    for method in value_iteration fast_marching; do
      run "$method $tol" "$method" "$tol" "$work/$name-$method" "$@"
      echo "$method $tol: $(python3 bench/compare_values.py "$work/$name-ref/values.csv" \
        "$work/$name-$method/values.csv")"
    done
  done
}
bench double_integrator tests/reference/double_integrator.hyb --grid x=1001 --grid v=1001
bench gearbox examples/gearbox.hyb
bench stairs examples/stairs.hyb
bench maze bench/maze.hyb
rm -rf "$work"
