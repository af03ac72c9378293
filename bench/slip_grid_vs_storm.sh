#!/usr/bin/env bash
# End-to-end slip grid N=1000 (10^6 states, 1.2 * 10^7 transitions): hybridc against Storm's
# value iteration at relative 1e-6, side by side on this machine, each timed as a whole
# process with its peak resident memory. Needs the venv of tests/storm/check.sh (/tmp/storm).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-1000}
cargo build --release -q
work=$(mktemp -d)
target/release/hybridc export prism examples/slip_grid.hyb --set N="$N" -o "$work/sg.prism" >/dev/null
for tol in 1e-6 1e-8; do
  echo "== hybridc, tolerance $tol"
  /usr/bin/time -f "   process: %e s wall, peak %M KiB" \
    target/release/hybridc run examples/slip_grid.hyb --set N="$N" --tolerance "$tol" 2>&1 \
    | grep -E "iterations|seconds|\(x=0, y=0\)|process"
done
echo "== Storm (stormpy), precision 1e-6 relative"
/usr/bin/time -f "   process: %e s wall, peak %M KiB" \
  /tmp/storm/bin/python bench/storm_solve.py "$work/sg.prism" "$work/sg.props" 1e-6 "" \
  x=0,y=0,hyb_done=false 2>&1 \
  | grep -E "storm:|process"
rm -rf "$work"
