#!/usr/bin/env python3
"""Aggregation multigrid for the slip grid's policy evaluation: a prototype (issue 12, goal 2).

Not part of hybridc: numpy and scipy, to measure whether a multilevel solve would cut the
sweep count that bounds value iteration on the slip grid (examples/slip_grid.hyb). Two
experiments (BENCHMARKS.md, "Other discrete families against Storm", last part):

  linear N   The optimal policy's linear system (I - P) V = c (found by policy iteration
             with sparse LU), solved by W-cycles: 2 x 2 cell aggregates (piecewise-constant
             prolongation P, restriction P^T, Galerkin coarse operators P^T A P) down to
             at most 64 cells, one forward and one backward Gauss-Seidel sweep before and
             after each coarse correction, a direct solve at the bottom. Prints the
             relative error of V against the sparse LU solution after each cycle, from the
             start value hybridc uses (the number of states, a pessimistic guess).
  pi N       Policy iteration from an attractor policy (a choice that can move one layer
             closer to the target), each evaluation by W-cycles to a relative residual of
             1e-3 (1e-4 after the first): the sweep-equivalents spent (a W-cycle counted as
             8.5 sweeps) and the error per improvement.

  bc N       Bertsekas-Castanon adaptive aggregation: value iteration (one Gauss-Seidel
             sweep of the greedy policy, alternating forward and backward) from the
             pessimistic start, and every 5 sweeps from sweep K (10 and 40) a correction
             V += W y, W the indicator of 10 groups of states by quantiles of the
             residual T V - V, y solving the aggregate system (I - Q) y = W+ r. Prints
             the sweeps to a relative change of 1e-7 and the error, with and without.

  vimg N     Value iteration (backward Gauss-Seidel sweeps of the greedy policy) from the
             start hybridc uses where every step pays, k n(s) (n the breadth-first steps to
             the target, k the first of 1.5, 3, ... with T V <= V), with a W-cycle correction
             on the greedy policy's residual every E = 5 and 10 sweeps, and without (E = 0).
             Prints the sweep-equivalents (a W-cycle counted as 8.5) to a relative error of
             1e-7.
  gmres N    GMRES(30) on the linear system of the greedy policy of that start, plain and
             preconditioned by one W-cycle: iterations to a relative residual of 1e-9.
  levels N   Value iteration as in vimg, with a correction every E = 5 and 20 sweeps that
             aggregates the states by breadth-first layer (the direction the values travel):
             the Galerkin system of the layers, solved exactly.
  air N      pyamg's AIR (approximate ideal restriction, an algebraic multigrid made for
             upwind transport) and classical Ruge-Stueben AMG on the greedy policy's system
             of the shaped start: setup, V-cycles to 1e-10, operator complexity.
  queues C   The two queues (bench/families/queues.hyb) under the c-mu policy: sparse LU
             (SuperLU, two orderings), GMRES preconditioned by incomplete LU, and AIR.

Usage: python3 bench/multigrid_prototype.py linear 200
Needs: pip install numpy scipy (and pyamg for air and queues). Sizes up to N = 400 take a few
minutes; air 1000 about a minute and 6 GB.
"""
import sys

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

MOVES = [((0, 1), (-1, 0), (1, 0)), ((0, -1), (-1, 0), (1, 0)),
         ((-1, 0), (0, -1), (0, 1)), ((1, 0), (0, -1), (0, 1))]
PROBS = (0.8, 0.1, 0.1)


def slip_grid(n_side):
    """One sparse transition matrix per move (index x * N + y; a blocked branch stays) and
    the target mask (the far corner)."""
    n = n_side * n_side
    x, y = np.divmod(np.arange(n), n_side)
    mats = []
    for move in MOVES:
        rows, cols, vals = [], [], []
        for (dx, dy), p in zip(move, PROBS):
            nx, ny = x + dx, y + dy
            inside = (nx >= 0) & (nx < n_side) & (ny >= 0) & (ny < n_side)
            rows.append(np.arange(n))
            cols.append(np.where(inside, nx * n_side + ny, np.arange(n)))
            vals.append(np.full(n, p))
        mats.append(sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                   np.concatenate(cols))), shape=(n, n)))
    target = np.zeros(n, bool)
    target[n - 1] = True
    return mats, target


