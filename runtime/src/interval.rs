//! Interval iteration: certified lower and upper bounds on the optimal values.
//!
//! Input: the model and options. Output: bounds `L <= V* <= U` at every state whose largest
//! relative gap `(U - L) / max(|U|, 1)` over the feasible non-target states is at most the
//! tolerance, the value `(L + U) / 2` and the greedy policy of the pessimistic bound (`U` when
//! minimizing, `L` when maximizing). Targets hold their terminal value in both bounds and
//! infeasible states the infeasible value.
//!
//! # Starting bounds
//!
//! Both bounds are swept with the same monotone Bellman operator `T` (Gauss-Seidel, fixed
//! blocks). If `T L >= L` then every sweep keeps `L` a lower bound: by induction the values a
//! state reads are `>= L` and `<= V*`, so its update is `>= (T L)(s) >= L(s)` and
//! `<= (T V*)(s) = V*(s)`; mirror for `U`. Each sweep also clamps `L` to never decrease and `U`
//! to never increase, against rounding. Starting bounds:
//!
//! - **Every step discounted** (largest discount `b < 1`, costs in `[g_min, g_max]`, terminal
//!   values in `[t_min, t_max]`): `L = l = min(0, t_min, g_min / (1 - b))` and
//!   `U = u = max(0, t_max, g_max / (1 - b))` at feasible non-targets. Proof of `T L >= L`:
//!   at such a state, a choice whose successors are all feasible exists, and a choice with an
//!   infeasible successor has value `+inf` (minimizing) or is never the maximum (maximizing);
//!   for a choice with feasible successors, discount `d <= b` and cost `g >= g_min`, the
//!   successors' mean `x >= l` (as `l <= t_min`), so `g + d x >= g_min + d l >= g_min + b l`
//!   (as `l <= 0`, `d <= b`) `>= l` (as `l <= g_min / (1 - b)`). Mirror for `T U <= U` with
//!   `u >= 0`, `u >= t_max`, `u >= g_max / (1 - b)`. Steps with different discounts are
//!   covered because only `d <= b` is used.
//! - **Some step undiscounted, minimizing**: every allowed undiscounted step whose successors
//!   are all feasible must cost `>= 0`, else [`SolveError::Unsupported`]. Then `L = a + m`
//!   with `a = min(0, t_min)` and `m = min(0, min g / (1 - d))` over the discounted steps
//!   (negative costs only there). `T L >= L`: an undiscounted step gives `g + x >= L`; a
//!   discounted one `g + d x >= g + d L >= L`, as `(1 - d) L <= (1 - d) m <= g`. And `L <= V*`:
//!   along any path the discounted costs `g_k` weighted by the discounts before them sum to
//!   at least `m * sum_k (1 - d_k) prod_{j<k} d_j >= m` (the sum telescopes to at most 1), the
//!   undiscounted ones to at least 0, and the terminal value to at least `a`. For `U`, `L` is swept to the coarse residual
//!   `max(tolerance, min(sqrt(tolerance), 1e-4))`, its greedy
//!   policy is made proper (attractor choices where it never reaches a target), and the
//!   policy's values `v` and expected step counts `N` are evaluated; `U = v + eta N` with `eta`
//!   large enough that `T_pi U <= U` is checked at every state (see `policy::certify`), which
//!   gives `V* <= V_pi <= U` and `T U <= U`.
//! - **Some step undiscounted, maximizing**: the mirror image (undiscounted rewards `<= 0`,
//!   `U = max(0, t_max) + max(0, max g / (1 - d))`, `L = v - eta N`).
//! - **Every undiscounted step free** (cost exactly 0: the probability of reaching a target),
//!   either objective: both sides constant, `L = min(0, t_min) + min(0, min g / (1 - d))` and
//!   `U = max(0, t_max) + max(0, max g / (1 - d))` over the discounted steps, with no policy
//!   to evaluate (whose expected step counts can be huge where choices tie: a walk along a
//!   wall). Both hold for the side `T` keeps, as above (an undiscounted step gives `x >= L`,
//!   a discounted one `g + d x >= L`, and the mirror for `U`), and each is on its side of
//!   the value of every proper policy, whose free steps add nothing, whose discounted costs
//!   weigh at most 1 in all, and whose terminal value is between `t_min` and `t_max`; so
//!   `L <= V* <= U`. The constant side of the objective is deflated on the free end
//!   components, as ever.
//!
//! The error bound reported is the gap: the midpoint is within half the gap of both bounds,
//! and the gap is relative to `max(|U|, 1)`.
//!
//! An undiscounted step that pays for the objective (a negative cost, a positive reward) has
//! no sound bound here, and gives [`SolveError::Unsupported`].

