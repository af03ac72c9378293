#!/usr/bin/env bash
# Cross-check hybridc against Storm on hybridc's PRISM export (tests/storm/check.py).
#
#   tests/storm/check.sh            # from anywhere; needs python3 (venv) and PyPI once
#
# Environment: STORM_VENV (default /tmp/storm), REL (default 1e-6), CARGO (default cargo).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
VENV="${STORM_VENV:-/tmp/storm}"
REL="${REL:-1e-6}"
PY="$VENV/bin/python"

if ! "$PY" -c 'import stormpy' 2>/dev/null; then
  echo "== creating $VENV with stormpy"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q stormpy
fi
echo "== $("$PY" -c 'import stormpy, stormpy.info as i; print("Storm", i.storm_version(), "/ stormpy", stormpy.__version__)')"

TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

check() { "$PY" "$HERE/check.py" --rel "$REL" "$@"; }

echo "== self-test: hand-written PRISM files and values (tests/storm/selftest)"
for t in chain chain_disc modes; do
  echo "-- selftest/$t"
  check --prism "$HERE/selftest/$t.prism" --values "$HERE/selftest/$t.values.csv"
done
for t in wrong missing; do
  echo "-- selftest/chain.$t.values.csv (must FAIL)"
  if check --prism "$HERE/selftest/chain.prism" --values "$HERE/selftest/chain.$t.values.csv"; then
    echo "check.py accepted a bad values.csv ($t)" >&2
    exit 1
  fi
done

echo "== building hybridc (cargo build --release)"
(cd "$ROOT" && "${CARGO:-cargo}" build --release --quiet)
HC="$ROOT/target/release/hybridc"

status=0
run_case() {  # name file [--set ...]; RUN_ARGS (e.g. a --method) goes to `run` only
  local name="$1" file="$2"; shift 2
  local dir="$TMP/$name"
  mkdir -p "$dir"
  echo "== $name: $file $*"
  "$HC" export prism "$ROOT/$file" "$@" -o "$dir/x.prism"
  # shellcheck disable=SC2086 # RUN_ARGS is a list of words
  "$HC" run "$ROOT/$file" "$@" ${RUN_ARGS:-} --tolerance 1e-10 --out "$dir/run" >"$dir/run.log"
  if ! check --prism "$dir/x.prism" --props "$dir/x.props" --values "$dir/run/values.csv"; then
    status=1
    echo "!! $name: FAILED (files kept in $dir)"
    trap - EXIT
  fi
}

run_case peg_in_hole examples/peg_in_hole.hyb
run_case slip_grid_30 examples/slip_grid.hyb --set N=30
# Gridded hybrid models: real variables as grid indices, interpolation weights as the
# probabilities (the thermostat mixes discounted flow steps with undiscounted switches,
# which PRISM's uniform discount cannot express, so it is not exported).
run_case gearbox examples/gearbox.hyb
run_case bouncing_ball examples/bouncing_ball.hyb
run_case stairs examples/stairs.hyb
# Boundary modifiers: a periodic heading (the seam's interpolation in the updates) and a
# clamped speed.
run_case heading_periodic tests/storm/heading_periodic.hyb
run_case speed_clamp tests/storm/speed_clamp.hyb
# The discrete families of bench/families_vs_storm.sh at small sizes: loops back to the state
# (a queue's idle step, a walker's stay, blocked moves) solved for inside each update.
run_case queues_20 bench/families/queues.hyb --set C=20
run_case reset_walk_300 bench/families/reset_walk.hyb --set N=300 --set RESET=0.01
run_case peg_large_21x8 bench/families/peg_large.hyb --set W=21 --set H=8
# The linear program (`--method linear_program`) on models within its size limit: a
# maximizing discrete model, an undiscounted probabilistic one, a gridded hybrid one.
RUN_ARGS="--method linear_program" run_case peg_in_hole_lp examples/peg_in_hole.hyb
RUN_ARGS="--method linear_program" run_case slip_grid_30_lp examples/slip_grid.hyb --set N=30
RUN_ARGS="--method linear_program" run_case gearbox_lp examples/gearbox.hyb --grid x=16 --grid v=11

if [ "$status" -eq 0 ]; then echo "== all Storm cross-checks passed"; else echo "== Storm cross-check FAILED"; fi
exit "$status"