def policy_matrix(mats, policy, target):
    """The transition matrix of a policy, with empty rows at the target."""
    n = len(policy)
    out = sp.csr_matrix((n, n))
    for a, m in enumerate(mats):
        out = out + sp.diags(((policy == a) & ~target).astype(float)) @ m
    return out.tocsr()


def optimal(mats, target):
    """Policy iteration with sparse LU: the optimal policy and its values."""
    n = len(target)
    cost = np.where(target, 0.0, 1.0)
    x, y = np.divmod(np.arange(n), int(np.sqrt(n)))
    policy = np.where(x < y, 3, 0)
    while True:
        a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsc()
        v = spl.spsolve(a, cost)
        q = np.stack([1 + m @ v for m in mats])
        keep = q[policy, np.arange(n)] <= q.min(0) + 1e-12
        new = np.where(keep, policy, np.argmin(q, 0))
        if (new == policy).all():
            return policy, v
        policy = new


class Level:
    """One level: its matrix, its triangular parts for Gauss-Seidel, and the aggregation to
    the next (or the LU factors at the bottom)."""

    def __init__(self, a):
        self.a = a.tocsr()
        self.lower = sp.tril(self.a, 0, format="csr")
        self.strict_upper = sp.triu(self.a, 1, format="csr")
        self.upper = sp.triu(self.a, 0, format="csr")
        self.strict_lower = sp.tril(self.a, -1, format="csr")
        self.p = None
        self.lu = None

    def smooth(self, b, x):
        x = spl.spsolve_triangular(self.lower, b - self.strict_upper @ x, lower=True)
        return spl.spsolve_triangular(self.upper, b - self.strict_lower @ x, lower=False)


