#!/usr/bin/env python3
"""The regression guard's driver: a fixed set of small workloads of `hybridc run`, each a
whole process under /usr/bin/time, recorded as JSON; and two binaries compared side by side.

    bench/bench.py run --bin target/release/hybridc --json OUT.json [--reps 3] [--only A,B]
    bench/bench.py compare BIN_A BIN_B [--reps 3] [--only A,B] [--json OUT.json]
    bench/bench.py list

`run` writes, per workload, every repetition's wall and user seconds and peak resident
memory, and from the first repetition's `summary.json` the sweeps, iterations, proven error
bound, convergence, compile and solve seconds and start values, and from its `values.csv`
a fingerprint (the states, how many are infinite, the sum of the finite values).

`compare` runs the workloads of both binaries interleaved (A, B, A, B, ... so that a drift
of the machine's load falls on both alike), prints per workload the B/A ratios of the median
wall time, median user time, peak memory and sweeps, and the largest difference of the two
`values.csv` relative to max(|v|, 1), and flags a correctness regression ("VALUES") where that
difference exceeds what both runs' tolerances allow (the sum of their proven error bounds,
or of the requested tolerances where a method proves none) or where a state is infinite in
one and finite in the other. It exits 1 if any workload is flagged, 0 otherwise; speed never
fails it (the ratios are for a reader: this machine's load moves wall times by 20-50%).
Only the Python standard library is needed.
"""

import argparse
import csv
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# name, `hybridc run` arguments, the tolerance each asks for (the model's `solve` setting or
# the runtime default of 1e-6; used where a method proves no bound). Each takes a few
# seconds at most on this machine.
WORKLOADS = [
    ("slip_grid_100", ["examples/slip_grid.hyb", "--set", "N=100"], 1e-6),
    ("slip_grid_300", ["examples/slip_grid.hyb", "--set", "N=300"], 1e-6),
    ("slip_grid_700", ["examples/slip_grid.hyb", "--set", "N=700"], 1e-6),
    ("double_integrator_401", ["tests/reference/double_integrator.hyb", "--grid", "x=401",
                               "--grid", "v=401"], 1e-6),
    ("double_integrator_401_fm", ["tests/reference/double_integrator.hyb", "--grid", "x=401",
                                  "--grid", "v=401", "--method", "fast_marching"], 1e-6),
    ("slip_behaviors_200", ["tests/models/slip_behaviors.hyb", "--set", "N=200",
                            "--use", "behaviors"], 1e-6),
    ("maze_600_fm", ["bench/maze.hyb", "--set", "N=600", "--method", "fast_marching"], 1e-6),
    ("gearbox", ["examples/gearbox.hyb"], 1e-8),
    ("thermostat_pi", ["examples/thermostat.hyb", "--method", "policy_iteration"], 1e-8),
    ("inventory_lp", ["examples/inventory.hyb", "--method", "linear_program"], 1e-12),
]


def once(binary, args, out):
    """One whole process under /usr/bin/time: wall and user seconds, peak RSS in MiB."""
    timing = out + ".time"
    os.makedirs(os.path.dirname(out), exist_ok=True)
    cmd = ["/usr/bin/time", "-f", "%e %U %M", "-o", timing, binary, "run", *args,
           "--precision", "full", "--out", out]
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    wall, user, kib = open(timing).read().split()[-3:]
    return {"wall_s": float(wall), "user_s": float(user), "rss_mib": round(int(kib) / 1024, 1)}


def read_values(path):
    """The values of a values.csv keyed by the state columns (every column before `value`)."""
    with open(path) as f:
        reader = csv.reader(f)
        header = next(reader)
        k = header.index("value")
        return {tuple(r[:k]): float(r[k]) for r in reader}


def summary(out):
    """The first repetition's results: summary.json's solve figures, a values fingerprint."""
    s = json.load(open(os.path.join(out, "summary.json")))
    values = read_values(os.path.join(out, "values.csv"))
    finite = [v for v in values.values() if math.isfinite(v)]
    first = s["start"][0] if s["start"] else None
    return {
        "states": s["states"],
        "method": s["method"],
        "sweeps": s["sweeps"],
        "iterations": s["iterations"],
        "error_bound": s.get("error_bound"),
        "converged": s["converged"],
        "seconds": s["seconds"],
        "start_state": first and first["state"],
        "start_value": first and first["value"],
        "start_mean": s["start_mean"],
        "values_infinite": len(values) - len(finite),
        "values_finite_sum": math.fsum(finite),
    }


def select(only):
    names = {w[0] for w in WORKLOADS}
    chosen = set(only.split(",")) if only else names
    unknown = chosen - names
    if unknown:
        raise SystemExit(f"unknown workload(s) {sorted(unknown)}; `bench.py list` names them")
    return [w for w in WORKLOADS if w[0] in chosen]


def machine():
    return {"host": platform.node(), "cpus": os.cpu_count(), "load": os.getloadavg()}


