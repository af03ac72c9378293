#!/usr/bin/env bash
# Linear program against value iteration, side by side: for each model, `hybridc run` with
# value iteration (tolerance 1e-12) and with `--method linear_program` (tolerance 1e-12, the
# LP's Bellman residual), one after the other, REPS times each; prints the median solve
# seconds of each (summary.json's `seconds.solve`), their ratio, and the largest relative
# value difference between the two values.csv (infinite values must agree exactly).
#
#   bench/lp_vs_vi.sh            # from anywhere; builds the release binary first
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
REPS="${REPS:-3}"
(cd "$ROOT" && cargo build --release --quiet)
HC="$ROOT/target/release/hybridc"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

solve_seconds() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["seconds"]["solve"])' "$1"; }

compare() {  # vi.csv lp.csv: largest |a - b| / max(|a|, 1)
  python3 - "$1" "$2" <<'PY'
import csv, math, sys
a = list(csv.DictReader(open(sys.argv[1])))
b = list(csv.DictReader(open(sys.argv[2])))
assert len(a) == len(b)
worst = 0.0
for r, s in zip(a, b):
    x, y = float(r["value"]), float(s["value"])
    if math.isinf(x) or math.isinf(y):
        assert x == y, (r, s)
        continue
    worst = max(worst, abs(x - y) / max(abs(x), 1.0))
print("%.1e" % worst)
PY
}

median() { printf '%s\n' "$@" | sort -g | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }

printf '| model | states | VI sweeps | VI solve s | LP pivots | LP solve s | LP / VI time | max rel. value diff |\n'
printf '|---|---|---|---|---|---|---|---|\n'
bench() {  # label file [model options]
  local label="$1" file="$2"; shift 2
  local vi=() lp=()
  for _ in $(seq "$REPS"); do
    "$HC" run "$ROOT/$file" "$@" --tolerance 1e-12 --out "$TMP/vi" >/dev/null
    vi+=("$(solve_seconds "$TMP/vi/summary.json")")
    "$HC" run "$ROOT/$file" "$@" --tolerance 1e-12 --method linear_program --out "$TMP/lp" >/dev/null
    lp+=("$(solve_seconds "$TMP/lp/summary.json")")
  done
  local states sweeps pivots tv tl
  states=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["states"])' "$TMP/lp/summary.json")
  sweeps=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["iterations"])' "$TMP/vi/summary.json")
  pivots=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["iterations"])' "$TMP/lp/summary.json")
  tv=$(median "${vi[@]}"); tl=$(median "${lp[@]}")
  printf '| %s | %s | %s | %s | %s | %s | %.2g | %s |\n' "$label" "$states" "$sweeps" "$tv" \
    "$pivots" "$tl" "$(python3 -c "print($tl / max($tv, 1e-9))")" "$(compare "$TMP/vi/values.csv" "$TMP/lp/values.csv")"
}

bench "peg_in_hole" examples/peg_in_hole.hyb
bench "inventory" examples/inventory.hyb
bench "inventory, discount 0.999" examples/inventory.hyb --set BETA=0.999
bench "thermostat" examples/thermostat.hyb
bench "slip_grid N=10" examples/slip_grid.hyb --set N=10
bench "slip_grid N=20" examples/slip_grid.hyb --set N=20
bench "slip_grid N=40 (at the limit)" examples/slip_grid.hyb --set N=40
bench "gearbox 16 x 11" examples/gearbox.hyb --grid x=16 --grid v=11
