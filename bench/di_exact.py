"""The closed form of the minimum-time double integrator and the states it is compared on.

x' = v, v' = u, |u| <= 1. Without constraints the least time from (x, v) to the origin is

    T0(x, v) = v + 2 sqrt(x + v^2/2)     where s = x + v|v|/2 > 0 (above the switching curve:
                                          brake first, u = -1, then u = +1),
    T0(x, v) = -v + 2 sqrt(v^2/2 - x)    elsewhere (u = +1 first, then u = -1),

derived from the two bang-bang arcs: with u = -1 first, the arc meets the curve
x = v^2/2 (v < 0, the u = +1 arc into the origin) at speed -sqrt(x + v^2/2); the first arc
takes v + sqrt(x + v^2/2), the second sqrt(x + v^2/2). The mirror image gives the other
half. The target of every tool here is T0's sublevel set {T0 <= TAU} (TAU = 1, the model
`tests/reference/double_integrator.hyb`): T0 falls at rate at most 1 along any trajectory
and exactly 1 along the optimal one, so the minimum time to that target is exactly
T0 - TAU, with no correction near the origin (a ball or box target would change it there).

On the box [-2, 2]^2 hybridc and the numpy solver treat the box as a state constraint; the
closed form is the constrained answer wherever the optimal path stays in the box, which holds
wherever the braking distance fits ahead (v >= 0: x + v^2/2 <= 2; v <= 0: x - v^2/2 >= -2).
As in `tests/reference/exact.rs`, a state is compared when its slack to that edge exceeds
0.25 and it lies outside the target (T0 - TAU > 0). `hj_reachability` has no state
constraint (its boundary extrapolates the values), which does not matter on that set.
`tests/reference/check.py` checks T0 by root finding over the switching time.
"""

import numpy as np

TAU = 1.0
MARGIN = 0.25


def t0(x, v):
    """The unconstrained minimum time to the origin (arrays of equal shape)."""
    s = x + v * np.abs(v) / 2
    above = v + 2 * np.sqrt(np.maximum(0.0, x + v * v / 2))
    below = -v + 2 * np.sqrt(np.maximum(0.0, v * v / 2 - x))
    return np.where(s > 0, above, below)


def time_to_target(x, v):
    """The minimum time to {T0 <= TAU}: T0 - TAU (zero inside the target)."""
    return np.maximum(t0(x, v) - TAU, 0.0)


def compared(x, v):
    """The mask of states compared: the optimal path keeps well inside the box, and the
    state is outside the target."""
    slack = np.minimum(2 - x - np.maximum(v, 0) ** 2 / 2, x + 2 - np.minimum(v, 0) ** 2 / 2)
    return (slack > MARGIN) & (t0(x, v) - TAU > 0)


def grid(n, lo=-2.0, hi=2.0):
    """The n x n grid of hybridc and hj_reachability (ends included), indexed [i_x, i_v]."""
    axis = np.linspace(lo, hi, n)
    return np.meshgrid(axis, axis, indexing="ij")


def errors(values):
    """Largest and mean |values - exact| over the compared states, and how many compared
    states are not finite (an n x n array indexed [i_x, i_v])."""
    x, v = grid(values.shape[0])
    mask = compared(x, v)
    finite = mask & np.isfinite(values)
    err = np.abs(values[finite] - time_to_target(x, v)[finite])
    return {
        "compared": int(mask.sum()),
        "not_finite": int((mask & ~np.isfinite(values)).sum()),
        "max_error": float(err.max()),
        "mean_error": float(err.mean()),
    }