def run(binary, reps, workloads, work, keep_values=False):
    """Every workload `reps` times; the results and (if asked) the first run's values dir."""
    results = {}
    for name, args, tol in workloads:
        out = os.path.join(work, name)
        times = [once(binary, args, out if r == 0 else out + ".rep") for r in range(reps)]
        results[name] = {"args": args, "tolerance": tol, "runs": times, **summary(out)}
    return results


def ratio(b, a):
    return b / a if a > 0 else math.nan


def value_diff(dir_a, dir_b):
    """Largest |a - b| / max(|a|, 1) over the states finite in both; states finite in one."""
    a, b = read_values(os.path.join(dir_a, "values.csv")), read_values(os.path.join(dir_b, "values.csv"))
    if a.keys() != b.keys():
        return math.inf, abs(len(a) - len(b)) or 1
    worst, mismatch = 0.0, 0
    for k, x in a.items():
        y = b[k]
        if math.isfinite(x) != math.isfinite(y):
            mismatch += 1
        elif math.isfinite(x):
            worst = max(worst, abs(x - y) / max(abs(x), 1.0))
        elif x != y:
            mismatch += 1
    return worst, mismatch


def compare(bin_a, bin_b, reps, workloads, work):
    """Interleaved runs, a table of B/A ratios and value differences; the flagged names."""
    rows, flagged, record = [], [], {}
    for name, args, tol in workloads:
        runs = {"a": [], "b": []}
        for r in range(reps):
            for side, binary in (("a", bin_a), ("b", bin_b)):
                out = os.path.join(work, side, name if r == 0 else name + ".rep")
                runs[side].append(once(binary, args, out))
        sa = summary(os.path.join(work, "a", name))
        sb = summary(os.path.join(work, "b", name))
        worst, mismatch = value_diff(os.path.join(work, "a", name), os.path.join(work, "b", name))
        allowed = (sa["error_bound"] or tol) + (sb["error_bound"] or tol)
        bad = mismatch > 0 or worst > allowed
        if bad:
            flagged.append(name)
        med = {s: {k: statistics.median(t[k] for t in runs[s]) for k in ("wall_s", "user_s")}
               for s in runs}
        rss = {s: max(t["rss_mib"] for t in runs[s]) for s in runs}
        rows.append((name, med["a"]["wall_s"], med["b"]["wall_s"],
                     ratio(med["b"]["wall_s"], med["a"]["wall_s"]),
                     ratio(med["b"]["user_s"], med["a"]["user_s"]),
                     rss["a"], rss["b"], ratio(rss["b"], rss["a"]),
                     f"{sa['sweeps']} -> {sb['sweeps']}", worst, mismatch, allowed,
                     "**VALUES**" if bad else "ok"))
        record[name] = {"a": {"runs": runs["a"], **sa}, "b": {"runs": runs["b"], **sb},
                        "max_rel_value_diff": worst, "finite_mismatch": mismatch,
                        "allowed": allowed, "flagged": bad}
    print("| workload | A wall s | B wall s | B/A wall | B/A user | A MiB | B MiB | B/A memory "
          "| sweeps A -> B | max rel. value diff | finite in one only | allowed | values |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| %s | %.2f | %.2f | %.2fx | %.2fx | %.0f | %.0f | %.2fx | %s | %.1e | %d | %.0e | %s |" % r)
    return flagged, record


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the workloads with one binary, write JSON")
    r.add_argument("--bin", default=os.path.join(ROOT, "target/release/hybridc"))
    r.add_argument("--json", required=True)
    r.add_argument("--reps", type=int, default=1)
    r.add_argument("--only")
    c = sub.add_parser("compare", help="two binaries interleaved, B/A ratios")
    c.add_argument("bin_a")
    c.add_argument("bin_b")
    c.add_argument("--reps", type=int, default=2)
    c.add_argument("--only")
    c.add_argument("--json")
    sub.add_parser("list", help="the workloads")
    a = ap.parse_args()
    if a.cmd == "list":
        for name, args, tol in WORKLOADS:
            print(f"{name}: hybridc run {' '.join(args)}  (tolerance {tol:g})")
        return 0
    work = tempfile.mkdtemp(prefix="hybridc-bench-")
    try:
        if a.cmd == "run":
            res = run(os.path.abspath(a.bin), a.reps, select(a.only), work)
            with open(a.json, "w") as f:
                json.dump({"binary": os.path.abspath(a.bin), "machine": machine(),
                           "reps": a.reps, "workloads": res}, f, indent=2)
                f.write("\n")
            return 0
        flagged, record = compare(os.path.abspath(a.bin_a), os.path.abspath(a.bin_b), a.reps,
                                  select(a.only), work)
        if a.json:
            with open(a.json, "w") as f:
                json.dump({"a": os.path.abspath(a.bin_a), "b": os.path.abspath(a.bin_b),
                           "machine": machine(), "reps": a.reps, "workloads": record}, f,
                          indent=2)
                f.write("\n")
        if flagged:
            print(f"correctness regression: values of {', '.join(flagged)} differ beyond the "
                  "tolerances (a value change, not a speed one)", file=sys.stderr)
            return 1
        return 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
