#!/usr/bin/env python3
"""Independent checks of the reference suite's closed forms (tests/reference/exact.rs).

Each value is recomputed here without the closed form: by root finding over bang-bang
switching times, by minimizing over headings, by scipy's Riccati solver, by integrating the
dynamics with scipy's ODE solver and its event location, and by a fine dynamic program. The
output, pinned in check.out, is copied into exact::CHECKS; tests/reference.rs asserts that
the closed forms reproduce it (to 1e-9, relative). Also checked here: the claims the classification
relies on (optimal paths inside the box, the LQ trajectories' extent).

Run: python3 -m venv /tmp/refvenv && /tmp/refvenv/bin/pip install numpy scipy
     /tmp/refvenv/bin/python tests/reference/check.py > tests/reference/check.out
"""

import math

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.linalg import solve_continuous_are
from scipy.optimize import brentq, minimize_scalar

OUT = []


def pin(problem, mode, point, value):
    OUT.append((problem, mode, point, float(value)))


def bang_bang_time(x, v):
    """Minimum time of x' = v, v' = u, |u| <= 1 to the origin, by root finding: for each sign
    of the first arc, find the switch time t1 after which the opposite arc ends at rest at 0;
    return the least total time and the largest |v| along that path."""
    best = (math.inf, 0.0)
    for u in (1.0, -1.0):
        # After t1 on u: (x1, v1); then -u for t2 = |v1| brings v to 0 only if v1 has sign u.
        def miss(t1):
            x1 = x + v * t1 + u * t1 * t1 / 2
            v1 = v + u * t1
            t2 = v1 / u  # time to stop under -u
            return x1 + v1 * t2 - u * t2 * t2 / 2

        # t1 must make v1 of sign u (t2 >= 0): t1 >= -v/u.
        lo = max(0.0, -v / u)
        hi = lo + 20.0
        ts = np.linspace(lo, hi, 4001)
        ms = [miss(t) for t in ts]
        for a, b, ma, mb in zip(ts, ts[1:], ms, ms[1:]):
            if ma == 0.0 or ma * mb < 0:
                t1 = a if ma == 0.0 else brentq(miss, a, b, xtol=1e-15)
                v1 = v + u * t1
                total = t1 + v1 / u
                if total < best[0]:
                    best = (total, max(abs(v), abs(v1)))
                break
    return best


def double_integrator():
    for x, v in [(1.0, 0.0), (-1.5, 1.0), (0.5, -1.2), (1.8, 0.5), (-0.4, -1.6)]:
        t, top = bang_bang_time(x, v)
        # The path stays in the box: speeds below 2, and positions within the braking limits.
        assert top <= 2.0
        pin("double_integrator", "main", (x, v), t - 1.0)


def zermelo():
    w, r = 0.5, 0.1
    for px, py in [(-0.8, 0.4), (0.9, -0.9), (0.0, 0.7), (-1.0, -1.0), (0.5, 0.1)]:
        def hit(theta):
            vx, vy = w + math.cos(theta), math.sin(theta)
            # First T >= 0 with |p + T vel| = r (inf if the line misses the disk).
            a = vx * vx + vy * vy
            b = 2 * (px * vx + py * vy)
            c = px * px + py * py - r * r
            disc = b * b - 4 * a * c
            if disc < 0:
                return math.inf
            t = (-b - math.sqrt(disc)) / (2 * a)
            return t if t >= 0 else math.inf

        thetas = np.linspace(-math.pi, math.pi, 20001)
        i = int(np.argmin([hit(t) for t in thetas]))
        res = minimize_scalar(hit, bounds=(thetas[max(i - 1, 0)], thetas[min(i + 1, 20000)]),
                              method="bounded", options={"xatol": 1e-13})
        pin("zermelo", "main", (px, py), res.fun)


def lq():
    lam = 1.0
    a = np.array([[0.0, 1.0], [0.0, 0.0]]) - lam / 2 * np.eye(2)
    b = np.array([[0.0], [1.0]])
    p = solve_continuous_are(a, b, np.eye(2), np.eye(1))
    print(f"# lq: P = [[{p[0, 0]:.15f}, {p[0, 1]:.15f}], [{p[1, 0]:.15f}, {p[1, 1]:.15f}]]")
    for x, v in [(1.0, 0.0), (0.5, -0.5), (-1.0, 1.0), (0.25, 0.75)]:
        z = np.array([x, v])
        pin("lq", "main", (x, v), float(z @ p @ z))
    # The optimal closed loop from |x|, |v| <= 1 stays well inside the box [-2, 2]^2.
    k = b.T @ p
    acl = np.array([[0.0, 1.0], [0.0, 0.0]]) - b @ k
    top, utop = 0.0, 0.0
    for x in np.linspace(-1, 1, 11):
        for v in np.linspace(-1, 1, 11):
            sol = solve_ivp(lambda t, z: acl @ z, (0, 20), [x, v], max_step=0.01)
            top = max(top, np.abs(sol.y).max())
            utop = max(utop, np.abs(k @ sol.y).max())
    print(f"# lq: optimal trajectories from |x|, |v| <= 1 reach |x|, |v| <= {top:.3f}, |u| <= {utop:.3f}")


