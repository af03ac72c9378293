//! Value iteration (Gauss-Seidel or Jacobi sweeps), and the helpers the other methods share.
//!
//! Input: the model and options. Output: the values and greedy policy after the residual
//! reached the tolerance, or an error (see the [`crate::solve`] docs for the semantics, the
//! pre-pass and the divergence checks).
//!
//! Invariants: values start at the terminal value at targets, at the infeasible value at
//! infeasible states, and elsewhere at 0 (discounted models) or at a pessimistic guess
//! (models with undiscounted steps: `step_count_start` where it applies, else
//! `pessimistic_start`); infeasible states never change.

use crate::error_bound;
use crate::graph::{Qualitative, Stats, Steps, every_state_reaches, prob1e, scan};
use crate::model::{NO_CHOICE, Objective};
use crate::policy::{build_structure, improper_states, repair_improper};
use crate::solve::{Ctx, Method, Phase, Solution, SolveError, Sweep};
use crate::sweep::{Clamp, Sweeper};

/// The residual to which value iteration runs to give policy and interval iteration their
/// first policy: `max(tolerance, min(sqrt(tolerance), 1e-4))`. A greedy policy of such
/// values is usually proper and close to optimal, so its evaluation converges quickly.
pub(crate) fn warm_tolerance(tolerance: f64) -> f64 {
    tolerance.max(tolerance.sqrt().min(1e-4))
}

/// Fails when there is nothing to stop the values from diverging.
pub(crate) fn check_stoppable(stats: &Stats) -> Result<(), SolveError> {
    if stats.targets == 0 && stats.cost_min == f64::INFINITY {
        return Err(SolveError::NothingMoves);
    }
    if stats.targets == 0 && !stats.any_discounted {
        return Err(SolveError::NoDiscountNoTarget);
    }
    Ok(())
}

/// The starting values: terminal values at targets, the infeasible value at infeasible
/// states, `inside` elsewhere.
pub(crate) fn initial_values(
    ctx: &Ctx<'_>,
    stats: &Stats,
    feasible: Option<&[bool]>,
    inside: f64,
) -> Vec<f64> {
    (0..ctx.n)
        .map(|s| {
            if stats.is_target[s] {
                stats.terminal(s)
            } else if feasible.is_some_and(|f| !f[s]) {
                ctx.objective.infeasible()
            } else {
                inside
            }
        })
        .collect()
}

/// The feasible non-target states.
pub(crate) fn active_states(stats: &Stats, qual: &Qualitative) -> Vec<bool> {
    qual.feasible
        .iter()
        .zip(&stats.is_target)
        .map(|(&f, &t)| f && !t)
        .collect()
}

/// The starting value of the feasible non-target states of a model with undiscounted steps:
/// a pessimistic guess (above the values when minimizing, below when maximizing), the number
/// of feasible states times the largest step cost, beyond the terminal values.
///
/// Started from zero, an undiscounted model converges slowly: an underestimate makes a step
/// that goes nowhere (a blocked move) look almost free, so values creep up by about one step
/// cost per sweep. From a pessimistic start such steps look expensive at once and the values
/// fall to the solution in far fewer sweeps (the slip grid of 10^6 states: about 2,400
/// sweeps from zero, a few hundred from here). Value iteration of a stochastic shortest-path
/// problem converges from any start, so the guess needs no proof; it only has to be finite
/// and far from [`crate::solve::VALUE_LIMIT`].
pub(crate) fn pessimistic_start(ctx: &Ctx<'_>, stats: &Stats, qual: &Qualitative) -> f64 {
    let cost = [stats.cost_min, stats.cost_max, 1.0]
        .into_iter()
        .filter(|c| c.is_finite())
        .map(f64::abs)
        .fold(1.0, f64::max);
    let feasible = (qual.feasible.len() - qual.infeasible).max(1) as f64;
    let spread = (cost * feasible).min(1e12);
    match ctx.objective {
        Objective::Minimize => stats.terminal_max.clamp(0.0, 1e12) + spread,
        Objective::Maximize => stats.terminal_min.clamp(-1e12, 0.0) - spread,
    }
}

/// The factors `k` that [`step_count_start`] tries in turn.
const START_SCALES: [f64; 8] = [1.5, 3.0, 6.0, 12.0, 24.0, 48.0, 96.0, 192.0];

