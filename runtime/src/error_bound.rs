//! The honest stopping rule: a certified bound on how far values are from the solution of the
//! model, so that value iteration stops when its values are within the tolerance of the true
//! fixed point, not when the last sweep moved them little.
//!
//! Input: the context, the model's `Stats` (`graph.rs`), the active (feasible non-target) states,
//! the values and (for value iteration) the values before the last sweep. Output: a relative error
//! bound `e` such that `|V(s) - V*(s)| <= e * max(|V(s)|, 1)` at every active state, where `V*` is
//! the exact solution of the model's Bellman equation (targets and infeasible states are exact by
//! construction), or `None` where no bound could be proven.
//!
//! Two proofs, chosen by the model:
//!
//! - **Every step discounted** (largest discount `b < 1`): each sweep, Gauss-Seidel in any
//!   order or Jacobi, applies a `b`-contraction in the sup norm whose fixed point is `V*`, so
//!   `|V_k+1 - V*| <= b / (1 - b) * |V_k+1 - V_k|` (sup norms). The bound costs nothing: it is
//!   read off the last sweep.
//! - **Some step undiscounted** (no contraction): the candidates `L = V - e m` and
//!   `U = V + e m`, with `m(s) = (|V(s)| + 1) / 2` (at most `max(|V(s)|, 1)`), are checked by one Jacobi Bellman step `T`.
//!   When minimizing, `T L >= L` makes `L` a lower bound (`L <= T L <= T_pi* L`, and iterating
//!   the optimal proper policy's operator from `L` converges to `V*`), and `T U <= U` with a
//!   greedy policy of `U` that is proper makes `U` an upper bound (`V* <= V_pi <= U`). When
//!   maximizing, the roles swap (the greedy policy of `L` must be proper). The check passes
//!   once the residual is small against the step costs (a cost `g > 0` per step gives the
//!   margin `e g`), so value iteration goes on sweeping until it does; on a model whose
//!   undiscounted loops cost nothing the margin is zero and no bound is found. Where every
//!   step pays at least `c > 0` against the objective, the greedy policy of a finite
//!   pessimistic candidate that passed is proper by itself (`every_step_pays`), and its
//!   graph is not built.
//!
//! The Bellman step of the compiled kernel solves each choice's branches back to its own state
//! exactly (`docs/language.md`, "Sweep order"): with `stay` the probability of those branches
//! and `k` the rest of the choice's Q-value, it uses `k / (1 - beta stay)` for `k + beta stay
//! V(s)`. Both proofs hold for that step `T'`: it is a `b`-contraction with the fixed point
//! `V*`, `k / (1 - beta stay) >= v` exactly when `k + beta stay v >= v` (so `T' L >= L` iff
//! `T L >= L`, and likewise for `<=`), and the choice that `T'` picks at `U` satisfies `T_pi U
//! <= U` whenever `T' U <= U`.
//!
//! Invariants: nothing here changes the values or the policy it is given.

use crate::graph::Stats;
use crate::model::{NO_CHOICE, Objective};
use crate::policy::{build_structure, improper_states};
use crate::solve::{Ctx, SolveError};
use crate::sweep::{Clamp, Order, Sweeper};

/// The bound of a model whose every step is discounted (`discount_max < 1`), read off the last
/// sweep: `previous` holds the values before it.
pub(crate) fn contraction_bound(
    active: &[bool],
    values: &[f64],
    previous: &[f64],
    discount_max: f64,
) -> f64 {
    discount_max / (1.0 - discount_max) * relative_change(active, values, previous)
}

/// `max |a - b|` over the active states, divided by the smallest `max(|a(s)|, 1)` among them
/// (0 where they agree).
fn relative_change(active: &[bool], a: &[f64], b: &[f64]) -> f64 {
    let (mut change, mut smallest) = (0.0f64, f64::INFINITY);
    for s in (0..a.len()).filter(|&s| active[s]) {
        change = change.max((a[s] - b[s]).abs());
        smallest = smallest.min(a[s].abs().max(1.0));
    }
    if change == 0.0 {
        0.0
    } else {
        change / smallest
    }
}

