#!/usr/bin/env python3
"""Time-to-reach of the minimum-time double integrator by hj_reachability (JAX, CPU).

x' = v, v' = u, |u| <= 1 on the grid [-2, 2]^2 of N x N points (ends included, as hybridc's
grid), target {T0 <= 1} (bench/di_exact.py). hj_reachability solves the time-dependent HJ
PDE of the backward reachable tube: the initial value l(x) = T0(x) - 1 (<= 0 exactly on the
target), the controller minimizing, and the Hamiltonian post-processed by
`hj.solver.backwards_reachable_tube` (min(H, 0): a state once in the tube stays in it). Its
value V(x, -t) <= 0 says that x reaches the target within t. We solve over the time grid
t_k = k * RECORD_DT up to HORIZON with `hj.solve` (its documented way of recording values
at given times) and take as time-to-reach the first crossing of zero, interpolated linearly
between the two recorded times around it: t = t_{k-1} + RECORD_DT * V_{k-1} / (V_{k-1} - V_k).
(The exact V(x, -t) is T0(x) - 1 - t until the origin, linear in t, so the interpolation
adds no error of its own.) States inside the target get 0; states that do not cross by the
horizon get inf.

Usage: hj_double_integrator.py N OUT.npy [--accuracy very_high] [--horizon 4.5]
       [--record-dt 0.01]
Writes the N x N time-to-reach (indexed [i_x, i_v]) to OUT.npy and prints one JSON line: the
grid, the settings, the seconds of the `hj.solve` call (its JIT compilation included: the
first call compiles) and the errors against the closed form (bench/di_exact.py).
"""

import argparse
import json
import os
import sys
import time

import hj_reachability as hj
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import di_exact  # noqa: E402


class DoubleIntegrator(hj.ControlAndDisturbanceAffineDynamics):
    """x' = v, v' = u with u in [-1, 1] minimizing the value, no disturbance."""

    def __init__(self):
        box = hj.sets.Box(jnp.array([-1.0]), jnp.array([1.0]))
        none = hj.sets.Box(jnp.array([0.0]), jnp.array([0.0]))
        super().__init__("min", "max", box, none)

    def open_loop_dynamics(self, state, time):
        return jnp.array([state[1], 0.0])

    def control_jacobian(self, state, time):
        return jnp.array([[0.0], [1.0]])

    def disturbance_jacobian(self, state, time):
        return jnp.array([[0.0], [0.0]])


def first_crossing(values, record_dt):
    """Per state, the first time the recorded values (times x states) reach <= 0."""
    crossed = values <= 0
    k = np.argmax(crossed, axis=0)
    ever = crossed.any(axis=0)
    out = np.full(values.shape[1:], np.inf)
    at_start = ever & (k == 0)
    out[at_start] = 0.0
    later = ever & (k > 0)
    kk = k[later]
    idx = np.nonzero(later)
    before = values[(kk - 1, *idx)].astype(np.float64)
    after = values[(kk, *idx)].astype(np.float64)
    out[later] = record_dt * ((kk - 1) + before / (before - after))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("out")
    ap.add_argument("--accuracy", default="very_high")
    ap.add_argument("--horizon", type=float, default=4.5)
    ap.add_argument("--record-dt", type=float, default=0.01)
    a = ap.parse_args()

    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([-2.0, -2.0]), np.array([2.0, 2.0])), (a.n, a.n))
    x, v = np.asarray(grid.states[..., 0]), np.asarray(grid.states[..., 1])
    initial = jnp.asarray(di_exact.t0(x, v) - di_exact.TAU)
    steps = int(round(a.horizon / a.record_dt))
    times = -a.record_dt * np.arange(steps + 1)
    settings = hj.SolverSettings.with_accuracy(
        a.accuracy, hamiltonian_postprocessor=hj.solver.backwards_reachable_tube)

    start = time.perf_counter()
    values = hj.solve(settings, DoubleIntegrator(), grid, times, initial, progress_bar=False)
    values = np.asarray(values.block_until_ready())
    solve_s = time.perf_counter() - start

    ttr = first_crossing(values, a.record_dt)
    np.save(a.out, ttr)
    print(json.dumps({
        "tool": "hj_reachability",
        "n": a.n,
        "accuracy": a.accuracy,
        "dtype": str(values.dtype),
        "horizon": a.horizon,
        "record_dt": a.record_dt,
        "solve_seconds": round(solve_s, 3),
        **di_exact.errors(ttr),
    }))


if __name__ == "__main__":
    main()
