"""An independent check of the closed form of tests/shoot/push_brake.hyb (tests/shoot.rs).

Direct transcription with scipy's SLSQP: 20 piecewise-constant controls per mode, each free in
[0, 1], and the two mode durations free; the motion of x'' = -A1 u (push), then A2 u (brake)
integrated exactly per piece (constant acceleration); minimize T1 + T2 + C_SW subject to the
target box at the end. Run: python3 tests/shoot/check.py (numpy and scipy).
"""
import numpy as np
from scipy.optimize import minimize

A1, A2, C_SW, X0, BOX, K = 1.0, 2.0, 0.25, 2.0, 0.1, 20


def end_point(z):
    t1, t2 = z[0], z[1]
    u = z[2:]
    x, v = X0, 0.0
    for k in range(2 * K):
        h = (t1 if k < K else t2) / K
        a = -A1 * u[k] if k < K else A2 * u[k]
        x, v = x + v * h + 0.5 * a * h * h, v + a * h
    return x, v


def box(z):
    x, v = end_point(z)
    return np.array([BOX - x, x + BOX, BOX - v, v + BOX])


z0 = np.concatenate([[1.0, 1.0], np.full(2 * K, 0.5)])
bounds = [(0, 10), (0, 10)] + [(0, 1)] * (2 * K)
res = minimize(lambda z: z[0] + z[1] + C_SW, z0, method="SLSQP", bounds=bounds,
               constraints=[{"type": "ineq", "fun": box}], options={"ftol": 1e-12, "maxiter": 500})
v = np.sqrt(2 * A1 * A2 * (X0 - BOX + BOX ** 2 / (2 * A2)) / (A1 + A2))
print("SLSQP cost", res.fun, "switch at", res.x[0], "min/max u", res.x[2:].min(), res.x[2:].max())
print("closed form", v / A1 + (v - BOX) / A2 + C_SW, "switch at", v / A1)