use rayon::prelude::*;

use crate::end_components::FreeComponents;
use crate::error_bound::every_step_pays;
use crate::graph::{Qualitative, Stats, prob1e, scan};
use crate::model::{NO_CHOICE, Objective};
use crate::policy::{certify, evaluate, make_proper, repair_improper};
use crate::solve::{Ctx, Method, Phase, Solution, SolveError, Sweep};
use crate::sweep::{Clamp, Sweeper};
use crate::vi::{active_states, check_stoppable, initial_values, iterate, warm_tolerance};

/// Interval iteration.
pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Solution, SolveError> {
    let (stats, graph) = scan(ctx, true)?;
    check_stoppable(&stats)?;
    let qual = prob1e(ctx, &graph, &stats.is_target);
    drop(graph);
    let active = active_states(&stats, &qual);
    let minimize = ctx.objective == Objective::Minimize;
    let sweeper = Sweeper::new(ctx, Some(&qual.feasible));
    let mut read = vec![0.0; ctx.n];
    let mut policy = vec![NO_CHOICE; ctx.n];
    let mut scratch = vec![NO_CHOICE; ctx.n];
    let mut sweeps = 0u64;
    // Where a policy can stay for ever at no cost, the constant side would never move there:
    // it is deflated after each of its sweeps (`crate::end_components`).
    let free = if stats.any_undiscounted() {
        FreeComponents::find(ctx, &active)?
    } else {
        FreeComponents::empty()
    };
    let (mut lower, mut upper);
    if stats.discount_max < 1.0 {
        let b = stats.discount_max;
        let l = 0.0f64
            .min(stats.terminal_min)
            .min(stats.cost_min / (1.0 - b));
        let u = 0.0f64
            .max(stats.terminal_max)
            .max(stats.cost_max / (1.0 - b));
        lower = initial_values(ctx, &stats, Some(&qual.feasible), l);
        upper = initial_values(ctx, &stats, Some(&qual.feasible), u);
    } else {
        let signs = check_signs(ctx, &qual, &active)?;
        (lower, upper) = if signs.undiscounted_free {
            // Both sides constant: no policy to evaluate (see the module docs).
            let (l, u) = if minimize {
                (signs.shift, signs.other_shift)
            } else {
                (signs.other_shift, signs.shift)
            };
            let feasible = Some(qual.feasible.as_slice());
            let l = l + 0.0f64.min(stats.terminal_min);
            let u = u + 0.0f64.max(stats.terminal_max);
            (
                initial_values(ctx, &stats, feasible, l),
                initial_values(ctx, &stats, feasible, u),
            )
        } else {
            let bounds = PolicyBounds {
                stats: &stats,
                qual: &qual,
                active: &active,
                free: &free,
            };
            bounds.find(
                ctx,
                &sweeper,
                signs.shift,
                &mut policy,
                &mut read,
                &mut sweeps,
            )?
        };
    }
    let in_place = ctx.opts.sweep == Sweep::GaussSeidel;
    let tolerance = ctx.opts.tolerance;
    let mut iterations = 0u64;
    let mut gap = bound_gap(ctx, &lower, &upper, &active)?;
    while gap > tolerance && iterations < ctx.opts.max_iterations && !ctx.stopped() {
        let order = sweeper.order(iterations);
        let (lower_policy, upper_policy) = if minimize {
            (&mut scratch, &mut policy)
        } else {
            (&mut policy, &mut scratch)
        };
        sweeper.sweep(
            &mut lower,
            lower_policy,
            &mut read,
            in_place,
            order,
            Clamp::NoDecrease,
            iterations + 1,
        )?;
        sweeper.sweep(
            &mut upper,
            upper_policy,
            &mut read,
            in_place,
            order,
            Clamp::NoIncrease,
            iterations + 1,
        )?;
        free.deflate(ctx, if minimize { &mut lower } else { &mut upper })?;
        iterations += 1;
        sweeps += 2;
        gap = bound_gap(ctx, &lower, &upper, &active)?;
        ctx.report(Phase::IntervalIteration, iterations, gap);
    }
    // The policy is greedy for the pessimistic bound; where a free loop ties with a choice
    // that leaves it, it takes the choice that leaves (as value iteration's does).
    if stats.any_undiscounted() && !every_step_pays(ctx, &stats) {
        let pessimistic = if minimize { &upper } else { &lower };
        let tie = 2.0 * tolerance;
        repair_improper(
            ctx,
            pessimistic,
            &mut policy,
            &active,
            &stats.is_target,
            tie,
        )?;
    }
    let values: Vec<f64> = lower
        .iter()
        .zip(&upper)
        .map(|(&l, &u)| if l == u { l } else { 0.5 * (l + u) })
        .collect();
    let converged = gap <= tolerance;
    let solution = Solution {
        method: Method::IntervalIteration,
        values,
        policy,
        lower: Some(lower),
        upper: Some(upper),
        iterations,
        sweeps,
        residual: gap,
        error_bound: converged.then_some(gap), // bounds the midpoint's error (module docs)
        converged,
        infeasible_states: qual.infeasible,
    };
    if converged {
        Ok(solution)
    } else {
        Err(SolveError::NotConverged {
            what: "interval iteration".into(),
            iterations,
            residual: gap,
            tolerance,
            partial: Box::new(solution),
        })
    }
}