def wall():
    l, vm = 4.0, 1.5
    for x, v in [(0.0, 0.0), (1.0, 1.5), (2.0, 0.5), (3.0, 0.2), (0.5, 1.0)]:
        # Run the bang-cruise-bang policy through the ODE solver: accelerate until the speed
        # limit or the braking curve v^2/2 = L - x, cruise at the limit until the braking
        # curve, brake to rest. It must end at rest at the wall; its duration is the value.
        state, t = np.array([x, v]), 0.0

        def brake_curve(_t, z):
            return z[1] ** 2 / 2 - (l - z[0])

        brake_curve.terminal = True

        def at_limit(_t, z):
            return z[1] - vm

        at_limit.terminal = True
        s = solve_ivp(lambda _t, z: [z[1], 1.0], (0, 50), state, events=[brake_curve, at_limit],
                      rtol=1e-12, atol=1e-12)
        t += s.t[-1]
        state = s.y[:, -1]
        if s.status == 1 and len(s.t_events[1]) > 0:
            s = solve_ivp(lambda _t, z: [z[1], 0.0], (0, 50), state, events=[brake_curve],
                          rtol=1e-12, atol=1e-12)
            t += s.t[-1]
            state = s.y[:, -1]

        def stopped(_t, z):
            return z[1]

        stopped.terminal = True
        s = solve_ivp(lambda _t, z: [z[1], -1.0], (0, 50), state, events=[stopped],
                      rtol=1e-12, atol=1e-12)
        t += s.t[-1]
        end = s.y[:, -1]
        assert abs(end[0] - l) < 1e-8 and abs(end[1]) < 1e-8, end
        pin("wall", "main", (x, v), t - 1.0)


def hysteresis():
    lam = 0.5
    for mode, x in [("on", 1.0), ("off", 1.0), ("off", 2.0), ("on", 0.0), ("on", 1.45)]:
        # Integrate the discounted cost along the hybrid trajectory for 80 time units
        # (exp(-40) of the tail remains), locating each threshold crossing as an event.
        total, t, m, z = 0.0, 0.0, mode, x
        while t < 80.0:
            if m == "on":
                f = lambda _t, y: [2.0 - y[0], math.exp(-lam * _t) * ((y[0] - 1) ** 2 + 1)]
                ev = lambda _t, y: y[0] - 1.5
            else:
                f = lambda _t, y: [-y[0], math.exp(-lam * _t) * (y[0] - 1) ** 2]
                ev = lambda _t, y: y[0] - 0.5
            ev.terminal = True
            s = solve_ivp(f, (t, 80.0), [z, 0.0], events=ev, rtol=1e-12, atol=1e-14)
            total += s.y[1, -1]
            t, z = s.t[-1], s.y[0, -1]
            m = "off" if m == "on" else "on"
        pin("hysteresis", mode, (x, 0.0), total)


def ball():
    g, c, lam = 9.81, 0.8, 0.5
    for h, v in [(1.25, 0.0), (2.0, 0.0), (0.5, 3.0), (1.0, -2.0), (0.0, 5.0)]:
        total, t, z = 0.0, 0.0, [h, v, 0.0]

        def floor(_t, y):
            return y[0]

        floor.terminal = True
        floor.direction = -1
        while t < 60.0 and (z[0] > 0 or z[1] > 1e-9):
            s = solve_ivp(lambda _t, y: [y[1], -g, math.exp(-lam * _t) * y[0]], (t, 60.0),
                          z, events=floor, rtol=1e-12, atol=1e-14)
            total += s.y[2, -1]
            t = s.t[-1]
            # Bounce: h := 0, v := -c v (the flight after has speed c times the impact's).
            z = [0.0, -c * s.y[1, -1], 0.0]
            if s.status != 1:
                break
        pin("ball", "main", (h, v), total)


def attitude():
    for th, w in [(-math.pi / 2, 0.0), (3.0, 0.0), (-3.0, 1.5), (2.0, -2.0), (0.5, 1.5)]:
        best = min(bang_bang_time(th + 2 * math.pi * k, w) for k in range(-3, 4))
        assert best[1] <= 2.75, best
        pin("attitude", "main", (th, w), best[0] - 1.0)


def gears():
    # A dynamic program on a fine grid of x (the exact per-distance costs integrated by
    # quad): V_m(x) = min(cost of the mode's leg over [x - dx, x] + V_m(x - dx),
    # C + V_other(x)), switching both ways allowed, solved upward from the target x = 0.
    c, n, hi = 0.3, 30000, 2.5
    xs = np.linspace(0.0, hi, n + 1)
    slow, fast = np.zeros(n + 1), np.zeros(n + 1)
    for i in range(1, n + 1):
        a, b = xs[i - 1], xs[i]
        leg_s = quad(lambda s: 1.0 / (1 + s), a, b)[0]
        leg_f = quad(lambda s: 2.0 / (3 * (1 + s)), a, b)[0]
        s_stay, f_stay = slow[i - 1] + leg_s, fast[i - 1] + leg_f
        slow[i] = min(s_stay, c + f_stay)
        fast[i] = min(f_stay, c + s_stay)
    for mode, x in [("slow", 2.125), ("slow", 0.5), ("fast", 1.0), ("slow", 1.5), ("fast", 2.5)]:
        i = int(round(x / hi * n))
        assert abs(xs[i] - x) < 1e-12
        pin("gears", mode, (x, 0.0), float({"slow": slow, "fast": fast}[mode][i]))


for f in [double_integrator, zermelo, lq, wall, hysteresis, ball, attitude, gears]:
    f()
for problem, mode, (a, b), value in OUT:
    print(f'    ("{problem}", "{mode}", [{a!r}, {b!r}], {value!r}),')