/// A pessimistic start shaped like the distance to the targets, where every step is
/// undiscounted and pays against the objective (a cost of at least `c > 0` when minimizing):
/// `U(s) = t + k g steps(s)` at the non-target states, with `t` the worst terminal value,
/// `g` the worst step cost and `k` the first of [`START_SCALES`] for which one Jacobi
/// Bellman step `T` gives `T U <= U` at every non-target state (`>=` when maximizing).
/// Such a `U` is above the solution (`error_bound::every_step_pays`: the greedy policy of a
/// finite `U` with `T U <= U` is proper, so `V* <= V_pi <= U`), so value iteration falls
/// from it monotonely; `policy` gets that greedy policy. Far tighter than
/// [`pessimistic_start`]'s constant (the slip grid N = 300: at the start state `U` is 1.2
/// times the solution, the constant 122 times), whose plateau takes value iteration most of
/// its sweeps to fall from. `Ok(false)`, with `values` as they were and `policy` all
/// [`NO_CHOICE`], where the model does not qualify or no factor passes. `scratch` (one
/// value per state) holds the candidates.
fn step_count_start(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    stats: &Stats,
    steps: &Steps,
    values: &mut [f64],
    policy: &mut [u32],
    scratch: &mut [f64],
) -> Result<bool, SolveError> {
    let minimize = ctx.objective == Objective::Minimize;
    let (terminal, cost) = if minimize {
        (stats.terminal_max, stats.cost_max)
    } else {
        (stats.terminal_min, stats.cost_min)
    };
    let qualifies = !stats.any_discounted && error_bound::every_step_pays(ctx, stats);
    if !(qualifies && terminal.is_finite() && cost.is_finite()) {
        return Ok(false);
    }
    for k in START_SCALES {
        for (s, (u, &v)) in scratch.iter_mut().zip(values.iter()).enumerate() {
            *u = if stats.is_target[s] {
                v
            } else {
                terminal + k * cost * f64::from(steps.0[s])
            };
        }
        let candidate: &[f64] = scratch;
        let passes = |first: usize, step: &[f64]| {
            step.iter().enumerate().all(|(i, &t)| {
                let s = first + i;
                let u = candidate[s];
                stats.is_target[s] || if minimize { t <= u } else { t >= u }
            })
        };
        if within_limit(candidate) && sweeper.step_each_block(candidate, Some(policy), passes)? {
            values.copy_from_slice(candidate);
            return Ok(true);
        }
    }
    policy.fill(NO_CHOICE);
    Ok(false)
}

/// Whether every value is finite and within [`crate::solve::VALUE_LIMIT`].
fn within_limit(values: &[f64]) -> bool {
    values
        .iter()
        .all(|v| v.is_finite() && v.abs() <= crate::solve::VALUE_LIMIT)
}

/// The sweeps after which Gauss-Seidel sweeps aim their order at the greedy policy's flow
/// ([`crate::order`]): early, and again as the policy settles.
const AIM_AT: [u64; 2] = [32, 256];

/// Runs at most [`crate::SolveOptions::max_iterations`] sweeps, stopping once the residual is
/// at most `tolerance`. Returns the sweeps run and the last residual (infinite when none ran).
#[allow(clippy::too_many_arguments)]
pub(crate) fn iterate(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    values: &mut [f64],
    policy: &mut [u32],
    read: &mut [f64],
    clamp: Clamp,
    phase: Phase,
    tolerance: f64,
) -> Result<(u64, f64), SolveError> {
    iterate_from(
        ctx, sweeper, values, policy, read, clamp, phase, tolerance, 0,
    )
}

/// [`iterate`] going on after `from` sweeps already run (they count towards the limit, the
/// sweep orders and the progress reports); returns the sweeps run in all.
#[allow(clippy::too_many_arguments)]
pub(crate) fn iterate_from(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    values: &mut [f64],
    policy: &mut [u32],
    read: &mut [f64],
    clamp: Clamp,
    phase: Phase,
    tolerance: f64,
    from: u64,
) -> Result<(u64, f64), SolveError> {
    let limit = ctx.opts.max_iterations;
    let in_place = ctx.opts.sweep == Sweep::GaussSeidel;
    let mut residual = f64::INFINITY;
    let mut sweeps = from;
    while sweeps < limit && !ctx.stopped() {
        residual = sweeper.sweep(
            values,
            policy,
            read,
            in_place,
            sweeper.order(sweeps),
            clamp,
            sweeps + 1,
        )?;
        sweeps += 1;
        if in_place && AIM_AT.contains(&sweeps) {
            sweeper.aim(policy, values)?;
        }
        ctx.report(phase, sweeps, residual);
        if residual <= tolerance {
            break;
        }
    }
    Ok((sweeps, residual))
}