def hierarchy(a, nx, ny, coarsest=64):
    """2 x 2 aggregates, Galerkin coarse operators, down to `coarsest` cells."""
    levels = []
    while True:
        level = Level(a)
        levels.append(level)
        if nx * ny <= coarsest:
            level.lu = spl.splu(level.a.tocsc())
            return levels
        cx, cy = (nx + 1) // 2, (ny + 1) // 2
        x, y = np.divmod(np.arange(nx * ny), ny)
        level.p = sp.csr_matrix((np.ones(nx * ny), (np.arange(nx * ny), (x // 2) * cy + y // 2)),
                                shape=(nx * ny, cx * cy))
        a = (level.p.T @ level.a @ level.p).tocsr()
        nx, ny = cx, cy


def w_cycle(levels, k, b, x):
    level = levels[k]
    if level.lu is not None:
        return level.lu.solve(b)
    x = level.smooth(b, x)
    coarse_b = level.p.T @ (b - level.a @ x)
    e = np.zeros(coarse_b.shape)
    for _ in range(2):
        e = w_cycle(levels, k + 1, coarse_b, e)
    return level.smooth(b, x + level.p @ e)


def linear(n_side):
    mats, target = slip_grid(n_side)
    policy, exact = optimal(mats, target)
    n = n_side * n_side
    a = sp.eye(n) - policy_matrix(mats, policy, target)
    cost = np.where(target, 0.0, 1.0)
    levels = hierarchy(a, n_side, n_side)
    print(f"N = {n_side}: V(0,0) = {exact[0]:.10g}, levels {[lv.a.shape[0] for lv in levels]}")
    v = np.where(target, 0.0, float(n))
    for cycle in range(1, 41):
        v = w_cycle(levels, 0, cost, v)
        err = np.abs(v - exact).max() / exact.max()
        print(f"  W-cycle {cycle}: relative error {err:.3e}")
        if err < 1e-9:
            break


def bfs_layers(mats, target):
    """Breadth-first steps to the target over every move."""
    graph = (sum(mats) > 0).astype(float).tocsr()
    layer = np.full(len(target), -1)
    layer[target] = 0
    front, k = target.copy(), 0
    while front.any():
        k += 1
        new = ((graph @ front.astype(float)) > 0) & (layer < 0)
        layer[new] = k
        front = new
    return layer


def attractor(mats, target):
    """A choice that can move one breadth-first layer closer to the target."""
    n = len(target)
    layer = bfs_layers(mats, target)
    policy = np.full(n, -1)
    for a, m in enumerate(mats):
        c = m.tocoo()
        closer = np.zeros(n, bool)
        closer[c.row[layer[c.col] < layer[c.row]]] = True
        policy = np.where((policy < 0) & closer, a, policy)
    policy[target] = 0
    return policy


def policy_iteration(n_side):
    mats, target = slip_grid(n_side)
    _, exact = optimal(mats, target)
    n = n_side * n_side
    cost = np.where(target, 0.0, 1.0)
    policy, v, work = attractor(mats, target), np.zeros(n), 0.0
    for step in range(30):
        a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsr()
        levels = hierarchy(a, n_side, n_side)
        aim = 1e-3 if step == 0 else 1e-4
        for _ in range(100):
            if np.abs(cost - a @ v).max() / max(np.abs(v).max(), 1) < aim:
                break
            v = w_cycle(levels, 0, cost, v)
            work += 8.5
        q = np.stack([1 + m @ v for m in mats])
        work += 1
        keep = q[policy, np.arange(n)] <= q.min(0) * (1 + 1e-12)
        new = np.where(keep | target, policy, np.argmin(q, 0))
        err = np.abs(v - exact).max() / exact.max()
        print(f"  improvement {step}: {int((new != policy).sum())} switch, "
              f"relative error {err:.2e}, {work:.0f} sweep-equivalents")
        if not np.isfinite(err) or (new == policy).all():
            break
        policy = new


def greedy(mats, target, v):
    """The Bellman update of the slip grid (unit costs, 0 at the target) and its policy."""
    q = np.stack([1.0 + m @ v for m in mats])
    tv = q.min(0)
    tv[target] = 0.0
    return tv, q.argmin(0)


def aggregate_correction(mats, target, v, tv, policy, groups=10):
    """Bertsekas-Castanon: the correction W y, with W the groups of states by residual."""
    n, active = len(v), ~target
    r = tv - v
    cuts = np.quantile(r[active], np.linspace(0, 1, groups + 1)[1:-1])
    g = np.searchsorted(cuts, r[active])
    w = sp.csr_matrix((np.ones(active.sum()), (np.nonzero(active)[0], g)), shape=(n, groups))
    sizes = np.asarray(w.sum(0)).ravel()
    q = (w.T @ policy_matrix(mats, policy, target) @ w).toarray() / sizes[:, None]
    y = np.linalg.solve(np.eye(groups) - q, (w.T @ r) / sizes)
    return w @ y


def aggregated_vi(mats, target, exact, first):
    """Sweeps to a relative change of 1e-7 and the error; `first` None: no corrections."""
    n = len(target)
    v = np.where(target, 0.0, float(n))
    cost = np.where(target, 0.0, 1.0)
    for k in range(20000):
        tv, policy = greedy(mats, target, v)
        if first is not None and k >= first and k % 5 == 4:
            step = aggregate_correction(mats, target, v, tv, policy)
            print(f"    sweep {k}: correction up to {np.abs(step).max():.3g}, "
                  f"residual {np.abs(tv - v).max():.3g}")
            v = v + step
            v[target] = 0.0
            tv, policy = greedy(mats, target, v)
        level = Level(sp.eye(n) - policy_matrix(mats, policy, target))
        x = spl.spsolve_triangular(level.lower, cost - level.strict_upper @ v, lower=True) \
            if k % 2 == 0 else \
            spl.spsolve_triangular(level.upper, cost - level.strict_lower @ v, lower=False)
        change = np.abs(x - v).max() / max(np.abs(x).max(), 1)
        v = x
        if not np.isfinite(change) or change < 1e-7:
            break
    return k + 1, np.abs(v - exact).max() / exact.max()


def residual_aggregation(n_side):
    mats, target = slip_grid(n_side)
    _, exact = optimal(mats, target)
    for first in (None, 40, 10):
        label = "plain value iteration" if first is None else f"corrections from sweep {first}"
        print(f"  {label}:")
        sweeps, err = aggregated_vi(mats, target, exact, first)
        print(f"  {label}: {sweeps} sweeps, relative error {err:.2e}")


def shaped_start(mats, target):
    """k n(s) for the first k of 1.5, 3, ... whose Bellman step lowers no value."""
    d = bfs_layers(mats, target).astype(float)
    for k in (1.5 * 2 ** i for i in range(8)):
        v = k * d
        if (greedy(mats, target, v)[0] <= v + 1e-9).all():
            return v
    raise RuntimeError("no shaped start")


def vi_multigrid(n_side, every):
    mats, target = slip_grid(n_side)
    _, exact = optimal(mats, target)
    n, cost = n_side * n_side, np.where(target, 0.0, 1.0)
    v, work = shaped_start(mats, target), 0.0
    for sweep in range(20000):
        _, policy = greedy(mats, target, v)
        a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsr()
        if every and sweep % every == 0:
            e = w_cycle(hierarchy(a, n_side, n_side), 0, cost - a @ v, np.zeros(n))
            work += 8.5
            v = v + e
            v[target] = 0.0
            _, policy = greedy(mats, target, v)
            a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsr()
        upper = sp.triu(a, 0, format="csr")
        v = spl.spsolve_triangular(upper, cost - sp.tril(a, -1, format="csr") @ v, lower=False)
        work += 1
        err = np.abs(v - exact).max() / exact.max()
        if not np.isfinite(err) or err > 1e6:
            print(f"N = {n_side}, correction every {every}: diverged (error {err:.1e})")
            return
        if err < 1e-7:
            break
    print(f"N = {n_side}, correction every {every}: {work:.0f} sweep-equivalents")


def gmres_counts(n_side):
    mats, target = slip_grid(n_side)
    n, cost = n_side * n_side, np.where(target, 0.0, 1.0)
    _, policy = greedy(mats, target, shaped_start(mats, target))
    a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsr()
    levels = hierarchy(a, n_side, n_side)
    cycle = spl.LinearOperator((n, n), matvec=lambda b: w_cycle(levels, 0, b, np.zeros(n)))
    for name, m in (("plain", None), ("W-cycle preconditioned", cycle)):
        count = [0]
        spl.gmres(a, cost, M=m, rtol=1e-9, restart=30, maxiter=300,
                  callback=lambda r: count.__setitem__(0, count[0] + 1), callback_type="pr_norm")
        print(f"N = {n_side}, GMRES {name}: {count[0]} iterations")


def layer_correction(mats, target, v, policy, layer):
    """The correction W y, W the indicator of the breadth-first layers, y solving the
    Galerkin system W^T (I - P) W y = W^T r of the greedy policy's residual r."""
    n = len(v)
    p = policy_matrix(mats, policy, target)
    r = np.where(target, 0.0, 1.0) + p @ v - v
    r[target] = 0.0
    w = sp.csr_matrix((np.ones(n), (np.arange(n), layer)), shape=(n, layer.max() + 1))
    return w @ spl.spsolve((w.T @ (sp.eye(n) - p) @ w).tocsc(), w.T @ r)


def vi_layers(n_side, every):
    mats, target = slip_grid(n_side)
    _, exact = optimal(mats, target)
    n, cost = n_side * n_side, np.where(target, 0.0, 1.0)
    layer = bfs_layers(mats, target)
    v, work = shaped_start(mats, target), 0.0
    for sweep in range(20000):
        _, policy = greedy(mats, target, v)
        if every and sweep % every == 0:
            v = v + layer_correction(mats, target, v, policy, layer)
            v[target] = 0.0
            work += 2
            _, policy = greedy(mats, target, v)
        a = (sp.eye(n) - policy_matrix(mats, policy, target)).tocsr()
        v = spl.spsolve_triangular(sp.triu(a, 0, format="csr"),
                                   cost - sp.tril(a, -1, format="csr") @ v, lower=False)
        work += 1
        err = np.abs(v - exact).max() / exact.max()
        if not np.isfinite(err) or err > 1e6:
            print(f"N = {n_side}, layer correction every {every}: diverged")
            return
        if err < 1e-7:
            break
    print(f"N = {n_side}, layer correction every {every}: {work:.0f} sweep-equivalents")


def amg_counts(a, b, label):
    import pyamg
    import time
    for name, make in (("AIR", pyamg.air_solver), ("Ruge-Stueben", pyamg.ruge_stuben_solver)):
        t = time.time()
        ml = make(a.tocsr())
        setup, res = time.time() - t, []
        ml.solve(b, tol=1e-10, maxiter=200, residuals=res)
        print(f"{label} {name}: setup {setup:.2f} s, {len(res) - 1} V-cycles, relative "
              f"residual {res[-1] / res[0]:.1e}, operator complexity "
              f"{ml.operator_complexity():.2f}")


def air_counts(n_side):
    mats, target = slip_grid(n_side)
    n = n_side * n_side
    _, policy = greedy(mats, target, shaped_start(mats, target))
    a = sp.eye(n) - policy_matrix(mats, policy, target)
    amg_counts(a, np.where(target, 0.0, 1.0), f"N = {n_side}")


def queues(cap):
    """The c-mu policy's system of bench/families/queues.hyb (serve queue 1 when it has a job)."""
    import time
    n = (cap + 1) ** 2
    x1, x2 = np.divmod(np.arange(n), cap + 1)
    serve1 = x1 > 0
    mu = np.where(serve1, 0.6, 0.5)
    rows, cols, vals = [], [], []
    for done in (0, 1):
        for a1 in (0, 1):
            for a2 in (0, 1):
                n1 = np.where(serve1 & (done == 1), np.maximum(x1 - 1, 0), x1)
                n2 = np.where(~serve1 & (done == 1), np.maximum(x2 - 1, 0), x2)
                rows.append(np.arange(n))
                cols.append(np.minimum(n1 + a1, cap) * (cap + 1) + np.minimum(n2 + a2, cap))
                vals.append(np.where(done, mu, 1 - mu) * (0.2 if a1 else 0.8)
                            * (0.15 if a2 else 0.85))
    p = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    target = (x1 == 0) & (x2 == 0)
    a = (sp.eye(n) - sp.diags((~target).astype(float)) @ p).tocsc()
    b = np.where(target, 0, 2 * x1 + x2).astype(float)
    at = (cap // 2) * (cap + 1) + cap // 2
    for order in ("COLAMD", "MMD_AT_PLUS_A"):
        t = time.time()
        lu = spl.splu(a, permc_spec=order)
        print(f"C = {cap}, sparse LU ({order}): {time.time() - t:.2f} s, "
              f"{(lu.L.nnz + lu.U.nnz) / n:.0f} factor entries a state, "
              f"V = {lu.solve(b)[at]:.6f}")
    for fill in (1, 5, 10):
        t = time.time()
        ilu = spl.spilu(a, fill_factor=fill, drop_tol=1e-4)
        setup, count = time.time() - t, [0]
        t = time.time()
        x, _ = spl.gmres(a, b, M=spl.LinearOperator(a.shape, ilu.solve), rtol=1e-10,
                         restart=50, maxiter=500, callback_type="pr_norm",
                         callback=lambda r: count.__setitem__(0, count[0] + 1))
        print(f"C = {cap}, GMRES with ILU (fill {fill}): setup {setup:.2f} s, {count[0]} "
              f"iterations, {time.time() - t:.2f} s, V = {x[at]:.6f}")
    amg_counts(a, b, f"C = {cap}")


if __name__ == "__main__":
    commands = {"linear": linear, "pi": policy_iteration, "bc": residual_aggregation,
                "vimg": lambda n: [vi_multigrid(n, e) for e in (0, 5, 10)],
                "gmres": gmres_counts,
                "levels": lambda n: [vi_layers(n, e) for e in (0, 5, 20)],
                "air": air_counts, "queues": queues}
    if len(sys.argv) != 3 or sys.argv[1] not in commands:
        print(__doc__)
        sys.exit(2)
    with np.errstate(all="ignore"):
        commands[sys.argv[1]](int(sys.argv[2]))
