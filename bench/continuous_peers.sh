#!/usr/bin/env bash
# The minimum-time double integrator's time-to-reach (tests/reference/double_integrator.hyb:
# x' = v, v' = u, |u| <= 1 on [-2, 2]^2, target {T0 <= 1}, exact answer T0 - 1, see
# bench/di_exact.py) by three tools side by side in one run, on the same N x N grids:
#   hybridc run (release build, default tolerance 1e-6 proven, 2 threads),
#   bench/numpy_double_integrator.py (the same discretization, Jacobi sweeps, residual 1e-9),
#   bench/hj_double_integrator.py (hj_reachability on JAX/CPU, WENO5 + TVD-RK3, float32).
# Each a whole process under /usr/bin/time (wall and user seconds, peak resident memory: the
# user seconds are the steadier figure on a loaded machine); errors against the
# closed form on the states where it holds (bench/di_errors.py). Prints a markdown table.
#
# Usage: bench/continuous_peers.sh [SIZES...]   (default 101 201 1001)
# Env: PY (a python with numpy, scipy, jax, hj-reachability; default /tmp/hj/bin/python:
#      python3 -m venv /tmp/hj && /tmp/hj/bin/pip install hj-reachability jax scipy),
#      HJ_MAX (largest N given to hj_reachability, default 201), HJ_ACCURACY (its
#      `SolverSettings.with_accuracy`, default very_high), HYBRIDC (the binary).
# "in-process s": hybridc's compile + solve seconds (summary.json), numpy's seconds after its
# imports, hj_reachability's `hj.solve` call (JIT compilation included).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-/tmp/hj/bin/python}
HJ_MAX=${HJ_MAX:-201}
HJ_ACCURACY=${HJ_ACCURACY:-very_high}
bin=${HYBRIDC:-target/release/hybridc}
sizes=${*:-101 201 1001}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

timed() { # log command...: runs it under /usr/bin/time, its stdout kept in $work/out
  /usr/bin/time -f "%e %U %M" -o "$work/time" "$@" > "$work/out" 2> "$work/err" || {
    cat "$work/err" >&2
    return 1
  }
  read -r wall user kib < "$work/time"
  mib=$(( (kib + 1023) / 1024 ))
}
field() { "$PY" -c 'import json,sys; d=json.loads(sys.argv[1]); print(d[sys.argv[2]])' "$1" "$2"; }
row() { # grid tool setting in-process-seconds errors-json
  printf '| %s | %s | %s | %s | %s | %s | %s | %s | %.4f | %.4f | %s |\n' "$1" "$2" "$3" "$wall" \
    "$user" "$4" "$mib" "$(field "$5" compared)" "$(field "$5" max_error)" "$(field "$5" mean_error)" \
    "$(field "$5" not_finite)"
}

echo "| grid | tool | accuracy setting | wall s | user s | in-process s | peak MiB | compared states | max error | mean error | compared states not finite |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for n in $sizes; do
  timed "$bin" run tests/reference/double_integrator.hyb --grid "x=$n" --grid "v=$n" \
    --precision full --out "$work/hybridc"
  summary=$(cat "$work/hybridc/summary.json")
  inproc=$("$PY" -c 'import json,sys; s=json.loads(sys.argv[1])["seconds"]; print(round(s["compile"] + s["solve"], 3))' "$summary")
  errs=$("$PY" bench/di_errors.py "$work/hybridc/values.csv")
  row "${n}^2" hybridc "rk2, dt $(field "$summary" dt), proven 1e-6 ($(field "$summary" sweeps) sweeps)" "$inproc" "$errs"

  timed "$PY" bench/numpy_double_integrator.py "$n" "$work/numpy.npy"
  out=$(cat "$work/out")
  errs=$("$PY" bench/di_errors.py "$work/numpy.npy" "$work/hybridc/values.csv")
  row "${n}^2" numpy "rk2, dt $(field "$out" dt), residual 1e-9 ($(field "$out" sweeps) sweeps)" \
    "$(field "$out" seconds)" "$errs"
  echo "  ${n}^2 numpy against hybridc: largest relative difference $(field "$errs" max_rel_diff)," \
    "$(field "$errs" finite_mismatch) states finite in one only" >&2

  if (( n <= HJ_MAX )); then
    timed "$PY" bench/hj_double_integrator.py "$n" "$work/hj.npy" --accuracy "$HJ_ACCURACY"
    out=$(cat "$work/out")
    row "${n}^2" hj_reachability \
      "$(field "$out" accuracy) ($(field "$out" dtype)), crossing on a $(field "$out" record_dt) time grid" \
      "$(field "$out" solve_seconds)" "$out"
  fi
done
