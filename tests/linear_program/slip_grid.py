"""Exact values of examples/slip_grid.hyb at N = 6, for tests/linear_program.rs.

Policy iteration in numpy, independent of hybridc: each policy is evaluated by a dense
linear solve of (I - P_pi) V = 1 over the non-target states, then improved greedily (a
strict improvement of more than 1e-12 needed to switch), until stable. The slip grid: a
move goes its way with probability 0.8 and sideways with 0.1 each; a move off the grid
stays put; every step costs 1; the target is (N-1, N-1). Prints V at a few states.
"""
import numpy as np

N = 6
n = N * N
idx = lambda x, y: x * N + y  # x is the slower coordinate, as in hybridc's layout
target = idx(N - 1, N - 1)


def move(x, y, dx, dy):
    nx, ny = x + dx, y + dy
    return (nx, ny) if 0 <= nx < N and 0 <= ny < N else (x, y)


ACTIONS = {  # name: [(prob, dx, dy)]
    "up": [(0.8, 0, 1), (0.1, -1, 0), (0.1, 1, 0)],
    "down": [(0.8, 0, -1), (0.1, -1, 0), (0.1, 1, 0)],
    "left": [(0.8, -1, 0), (0.1, 0, -1), (0.1, 0, 1)],
    "right": [(0.8, 1, 0), (0.1, 0, -1), (0.1, 0, 1)],
}
names = list(ACTIONS)
P = np.zeros((len(names), n, n))
for a, name in enumerate(names):
    for x in range(N):
        for y in range(N):
            for p, dx, dy in ACTIONS[name]:
                P[a, idx(x, y), idx(*move(x, y, dx, dy))] += p
others = [s for s in range(n) if s != target]


def evaluate(pol):
    A = np.eye(len(others)) - np.array([[P[pol[s], s, t] for t in others] for s in others])
    v = np.zeros(n)
    v[others] = np.linalg.solve(A, np.ones(len(others)))
    return v


pol = np.full(n, names.index("right"))
pol[[idx(N - 1, y) for y in range(N)]] = names.index("up")  # proper from the start
while True:
    v = evaluate(pol)
    q = 1.0 + P @ v  # q[a, s]
    new = pol.copy()
    for s in others:
        best = int(np.argmin(q[:, s]))
        if q[best, s] < q[pol[s], s] - 1e-12:
            new[s] = best
    if (new == pol).all():
        break
    pol = new
for x, y in [(0, 0), (2, 3), (4, 5), (5, 4), (5, 0)]:
    print("V(x=%d, y=%d) = %.15g" % (x, y, v[idx(x, y)]))
