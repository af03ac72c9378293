#!/usr/bin/env bash
# Planning over behaviors against planning over primitive actions on the slip grid with two
# `repeat ... until blocked` behaviors, discounted 0.99 (tests/models/slip_behaviors.hyb),
# whole processes under /usr/bin/time -v, side by side: for each size, actions then
# behaviors. Usage: bench/behaviors_vs_actions.sh [SIZES...]  (default 50 100 200 300 500)
# Needs `cargo build --release` first (or BIN=path/to/hybridc, to time another build side by
# side). Prints a markdown table (BENCHMARKS.md).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BIN:-target/release/hybridc}
model=tests/models/slip_behaviors.hyb
sizes=${*:-50 100 200 300 500}
echo "| N x N | actions: wall s, sweeps, MiB | behaviors: wall s, sweeps, MiB (compile s) | behaviors / actions | behaviors - actions |"
echo "|---|---|---|---|---|"
for n in $sizes; do
  row=()
  for use in actions behaviors; do
    out=$( { /usr/bin/time -v "$bin" run "$model" --set "N=$n" --use "$use"; } 2>&1 )
    wall=$(grep "Elapsed (wall clock)" <<<"$out" | awk '{print $NF}' | awk -F: '{ if (NF==2) print $1*60+$2; else print $1*3600+$2*60+$3 }')
    rss=$(grep "Maximum resident" <<<"$out" | awk '{printf "%.0f", $NF/1024}')
    sweeps=$(grep "^iterations" <<<"$out" | awk '{print $2}')
    compile=$(grep "^seconds" <<<"$out" | sed 's/.*compile \([0-9.]*\),.*/\1/')
    value=$(grep "expected value" <<<"$out" | awk '{print $NF}')
    row+=("$wall" "$sweeps" "$rss" "$compile" "$value")
  done
  ratio=$(awk -v a="${row[0]}" -v b="${row[5]}" 'BEGIN { printf "%.2f", b / a }')
  diff=$(awk -v a="${row[0]}" -v b="${row[5]}" 'BEGIN { printf "%+.2f s", b - a }')
  echo "| $n x $n | ${row[0]}, ${row[1]}, ${row[2]} | ${row[5]}, ${row[6]}, ${row[7]} (${row[8]}) | ${ratio}x | $diff |"
  echo "  values at (0, 0): actions ${row[4]}, behaviors ${row[9]}" >&2
done
