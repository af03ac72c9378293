#!/usr/bin/env python3
"""Largest relative error of one values.csv against a reference values.csv (same grid).

Usage: compare_values.py REFERENCE.csv CANDIDATE.csv
Prints the largest |v - ref| / max(|ref|, 1) over the states both give a finite value, and
the number of states where exactly one of them is infinite. Standard library only.
"""
import csv
import math
import sys


def load(path):
    with open(path, newline="") as f:
        rows = csv.reader(f)
        header = next(rows)
        at = header.index("value")
        return {tuple(r[:at]): float(r[at]) for r in rows}


ref, cand = load(sys.argv[1]), load(sys.argv[2])
assert ref.keys() == cand.keys(), "the two files cover different states"
worst, mismatched = 0.0, 0
for key, r in ref.items():
    c = cand[key]
    if math.isinf(r) or math.isinf(c):
        mismatched += r != c
        continue
    worst = max(worst, abs(c - r) / max(abs(r), 1.0))
print(f"max relative error {worst:.2e}, inf mismatches {mismatched}")