/// Whether `e` is a proven relative bound of `values` on a model with undiscounted steps: the
/// shifted candidates pass one Bellman step each (see the module docs). `scratch` (one value
/// per state) holds each candidate in turn; its step is checked block by block and never
/// stored whole, and the greedy policy is stored only where its graph must be searched.
pub(crate) fn shift_certified(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    stats: &Stats,
    active: &[bool],
    values: &[f64],
    scratch: &mut [f64],
    e: f64,
) -> Result<bool, SolveError> {
    let minimize = ctx.objective == Objective::Minimize;
    let mut policy = Vec::new();
    for sign in [-1.0, 1.0] {
        for (c, (&v, &a)) in scratch.iter_mut().zip(values.iter().zip(active)) {
            *c = if a {
                v + sign * e * 0.5 * (v.abs() + 1.0)
            } else {
                v
            };
        }
        let candidate: &[f64] = scratch;
        // The greedy policy of the pessimistic candidate must reach a target: stored for the
        // graph search unless every step pays and the candidate is finite.
        let pessimistic = (sign > 0.0) == minimize;
        let finite = (0..ctx.n).all(|s| !active[s] || candidate[s].is_finite());
        let search = pessimistic && !(every_step_pays(ctx, stats) && finite);
        if search && policy.is_empty() {
            policy = vec![NO_CHOICE; ctx.n];
        }
        // The lower candidate must not rise above its step, the upper not fall below it.
        let passes = |first: usize, step: &[f64]| {
            step.iter().enumerate().all(|(i, &t)| {
                let s = first + i;
                let (low, high) = if sign < 0.0 {
                    (candidate[s], t)
                } else {
                    (t, candidate[s])
                };
                !active[s] || low <= high
            })
        };
        let chosen = search.then_some(policy.as_mut_slice());
        if !sweeper.step_each_block(candidate, chosen, passes)? {
            return Ok(false);
        }
        if search && !proper(ctx, stats, active, &policy)? {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Whether every allowed step pays against the objective (a cost of at least some `c > 0`
/// when minimizing, a reward of at most `-c` when maximizing). Then the greedy policy `pi` of
/// a finite pessimistic candidate `U` that passed its check is proper without a graph search:
/// `T_pi U <= U` gives `T_pi^k U <= U` for every `k`, so the expected cost of the first `k`
/// steps under `pi` is at most `U - min U` whatever `k`; with every step costing at least
/// `c`, the expected number of steps spent among the active states is finite, so `pi` leaves
/// them with probability 1, and never towards an infeasible state (whose infinite value
/// would have failed the check). Maximizing is the same with the signs turned.
pub(crate) fn every_step_pays(ctx: &Ctx<'_>, stats: &Stats) -> bool {
    match ctx.objective {
        Objective::Minimize => stats.cost_min > 0.0,
        Objective::Maximize => stats.cost_max < 0.0,
    }
}

/// The bound of `values` from scratch (no previous sweep at hand, as after policy iteration):
/// one Jacobi step `T` gives the change `d = |T V - V|`, and with every step discounted
/// `|V - V*| <= d / (1 - b)`; with an undiscounted step, the shifted candidates at the
/// tolerance are checked. `None` when neither proves a bound within `tolerance`.
pub(crate) fn of_values(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    stats: &Stats,
    active: &[bool],
    values: &[f64],
    tolerance: f64,
) -> Result<Option<f64>, SolveError> {
    if stats.discount_max < 1.0 {
        let mut next = values.to_vec();
        let mut read = vec![0.0; ctx.n];
        let mut policy = vec![NO_CHOICE; ctx.n];
        sweeper.sweep(
            &mut next,
            &mut policy,
            &mut read,
            false,
            Order::Forward,
            Clamp::None,
            0,
        )?;
        let bound = relative_change(active, values, &next) / (1.0 - stats.discount_max);
        return Ok((bound <= tolerance).then_some(bound));
    }
    let mut scratch = vec![0.0; ctx.n];
    let proven = shift_certified(ctx, sweeper, stats, active, values, &mut scratch, tolerance)?;
    Ok(proven.then_some(tolerance))
}

/// Whether `policy` reaches a target or a discounted step from every active state.
pub(crate) fn proper(
    ctx: &Ctx<'_>,
    stats: &Stats,
    active: &[bool],
    policy: &[u32],
) -> Result<bool, SolveError> {
    let chain = build_structure(ctx, policy, active)?;
    let improper = improper_states(&chain, active, &stats.is_target);
    Ok(!improper.iter().any(|&b| b))
}
