#!/usr/bin/env python3
"""Errors of double-integrator time-to-reach tables against the closed form (di_exact.py).

Usage: di_errors.py FILE [FILE2]
FILE is a `values.csv` of `hybridc run tests/reference/double_integrator.hyb --out DIR`
(rows x-major, as hybridc writes them) or an N x N `.npy` of bench/numpy_double_integrator.py
or bench/hj_double_integrator.py. Prints one JSON line: the compared states, how many of them
are not finite, the largest and mean error. With FILE2 (the same grid), also the largest
|FILE - FILE2| over the states finite in both, relative to max(|value|, 1), and the number of
states finite in one and not in the other (the independent check that hybridc and the numpy
solver solve the same discretized equation).
"""

import csv
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import di_exact  # noqa: E402


def load(path):
    """An N x N array indexed [i_x, i_v]."""
    if path.endswith(".npy"):
        return np.load(path)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    n = math.isqrt(len(rows))
    assert n * n == len(rows), f"{path}: {len(rows)} rows is not a square grid"
    xs = np.array([float(r["x"]) for r in rows]).reshape(n, n)
    assert (np.diff(xs[:, 0]) > 0).all() and (xs[:, :1] == xs).all(), "rows not x-major"
    return np.array([float(r["value"]) for r in rows]).reshape(n, n)


def main():
    a = load(sys.argv[1])
    out = di_exact.errors(a)
    if len(sys.argv) > 2:
        b = load(sys.argv[2])
        both = np.isfinite(a) & np.isfinite(b)
        out["max_rel_diff"] = float(
            (np.abs(a[both] - b[both]) / np.maximum(np.abs(a[both]), 1.0)).max())
        out["finite_mismatch"] = int((np.isfinite(a) != np.isfinite(b)).sum())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