/// Value iteration.
pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Solution, SolveError> {
    let (mut stats, _) = scan(ctx, false)?;
    check_stoppable(&stats)?;
    // Value iteration needs no attractor policy (policy iteration does): its memory is freed.
    // Where a few sweeps show that every state reaches a target, no graph is built at all.
    let mut steps = None;
    let qual = if !(stats.any_undiscounted() || ctx.constraint.is_some()) {
        None
    } else if let Some(found) = every_state_reaches(ctx, &stats.is_target) {
        steps = Some(found);
        Some(Qualitative::all_feasible(ctx.n))
    } else {
        let (s, graph) = scan(ctx, true)?;
        stats = s;
        Some(Qualitative {
            attractor: Vec::new(),
            ..prob1e(ctx, &graph, &stats.is_target)
        })
    };
    let feasible = qual.as_ref().map(|q| q.feasible.as_slice());
    let start = match &qual {
        Some(q) if stats.any_undiscounted() => pessimistic_start(ctx, &stats, q),
        _ => 0.0,
    };
    let mut values = initial_values(ctx, &stats, feasible, start);
    let mut policy = vec![NO_CHOICE; ctx.n];
    let mut read = vec![0.0; ctx.n];
    let sweeper = Sweeper::new(ctx, feasible);
    if let Some(steps) = steps
        && step_count_start(
            ctx,
            &sweeper,
            &stats,
            &steps,
            &mut values,
            &mut policy,
            &mut read,
        )?
    {
        sweeper.aim(&policy, &values)?;
    }
    let active = match &qual {
        Some(q) => active_states(&stats, q),
        None => stats.is_target.iter().map(|&t| !t).collect(),
    };
    let (sweeps, residual, error_bound) = sweep_until_proven(
        ctx,
        &sweeper,
        &stats,
        &active,
        &mut values,
        &mut policy,
        &mut read,
        0,
    )?;
    // Where a step costs nothing, a free loop can tie with a choice that leaves it, and the
    // greedy policy may then never reach a target: such states take a tied choice that does
    // (before the divergence check, which would take the tie for a loop that improves).
    if qual.is_some() && sweeps > 0 && !error_bound::every_step_pays(ctx, &stats) {
        let tie = 2.0 * ctx.opts.tolerance;
        repair_improper(ctx, &values, &mut policy, &active, &stats.is_target, tie)?;
    }
    // A proven bound rules divergence out (the values are within it of a finite solution);
    // the check, which builds the policy's graph, is for values that are not proven.
    if let Some(q) = &qual
        && sweeps > 0
        && error_bound.is_none()
    {
        let held = check_final_policy(ctx, &stats, q, &values, &read, &policy, sweeps)?;
        // Where a free loop held values that a start below the solution left too low, the
        // repaired policy still loops there: value iteration has no answer, policy
        // iteration (which keeps its policies proper) gives it (docs/language.md).
        let free_step = !error_bound::every_step_pays(ctx, &stats);
        if held && free_step && residual <= ctx.opts.tolerance {
            return crate::pi::run(ctx);
        }
    }
    // A state whose every choice is infeasible takes no choice (the kernel reports its
    // lowest allowed choice when no pre-pass ran).
    let infeasible = ctx.objective.infeasible();
    for (p, v) in policy.iter_mut().zip(&values) {
        if *v == infeasible {
            *p = NO_CHOICE;
        }
    }
    // At the iteration limit (or a stop) without a proof, a small residual is no answer: a
    // discount of 0.9999999 shrinks the error by only that factor a sweep, so the values can
    // be far off while the sweeps barely move them. Nor is it where every step is
    // discounted and the contraction bound of the last sweep, `b / (1 - b)` times its
    // residual, is still far (1000 times) above the tolerance at the smallest residual:
    // floating point cannot get there (a discount of 1 - 1e-13 a step). Nearer, only
    // rounding keeps the bound from the tolerance (1e-12 asked of a discount of 0.999), and
    // the values stand as they are, not proven.
    let b = stats.discount_max;
    let far = b < 1.0 && b / (1.0 - b) * residual > 1e3 * ctx.opts.tolerance;
    let cut_short =
        error_bound.is_none() && (sweeps >= ctx.opts.max_iterations || ctx.stopped() || far);
    let converged = residual <= ctx.opts.tolerance && !cut_short;
    let solution = Solution {
        method: Method::ValueIteration,
        values,
        policy,
        lower: None,
        upper: None,
        iterations: sweeps,
        sweeps,
        residual: if sweeps == 0 { 0.0 } else { residual },
        error_bound: if sweeps == 0 { Some(0.0) } else { error_bound },
        converged: converged || ctx.n == 0,
        infeasible_states: qual.as_ref().map_or(0, |q| q.infeasible),
    };
    if solution.converged {
        Ok(solution)
    } else {
        Err(SolveError::NotConverged {
            what: "value iteration".into(),
            iterations: sweeps,
            residual,
            tolerance: ctx.opts.tolerance,
            partial: Box::new(solution),
        })
    }
}

