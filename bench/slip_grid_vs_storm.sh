#!/usr/bin/env bash
# End-to-end slip grid N=1000 (10^6 states, 12M transitions): hybridc against Storm's value
# iteration at relative 1e-6, side by side on this machine. Needs the venv of
# tests/storm/check.sh (/tmp/storm with stormpy).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
target/release/hybridc export prism examples/slip_grid.hyb --set N=1000 -o /tmp/sg1000.prism
/usr/bin/time -v target/release/hybridc run examples/slip_grid.hyb --set N=1000 --tolerance 1e-6 2>&1 \
  | grep -E "iterations|seconds|\(x=0, y=0\)|Maximum resident"
/usr/bin/time -v /tmp/storm/bin/python bench/storm_slip_grid.py 2>&1 | grep -E "states|Maximum resident"