/// What the bounds of a model with an undiscounted step that is not free are built from.
struct PolicyBounds<'a> {
    stats: &'a Stats,
    qual: &'a Qualitative,
    active: &'a [bool],
    free: &'a FreeComponents,
}

impl PolicyBounds<'_> {
    /// The starting bounds `(L, U)` where some undiscounted step is not free (module docs):
    /// the constant side (shifted by `shift`) swept to a coarse residual, and the other side
    /// from its greedy policy's values and expected step counts. `policy` gets that policy;
    /// `sweeps` counts the sweeps.
    fn find(
        &self,
        ctx: &Ctx<'_>,
        sweeper: &Sweeper<'_>,
        shift: f64,
        policy: &mut [u32],
        read: &mut [f64],
        sweeps: &mut u64,
    ) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
        let PolicyBounds {
            stats,
            qual,
            active,
            free,
        } = *self;
        let minimize = ctx.objective == Objective::Minimize;
        // The constant side, swept to a coarse residual to get a good first policy.
        let (constant, clamp) = if minimize {
            (0.0f64.min(stats.terminal_min) + shift, Clamp::NoDecrease)
        } else {
            (0.0f64.max(stats.terminal_max) + shift, Clamp::NoIncrease)
        };
        let mut side = initial_values(ctx, stats, Some(&qual.feasible), constant);
        let warm_to = first_policy_residual(ctx.opts.tolerance);
        *sweeps += if free.is_empty() {
            let phase = Phase::WarmStart;
            iterate(ctx, sweeper, &mut side, policy, read, clamp, phase, warm_to)?.0
        } else {
            let warm = warm_deflated(ctx, sweeper, free, &mut side, policy, read)?;
            // The free loops tie with the exits their deflated values came from: the policy
            // takes a tied exit where it would loop, before the attractor fills the rest.
            let tie = 2.0 * warm_to;
            repair_improper(ctx, &side, policy, active, &stats.is_target, tie)?;
            warm
        };
        let chain = make_proper(ctx, policy, qual, active, &stats.is_target)?;
        let mut v = side.clone();
        let mut steps = vec![0.0; ctx.n];
        let ev = evaluate(
            ctx,
            &chain,
            active,
            &mut v,
            Some(&mut steps),
            ctx.opts.tolerance / 10.0,
        )?;
        *sweeps += ev.sweeps;
        if !ev.converged {
            let partial = Solution {
                method: Method::IntervalIteration,
                values: v.clone(),
                policy: policy.to_vec(),
                lower: None,
                upper: None,
                iterations: 0,
                sweeps: *sweeps,
                residual: ev.residual,
                error_bound: None,
                converged: false,
                infeasible_states: qual.infeasible,
            };
            return Err(SolveError::NotConverged {
                what: "the policy evaluation that gives interval iteration its first bound".into(),
                iterations: ev.sweeps,
                residual: ev.residual,
                tolerance: ctx.opts.tolerance / 10.0,
                partial: Box::new(partial),
            });
        }
        let other = certify(ctx, &chain, active, &v, &steps, minimize)?;
        Ok(if minimize {
            (side, other)
        } else {
            (other, side)
        })
    }
}