/// Sweeps `values` (after `from` sweeps) to the tolerance, then on to smaller residuals until
/// their error is proven within the tolerance (the honest stopping rule, `crate::error_bound`),
/// down to [`smallest_stop`]. Returns the sweeps in all, the last residual (infinite when none
/// ran) and the proven bound. On return `read` holds the values before the last sweep (the
/// values themselves where the iteration limit left no sweep to refill it after a proof),
/// for the divergence check.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sweep_until_proven(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    stats: &Stats,
    active: &[bool],
    values: &mut [f64],
    policy: &mut [u32],
    read: &mut [f64],
    from: u64,
) -> Result<(u64, f64, Option<f64>), SolveError> {
    let (mut sweeps, mut residual) = (from, f64::INFINITY);
    let mut error_bound = None;
    let mut stop_at = ctx.opts.tolerance;
    loop {
        let before = sweeps;
        let (now, last) = vi_sweeps(ctx, sweeper, values, policy, read, stop_at, sweeps)?;
        if now == before {
            break;
        }
        (sweeps, residual) = (now, last);
        if residual > stop_at {
            break;
        }
        let (bound, next) = certify(ctx, sweeper, stats, active, values, read, stop_at)?;
        if bound.is_some() {
            error_bound = bound;
            break;
        }
        match next {
            Some(next) => stop_at = next,
            None if stats.discount_max < 1.0 => break,
            None => {
                // The shift proof used `read` for its candidates; one more sweep (within the
                // limit) puts the values before it back there, for the divergence check. At the
                // limit, `read` takes the values themselves: the check sees no movement.
                let (now, last) =
                    vi_sweeps(ctx, sweeper, values, policy, read, f64::INFINITY, sweeps)?;
                if now > sweeps {
                    (sweeps, residual) = (now, last);
                } else {
                    read.copy_from_slice(values);
                }
                break;
            }
        }
    }
    Ok((sweeps, residual, error_bound))
}

/// Value iteration's plain sweeps (no clamp) from `from` to the residual `stop_at`: see
/// [`iterate_from`].
fn vi_sweeps(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    values: &mut [f64],
    policy: &mut [u32],
    read: &mut [f64],
    stop_at: f64,
    from: u64,
) -> Result<(u64, f64), SolveError> {
    let phase = Phase::ValueIteration;
    iterate_from(
        ctx,
        sweeper,
        values,
        policy,
        read,
        Clamp::None,
        phase,
        stop_at,
        from,
    )
}

/// The smallest residual the sweeps are driven to in search of an error bound, for a
/// `tolerance`: a millionth of it, and never below 1e-14, where the sweeps' own rounding
/// dominates. Below it the values are reported without a bound. Shared by value iteration and
/// fast marching's finishing sweeps.
pub(crate) fn smallest_stop(tolerance: f64) -> f64 {
    (tolerance * 1e-6).max(1e-14)
}

/// Tries to bound the error of `values` (swept to the residual `stop_at`; `previous` holds
/// them before the last sweep) by the tolerance: returns the proven relative bound when it is
/// within the tolerance, and otherwise the residual to sweep to before trying again (`None`
/// when there is no smaller one worth trying). See [`crate::error_bound`]. On a model with
/// undiscounted steps the proof's candidates overwrite `previous` (the sweep's snapshot,
/// which the next sweep fills again), so that the proof needs no vector of its own.
fn certify(
    ctx: &Ctx<'_>,
    sweeper: &Sweeper<'_>,
    stats: &Stats,
    active: &[bool],
    values: &[f64],
    previous: &mut [f64],
    stop_at: f64,
) -> Result<(Option<f64>, Option<f64>), SolveError> {
    let tolerance = ctx.opts.tolerance;
    let floor = smallest_stop(tolerance);
    let next = (stop_at > floor).then(|| (stop_at / 10.0).max(floor));
    if stats.discount_max < 1.0 {
        let bound = error_bound::contraction_bound(active, values, previous, stats.discount_max);
        if bound <= tolerance {
            return Ok((Some(bound), None));
        }
        // The bound shrinks in proportion to the last change: aim for half the tolerance.
        let aim = stop_at * (0.5 * tolerance / bound);
        let next = next.map(|n| n.min(aim).max(floor));
        return Ok((None, next));
    }
    if error_bound::shift_certified(ctx, sweeper, stats, active, values, previous, tolerance)? {
        return Ok((Some(tolerance), None));
    }
    Ok((None, next))
}

