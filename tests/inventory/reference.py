"""Independent reference for examples/inventory.hyb: the (s, S) band of the impulse-control
(quasi-variational inequality) problem, by two methods that share nothing with hybridc.

The discrete problem (the same as the example's): stock x in -B..M (negative = backlog),
demand d in {0, 1, 2, 3} with probabilities PD each period. At x the controller either lets
the period run (cost L(x) = E[H max(x - d, 0) + P max(d - x, 0)], next stock max(x - d, -B),
discount BETA) or orders up to y in x+1..M at the fixed cost K (instant, undiscounted), so

    V(x) = min( L(x) + BETA * E V(max(x - d, -B)),  K + min_{y > x} V(y) ).

1. Value iteration on that equation (numpy) to a residual of 1e-13.
2. Every (s, S) policy (order up to S when x <= s) evaluated exactly by a linear solve;
   the best pair (by the sum of its values) and its values.
Both must give the same band and values; prints `s S`, the value at x = 0 and every value.
`python3 reference.py 0.999` takes another discount (the example's `--set BETA=0.999`).
"""
import sys

import numpy as np

B, M = 10, 20
H, P, K = 1.0, 9.0, 12.0
BETA = float(sys.argv[1]) if len(sys.argv) > 1 else 0.95
PD = [0.1, 0.3, 0.4, 0.2]
xs = np.arange(-B, M + 1)
n = len(xs)
idx = lambda x: x + B


def L(x):
    return sum(p * (H * max(x - d, 0) + P * max(d - x, 0)) for d, p in enumerate(PD))


Lv = np.array([L(x) for x in xs])
# Transition matrix of "let the period run".
T = np.zeros((n, n))
for x in xs:
    for d, p in enumerate(PD):
        T[idx(x), idx(max(x - d, -B))] += p


def bellman(v):
    run = Lv + BETA * T @ v
    # best y > x: suffix minimum of v over indices > i
    suffix = np.full(n, np.inf)
    for i in range(n - 2, -1, -1):
        suffix[i] = min(suffix[i + 1], v[i + 1])
    order = K + suffix
    return np.minimum(run, order), run, order


v = np.zeros(n)
for it in range(10000000):
    new, run, order = bellman(v)
    if np.max(np.abs(new - v)) < 1e-13:
        v = new
        break
    v = new
new, run, order = bellman(v)
orders = [x for x in xs if order[idx(x)] < run[idx(x)] - 1e-9]
s_vi = max(orders)
S_vi = int(xs[idx(s_vi) + 1 + np.argmin(v[idx(s_vi) + 1:])])
assert orders == list(range(-B, s_vi + 1)), orders


def evaluate(s, S):
    # Order-up-to-S below s: V(x) = K + V(S) for x <= s, else the period runs.
    A = np.eye(n)
    b = np.zeros(n)
    for x in xs:
        i = idx(x)
        if x <= s:
            A[i, idx(S)] -= 1.0
            b[i] = K
        else:
            A[i] -= BETA * T[i]
            b[i] = Lv[i]
    return np.linalg.solve(A, b)


best = None
for s in range(-B, M):
    for S in range(s + 1, M + 1):
        w = evaluate(s, S)
        if best is None or w.sum() < best[0] - 1e-9:
            best = (w.sum(), s, S, w)
_, s_ss, S_ss, w = best
assert (s_ss, S_ss) == (s_vi, S_vi), (s_ss, S_ss, s_vi, S_vi)
assert np.max(np.abs(w - v)) < 1e-9, np.max(np.abs(w - v))
print(s_vi, S_vi)
print("V(0) = %.12g (exactly, from the (s, S) solve: %r)" % (v[idx(0)], float(w[idx(0)])))
print("V =", " ".join("%d:%.12g" % (x, v[idx(x)]) for x in xs))
