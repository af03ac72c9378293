#!/usr/bin/env python3
"""The minimum-time double integrator by plain semi-Lagrangian value iteration in numpy and
scipy.sparse: the floor a user writes by hand, on the discretization hybridc uses.

The scheme is hybridc's (docs/language.md, "How this version discretizes flows" and "State
constraints") for `tests/reference/double_integrator.hyb` on an N x N grid of [-2, 2]^2:
- u in {-1, 0, 1} (`control u: 3`), one Heun (rk2) step of length dt = 4 / (N - 1) (the
  fastest flow, |x'| = |v| <= 2, crosses two cells: hybridc's automatic dt), exact for this
  flow: x+ = x + dt v + dt^2 u / 2, v+ = v + dt u; cost dt per step, no discount;
- V(x+) bilinear in the grid values, the weights the transition probabilities; a step whose
  end leaves the box is not allowed (the box is a state constraint);
- the target {T0 <= 1} at the grid points (value 0);
- feasible states: p >= 1/2, p the largest probability over policies that the interpolation
  chain reaches the target before it is stuck (value iteration on p, maximized, a `give up`
  worth 0); a step reads only its feasible corners, weights renormalized; a step with no
  feasible corner of positive weight is not allowed;
- states from which no policy reaches the target with probability 1 (over the renormalized
  steps: the greatest fixed point of "the target is reachable using only steps that stay in
  the set", by breadth-first search) are inf.
Then Jacobi value iteration, all states at once by sparse products, from above (1e9, so
every value falls and none is mistaken for converged while waiting for the target's front),
until the largest relative change of a sweep is at most TOL (the plain residual rule: not a
proven bound).

Usage: numpy_double_integrator.py N OUT.npy [--tol 1e-9]
Prints one JSON line: sweeps, seconds, the errors against the closed form (bench/di_exact.py).
"""

import argparse
import json
import os
import sys
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

sys.path.insert(0, os.path.dirname(__file__))
import di_exact  # noqa: E402

LO, HI = -2.0, 2.0
CONTROLS = (-1.0, 0.0, 1.0)
BIG = 1e9


def steps(n, dt):
    """Per control: the mask of states whose step stays in the box and the sparse matrix of
    its bilinear weights (rows of states outside the mask empty)."""
    x, v = di_exact.grid(n, LO, HI)
    x, v = x.ravel(), v.ravel()
    h = (HI - LO) / (n - 1)
    out = []
    for u in CONTROLS:
        xp, vp = x + dt * v + dt * dt * u / 2, v + dt * u
        ok = (xp >= LO) & (xp <= HI) & (vp >= LO) & (vp <= HI)
        fx, fv = (xp[ok] - LO) / h, (vp[ok] - LO) / h
        ix = np.clip(np.floor(fx), 0, n - 2).astype(np.int64)
        iv = np.clip(np.floor(fv), 0, n - 2).astype(np.int64)
        wx, wv = fx - ix, fv - iv
        rows = np.nonzero(ok)[0]
        r, c, w = [], [], []
        for dx, dv, wt in ((0, 0, (1 - wx) * (1 - wv)), (1, 0, wx * (1 - wv)),
                           (0, 1, (1 - wx) * wv), (1, 1, wx * wv)):
            keep = wt > 0
            r.append(rows[keep])
            c.append(((ix + dx) * n + iv + dv)[keep])
            w.append(wt[keep])
        m = sp.csr_matrix((np.concatenate(w), (np.concatenate(r), np.concatenate(c))),
                          shape=(n * n, n * n))
        out.append((ok, m))
    return out


def feasible(mats, target, tol=1e-12, limit=100000):
    """p >= 1/2: the largest probability that the interpolation chain reaches the target."""
    p = target.astype(np.float64)
    for _ in range(limit):
        q = np.zeros_like(p)
        for ok, m in mats:
            q = np.maximum(q, np.where(ok, m @ p, 0.0))
        q[target] = 1.0
        change = np.abs(q - p).max()
        p = q
        if change <= tol:
            break
    return p >= 0.5


def renormalized(mats, feas):
    """The steps over feasible corners only, weights renormalized; the mask of allowed ones."""
    out = []
    keep = sp.diags(feas.astype(np.float64))
    for ok, m in mats:
        m = (m @ keep).tocsr()
        m.eliminate_zeros()
        total = np.asarray(m.sum(axis=1)).ravel()
        allowed = ok & feas & (total > 0)
        scale = np.where(allowed, 1.0 / np.where(total > 0, total, 1.0), 0.0)
        out.append((allowed, (sp.diags(scale) @ m).tocsr()))
    return out


def prob1(mats, target, feas):
    """The states that reach the target with probability 1 under some policy: shrink the set
    to those reaching the target by steps whose corners all stay in it, until it is stable."""
    n = target.size
    keep = feas.copy()
    while True:
        edges_r, edges_c = [], []
        for allowed, m in mats:
            pattern = (m != 0).astype(np.float64)
            leaves = np.asarray(pattern @ (~keep).astype(np.float64)).ravel() > 0
            stay = allowed & keep & ~leaves
            coo = pattern[stay].tocoo()
            edges_r.append(np.nonzero(stay)[0][coo.row])
            edges_c.append(coo.col)
        # Reverse edges (successor -> state) from a super-source joined to the target.
        src = np.concatenate(edges_c + [np.full(int((target & keep).sum()), n)])
        dst = np.concatenate(edges_r + [np.nonzero(target & keep)[0]])
        graph = sp.csr_matrix((np.ones(src.size), (src, dst)), shape=(n + 1, n + 1))
        reached = np.zeros(n + 1, dtype=bool)
        reached[breadth_first_order(graph, n, return_predecessors=False)] = True
        reach = reached[:n] & keep
        if (reach == keep).all():
            return keep
        keep = reach


def value_iteration(mats, target, solvable, dt, tol):
    """Jacobi sweeps from above until the largest relative change is at most tol."""
    v = np.where(solvable, BIG, np.inf)
    v[target] = 0.0
    sweeps = 0
    while True:
        q = np.full_like(v, np.inf)
        for allowed, m in mats:
            q = np.minimum(q, np.where(allowed, dt + m @ v, np.inf))
        q = np.where(solvable, np.minimum(q, BIG), np.inf)
        q[target] = 0.0
        sweeps += 1
        fin = solvable & np.isfinite(q)
        change = (np.abs(q[fin] - v[fin]) / np.maximum(np.abs(q[fin]), 1.0)).max()
        v = q
        if change <= tol:
            return v, sweeps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("out")
    ap.add_argument("--tol", type=float, default=1e-9)
    a = ap.parse_args()
    start = time.perf_counter()
    dt = (HI - LO) / (a.n - 1)
    x, v = di_exact.grid(a.n, LO, HI)
    target = (di_exact.t0(x, v) <= di_exact.TAU).ravel()
    mats = steps(a.n, dt)
    feas = feasible(mats, target)
    mats = renormalized(mats, feas)
    solvable = prob1(mats, target, feas)
    values, sweeps = value_iteration(mats, target, solvable, dt, a.tol)
    values = values.reshape(a.n, a.n)
    values[values >= BIG / 2] = np.inf
    seconds = time.perf_counter() - start
    np.save(a.out, values)
    print(json.dumps({
        "tool": "numpy",
        "n": a.n,
        "dt": dt,
        "tol": a.tol,
        "sweeps": sweeps,
        "infeasible": int((~feas).sum()),
        "inf": int((~np.isfinite(values)).sum()),
        "seconds": round(seconds, 3),
        **di_exact.errors(values),
    }))


if __name__ == "__main__":
    main()