/// Divergence check of the final greedy policy: a state that never reaches a target under it,
/// and whose value moved in the improving direction in the last sweep, sits on a loop whose
/// repetition improves the value without bound. Returns whether some active state never
/// reaches a target under the policy (with no such movement): its value is held by a loop
/// that costs nothing, not the solution.
fn check_final_policy(
    ctx: &Ctx<'_>,
    stats: &Stats,
    qual: &Qualitative,
    values: &[f64],
    before: &[f64],
    policy: &[u32],
    sweeps: u64,
) -> Result<bool, SolveError> {
    let active = active_states(stats, qual);
    let chain = build_structure(ctx, policy, &active)?;
    let improper = improper_states(&chain, &active, &stats.is_target);
    let obj = ctx.objective;
    let culprit = (0..ctx.n).find(|&s| improper[s] && obj.better(values[s], before[s]));
    if let Some(s) = culprit {
        let (loop_kind, direction) = match obj {
            Objective::Minimize => ("a loop with negative cost", "decreases"),
            Objective::Maximize => ("a loop with positive reward", "increases"),
        };
        let choice = if policy[s] == NO_CHOICE {
            String::new()
        } else {
            format!(" (best choice `{}`)", ctx.choice(policy[s]))
        };
        return Err(SolveError::Diverged {
            state: s,
            message: format!(
                "under the best choices, {}{choice} never reaches a target and its value still \
                 {direction} every sweep (it is {} after {sweeps} sweeps): {loop_kind} can be \
                 repeated forever, and the model has no discount",
                ctx.state(s),
                crate::num::scientific(values[s])
            ),
        });
    }
    Ok((0..ctx.n).any(|s| improper[s]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explicit::ExplicitModel;
    use crate::solve::SolveOptions;

    /// A walk on `0..n` to the target `n - 1` that moves right with probability `p` and
    /// stays otherwise, each step costing `cost`: `V*(s) = cost (n - 1 - s) / p`.
    fn creep(n: usize, p: f64, cost: f64) -> ExplicitModel {
        let mut m = ExplicitModel::new(n, 1, Objective::Minimize);
        m.set_target(n - 1, 0.0);
        for s in 0..n - 1 {
            m.add_choice(s, 0, cost, 1.0, &[(s + 1, p), (s, 1.0 - p)]);
        }
        m
    }

    /// Whether [`step_count_start`] applied to `m`, and the values it left.
    fn start_of(m: &ExplicitModel) -> (bool, Vec<f64>) {
        let opts = SolveOptions::default();
        let ctx = Ctx::of_model(m, &opts);
        let (stats, _) = scan(&ctx, false).expect("a valid model");
        let steps = every_state_reaches(&ctx, &stats.is_target).expect("every state reaches");
        let mut values = initial_values(&ctx, &stats, None, -1.0);
        let (mut policy, mut scratch) = (vec![NO_CHOICE; ctx.n], vec![0.0; ctx.n]);
        let sweeper = Sweeper::new(&ctx, None);
        let applied = step_count_start(
            &ctx,
            &sweeper,
            &stats,
            &steps,
            &mut values,
            &mut policy,
            &mut scratch,
        )
        .expect("a valid model");
        (applied, values)
    }

    #[test]
    fn the_distance_start_takes_the_first_scale_whose_guess_is_above_the_solution() {
        // V* = 2 d (d the distance): one Bellman step of k d, with the stay solved, is
        // 1 / p + k (d - 1) = 2 + k d - k, at most k d from k = 2 on, so 1.5 fails, 3 passes.
        let (applied, values) = start_of(&creep(20, 0.5, 1.0));
        assert!(applied);
        for (s, &v) in values.iter().enumerate() {
            let d = (19 - s) as f64;
            assert_eq!(v, 3.0 * d, "state {s}");
            assert!(v >= 2.0 * d);
        }
    }

    #[test]
    fn the_distance_start_gives_way_where_no_scale_passes_or_a_step_is_free() {
        // V* = 1000 d: above every scale, so the values stay as they were.
        let unchanged = |values: &[f64]| values[..19].iter().all(|&v| v == -1.0);
        let (applied, values) = start_of(&creep(20, 0.001, 1.0));
        assert!(!applied && unchanged(&values));
        // A step that costs nothing: no start shaped like the distance (no proof for it).
        let (applied, values) = start_of(&creep(20, 0.5, 0.0));
        assert!(!applied && unchanged(&values));
    }
}