/// The residual to which the constant side is swept for the first policy: value iteration's
/// [`warm_tolerance`], at most 1e-4. At a loose tolerance (1e-3) the sweeps stopped while
/// the values were still ties, and the first policy took so many steps that its expected
/// steps could not be evaluated (a newcomer's 30 x 30 slip grid with costs of 1e-5:
/// `tests/loose_tolerance.rs`).
fn first_policy_residual(tolerance: f64) -> f64 {
    warm_tolerance(tolerance).min(1e-4)
}

/// The largest relative gap `(U - L) / max(|U|, 1)` over the active states; an error when the
/// bounds cross (which would mean a bound is unsound).
fn bound_gap(
    ctx: &Ctx<'_>,
    lower: &[f64],
    upper: &[f64],
    active: &[bool],
) -> Result<f64, SolveError> {
    let crossed = (0..ctx.n)
        .into_par_iter()
        .find_first(|&s| active[s] && lower[s] - upper[s] > 1e-9 * upper[s].abs().max(1.0));
    if let Some(s) = crossed {
        return Err(SolveError::Unsupported(format!(
            "internal error: the interval bounds crossed at {} (lower {} > upper {})",
            ctx.state(s),
            crate::num::scientific(lower[s]),
            crate::num::scientific(upper[s])
        )));
    }
    Ok((0..ctx.n)
        .into_par_iter()
        .filter(|&s| active[s])
        .map(|s| ((upper[s] - lower[s]) / upper[s].abs().max(1.0)).max(0.0))
        .reduce(|| 0.0, f64::max))
}

/// The warm start of the constant side (`side`, starting at its constant) where there are free
/// end components: sweeps, each followed by the deflation, until neither moves a value by more
/// than the coarse residual [`warm_tolerance`] (or the iteration limit). Returns the sweeps.
fn warm_deflated(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    free: &FreeComponents,
    side: &mut [f64],
    policy: &mut [u32],
    read: &mut [f64],
) -> Result<u64, SolveError> {
    let clamp = match ctx.objective {
        Objective::Minimize => Clamp::NoDecrease,
        Objective::Maximize => Clamp::NoIncrease,
    };
    let in_place = ctx.opts.sweep == Sweep::GaussSeidel;
    let warm_to = first_policy_residual(ctx.opts.tolerance);
    let mut sweeps = 0u64;
    while sweeps < ctx.opts.max_iterations && !ctx.stopped() {
        let order = sweeper.order(sweeps);
        let change = sweeper.sweep(side, policy, read, in_place, order, clamp, sweeps + 1)?;
        let moved = free.deflate(ctx, side)?;
        sweeps += 1;
        ctx.report(Phase::WarmStart, sweeps, change.max(moved));
        if change.max(moved) <= warm_to {
            break;
        }
    }
    Ok(sweeps)
}

