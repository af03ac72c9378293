#!/usr/bin/env python3
"""Wall time of `run`, `run --report` and `plot` side by side (best of 5, release build).

Usage: cargo build --release && python3 bench/views.py
Prints, per example, the seconds of each command and the ratios to `run --out` measured in
the same loop, and the size of report.html.
"""
import os, subprocess, sys, tempfile, time

H = "target/release/hybridc"
MODELS = ["peg_in_hole", "bouncing_ball", "gearbox", "thermostat"]


def best(args):
    b = float("inf")
    for _ in range(5):
        s = time.perf_counter()
        subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        b = min(b, time.perf_counter() - s)
    return b


for m in MODELS:
    f = f"examples/{m}.hyb"
    with tempfile.TemporaryDirectory() as d:
        run = best([H, "run", f, "--out", f"{d}/out"])
        rep = best([H, "run", f, "--out", f"{d}/out", "--report", f"{d}/rep"])
        plot = best([H, "plot", f, "--out", f"{d}/plots"])
        size = os.path.getsize(f"{d}/rep/report.html")
    print(f"{m:14} run {run:.3f} s  run --report {rep:.3f} s ({rep / run:.2f}x)  "
          f"plot {plot:.3f} s ({plot / run:.2f}x)  report.html {size / 1e6:.2f} MB")
sys.stdout.flush()
