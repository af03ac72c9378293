#!/usr/bin/env bash
# How many episodes learning needs to reach 1% rms error (relative to the planner's values for
# the same choice set) on the peg, with primitive actions and with behaviors, over seeds 1-10.
# Usage: bench/learning_experiment.sh [EPSILON] [ALPHA]   (defaults 0.3 and 1)
set -euo pipefail
cd "$(dirname "$0")/.."
eps=${1:-0.3}
alpha=${2:-1}
cargo build --release -q
for run in "q_learning actions" "sarsa actions" "smdp_q behaviors" "intra_option behaviors"; do
  set -- $run
  line="$1 over $2 (epsilon $eps, alpha $alpha):"
  for seed in 1 2 3 4 5 6 7 8 9 10; do
    e=$(target/release/hybridc learn examples/peg_in_hole.hyb --algorithm "$1" --use "$2" \
          --episodes 20000 --epsilon "$eps" --alpha "$alpha" --seed "$seed" \
        | awk '/^1% rms/ { print ($NF == "reached" ? ">20000" : $NF) }')
    line="$line $e"
  done
  echo "$line"
done