/// What [`check_signs`] found about the steps of active states whose successors are all
/// feasible.
struct Signs {
    /// The constant-side bound's shift for the discounted steps: `min(0, min g / (1 - d))`
    /// over them when minimizing, `max(0, max g / (1 - d))` when maximizing.
    shift: f64,
    /// The other side's shift, the mirror: `max(0, max g / (1 - d))` when minimizing,
    /// `min(0, min g / (1 - d))` when maximizing.
    other_shift: f64,
    /// Whether every undiscounted step costs (or rewards) exactly 0.
    undiscounted_free: bool,
}

/// Checks the signs that the constant-side bound needs when some step is undiscounted and
/// returns the shifts of both sides for the discounted steps: every allowed undiscounted step
/// of an active state whose successors are all feasible must cost `>= 0` when minimizing
/// (reward `<= 0` when maximizing), else [`SolveError::Unsupported`]; a discounted step may
/// pay for the objective (see the module docs).
fn check_signs(ctx: &Ctx<'_>, qual: &Qualitative, active: &[bool]) -> Result<Signs, SolveError> {
    let minimize = ctx.objective == Objective::Minimize;
    // Per state: the first undiscounted step of the wrong sign, the smallest and largest
    // `g / (1 - d)` of its discounted steps, whether its undiscounted steps are free.
    type Found = (Option<(u32, f64)>, f64, f64, bool);
    let found: Vec<Result<Found, SolveError>> = (0..ctx.n)
        .into_par_iter()
        .map_init(Vec::new, |buf, s| {
            let (mut low, mut high, mut free) = (0.0f64, 0.0f64, true);
            if !active[s] {
                return Ok((None, low, high, free));
            }
            for c in 0..ctx.k as u32 {
                let Some(step) = ctx.successors_within(s, c, buf, |t| qual.feasible[t])? else {
                    continue;
                };
                if !buf.iter().all(|&(t, p)| p == 0.0 || qual.feasible[t]) {
                    continue;
                }
                if step.discount >= 1.0 {
                    let wrong = if minimize {
                        step.cost < 0.0
                    } else {
                        step.cost > 0.0
                    };
                    if wrong {
                        return Ok((Some((c, step.cost)), low, high, free));
                    }
                    free &= step.cost == 0.0;
                    continue;
                }
                let term = step.cost / (1.0 - step.discount);
                (low, high) = (low.min(term), high.max(term));
            }
            Ok((None, low, high, free))
        })
        .collect();
    let (mut low, mut high, mut undiscounted_free) = (0.0f64, 0.0f64, true);
    for (s, f) in found.into_iter().enumerate() {
        let (wrong, l, h, free) = f?;
        if let Some((c, cost)) = wrong {
            let (what, sign) = if minimize {
                ("cost", "nonnegative costs")
            } else {
                ("reward", "nonpositive rewards")
            };
            return Err(SolveError::Unsupported(format!(
                "interval iteration needs {sign} on undiscounted steps, but the undiscounted \
                 choice `{}` at {} has {what} {cost}; use value or policy iteration, or add a \
                 discount",
                ctx.choice(c),
                ctx.state(s)
            )));
        }
        (low, high) = (low.min(l), high.max(h));
        undiscounted_free &= free;
    }
    let (shift, other_shift) = if minimize { (low, high) } else { (high, low) };
    Ok(Signs {
        shift,
        other_shift,
        undiscounted_free,
    })
}
