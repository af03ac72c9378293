//! Policy iteration.
//!
//! Input: the model and options. Output: a stable policy and its exact (dense LU) or
//! iterative (Gauss-Seidel to `tolerance / 10`) values; iterative values that the error proof
//! does not bound are swept on by value iteration until it does (`vi::sweep_until_proven`).
//!
//! Steps: the pre-pass gives the feasible states and an attractor policy; value iteration to
//! the coarse residual `max(tolerance, min(sqrt(tolerance), 1e-4))` (from value iteration's
//! start) gives a greedy policy, made proper by taking a tied choice that reaches a target
//! where a free loop tied (`policy::repair_improper`) and the attractor choice wherever it
//! still never reaches one; then evaluate and improve until no state switches.
//! `iterations` counts improvement steps. An improved policy that is improper needs a loop
//! whose repetition does not worsen the value: where no step pays for the objective the loop
//! costs exactly 0, and the states that would loop keep their previous choices
//! (`keep_proper`); otherwise the optimum may be unbounded, and it is reported as
//! [`SolveError::Diverged`] rather than evaluated.

use crate::error_bound::{every_step_pays, of_values};
use crate::graph::{prob1e, scan};
use crate::model::{NO_CHOICE, Objective};
use crate::policy::{
    build_chain, evaluate, improper_states, improve, make_proper, repair_improper, untrusted_values,
};
use crate::solve::{Ctx, Method, Phase, Solution, SolveError};
use crate::sweep::{Clamp, Sweeper};
use crate::vi::{
    active_states, check_stoppable, initial_values, iterate_from, pessimistic_start,
    sweep_until_proven, warm_tolerance,
};

/// Policy iteration.
pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Solution, SolveError> {
    let (stats, graph) = scan(ctx, true)?;
    check_stoppable(&stats)?;
    let qual = prob1e(ctx, &graph, &stats.is_target);
    drop(graph);
    let active = active_states(&stats, &qual);
    // When minimizing, the warm start comes from above, as value iteration's does: from 0, a
    // free loop (`idle { } cost 0`) holds its states at 0, and the greedy policy then loops.
    // (When maximizing, 0 is already below, and a free loop holds nothing there.)
    let start = if stats.any_undiscounted() && ctx.objective == Objective::Minimize {
        pessimistic_start(ctx, &stats, &qual)
    } else {
        0.0
    };
    let mut values = initial_values(ctx, &stats, Some(&qual.feasible), start);
    let mut policy = vec![NO_CHOICE; ctx.n];
    let mut read = vec![0.0; ctx.n];
    let sweeper = Sweeper::new(ctx, Some(&qual.feasible));
    // The warm start's values, kept for a retry from them at a smaller residual should the
    // first policy be too slow to evaluate.
    let mut warm = warm_tolerance(ctx.opts.tolerance);
    let mut first = FirstPolicy {
        stats: &stats,
        qual: &qual,
        active: &active,
        sweeper: &sweeper,
    };
    let mut sweeps = first.sweep(ctx, &mut values, &mut policy, &mut read, warm, 0)?;
    let mut chain = first.chain(ctx, &values, &mut policy, warm)?;
    let mut warm_values = Some(values.clone());
    let exact = active.iter().filter(|&&a| a).count() <= ctx.opts.exact_threshold;
    let tie = if exact {
        1e-12
    } else {
        ctx.opts.tolerance.max(1e-12)
    };
    // No step pays for the objective: an improper improvement loops for free, and is undone.
    let only_free_loops = match ctx.objective {
        Objective::Minimize => stats.cost_min >= 0.0,
        Objective::Maximize => stats.cost_max <= 0.0,
    };
    let mut iterations = 0u64;
    loop {
        if iterations > 0 {
            let improper = improper_states(&chain, &active, &stats.is_target);
            if let Some(s) = improper.iter().position(|&b| b) {
                let kind = match ctx.objective {
                    Objective::Minimize => "a loop with negative (or zero) cost",
                    Objective::Maximize => "a loop with positive (or zero) reward",
                };
                return Err(SolveError::Diverged {
                    state: s,
                    message: format!(
                        "policy iteration: the improved choice `{}` at {} leads into {kind} \
                         that never reaches a target, and the model has no discount",
                        ctx.choice(policy[s]),
                        ctx.state(s)
                    ),
                });
            }
        }
        let ev = evaluate(
            ctx,
            &chain,
            &active,
            &mut values,
            None,
            ctx.opts.tolerance / 10.0,
        )?;
        sweeps += ev.sweeps;
        let floor = ctx.opts.tolerance / 10.0;
        if iterations == 0
            && (ev.untrusted.is_some() || !ev.converged)
            && warm > floor
            && let Some(kept) = warm_values.as_mut()
        {
            // The first policy was too slow to evaluate (a gamble that takes astronomically
            // many steps to come good). Its greedy values were wrong: swept only to a coarse
            // residual, or held by a free loop at a pessimistic start that was below the
            // solution (a `wait` beside a slow `crawl`), so that the attractor filled in.
            // That policy's values, however inexact, are pessimistic: the warm start goes on
            // from them (where worse than its own) to a residual 100 times smaller, and the
            // greedy policy of those is tried instead. The final policy's evaluation and proof
            // still decide what is reported.
            warm = (warm / 100.0).max(floor);
            let minimize = ctx.objective == Objective::Minimize;
            for (v, k) in values.iter_mut().zip(kept.iter()) {
                *v = match (v.is_finite(), minimize) {
                    (false, _) => *k,
                    (true, true) => v.max(*k),
                    (true, false) => v.min(*k),
                };
            }
            sweeps = first.sweep(ctx, &mut values, &mut policy, &mut read, warm, sweeps)?;
            kept.copy_from_slice(&values);
            chain = first.chain(ctx, &values, &mut policy, warm)?;
            continue;
        }
        warm_values = None;
        if let Some(s) = ev.untrusted {
            return Err(untrusted_values(ctx, s));
        }
        let previous = policy.clone();
        let (mut changed, residual) = if ev.converged {
            improve(ctx, &values, &mut policy, &active, tie)?
        } else {
            (usize::MAX, ev.residual)
        };
        // The chain of `policy` as it stands, where the check below already built it.
        let mut built = false;
        if changed > 0 && changed != usize::MAX && only_free_loops {
            built = true;
            // Each round gives back at least one choice, so at most `changed` rounds.
            loop {
                chain = build_chain(ctx, &policy, &active)?;
                if !keep_proper(&chain, &active, &stats.is_target, &mut policy, &previous) {
                    break;
                }
            }
            changed = policy.iter().zip(&previous).filter(|(a, b)| a != b).count();
        }
        iterations += 1;
        ctx.report(Phase::PolicyImprovement, iterations, residual);
        let done = changed == 0;
        if done || iterations >= ctx.opts.max_iterations || !ev.converged || ctx.stopped() {
            let mut error_bound = if done {
                of_values(ctx, &sweeper, &stats, &active, &values, ctx.opts.tolerance)?
            } else {
                None
            };
            let mut residual = residual;
            if done && error_bound.is_none() && !exact {
                // An iterative evaluation stops at a small residual, which on a slowly mixing
                // chain leaves an error far above it: value iteration's sweeps take the values
                // on until they are proven (the stable policy is kept; the sweeps' greedy
                // choices go to a scratch vector).
                drop(chain);
                let mut greedy = policy.clone();
                let (now, last, bound) = sweep_until_proven(
                    ctx,
                    &sweeper,
                    &stats,
                    &active,
                    &mut values,
                    &mut greedy,
                    &mut read,
                    sweeps,
                )?;
                if now > sweeps {
                    (sweeps, residual) = (now, last);
                }
                error_bound = bound;
            }
            let solution = Solution {
                method: Method::PolicyIteration,
                values,
                policy,
                lower: None,
                upper: None,
                iterations,
                sweeps,
                residual,
                error_bound,
                converged: done,
                infeasible_states: qual.infeasible,
            };
            if done {
                return Ok(solution);
            }
            let what = if ev.converged {
                "policy iteration".to_string()
            } else {
                format!("policy evaluation (improvement step {iterations})")
            };
            return Err(SolveError::NotConverged {
                what,
                iterations,
                residual,
                tolerance: ctx.opts.tolerance,
                partial: Box::new(solution),
            });
        }
        if !built {
            chain = build_chain(ctx, &policy, &active)?;
        }
    }
}

/// Policy iteration's first policy: the greedy policy of value iteration's warm start,
/// repaired where a free loop tied and made proper.
struct FirstPolicy<'a> {
    stats: &'a crate::graph::Stats,
    qual: &'a crate::graph::Qualitative,
    active: &'a [bool],
    sweeper: &'a Sweeper<'a>,
}

impl FirstPolicy<'_> {
    /// Sweeps `values` on from `from` sweeps to the residual `warm`; returns the sweeps in all.
    fn sweep(
        &mut self,
        ctx: &Ctx<'_>,
        values: &mut [f64],
        policy: &mut [u32],
        read: &mut [f64],
        warm: f64,
        from: u64,
    ) -> Result<u64, SolveError> {
        let phase = Phase::WarmStart;
        let clamp = Clamp::None;
        let (sweeps, _) = iterate_from(
            ctx,
            self.sweeper,
            values,
            policy,
            read,
            clamp,
            phase,
            warm,
            from,
        )?;
        Ok(sweeps)
    }

    /// The greedy `policy` of `values` (swept to the residual `warm`), repaired where a free
    /// loop tied and made proper; returns its chain.
    fn chain(
        &mut self,
        ctx: &Ctx<'_>,
        values: &[f64],
        policy: &mut [u32],
        warm: f64,
    ) -> Result<crate::policy::Chain, SolveError> {
        let (stats, active) = (self.stats, self.active);
        if !every_step_pays(ctx, stats) {
            let tie = 2.0 * warm;
            repair_improper(ctx, values, policy, active, &stats.is_target, tie)?;
        }
        make_proper(ctx, policy, self.qual, active, &stats.is_target)
    }
}

/// Where the improved `policy` loops for ever somewhere (an improvement into a loop that
/// costs nothing, tied with or seemingly better than leaving it: possible only when no step
/// pays for the objective), its states that never reach a target take their `previous`
/// (proper) choices back; returns whether any did. Repeated until none does, this ends with
/// a proper policy (at worst `previous` itself, which is proper), each kept improvement
/// being one of the improvement step's, so policy iteration stays monotone.
fn keep_proper(
    chain: &crate::policy::Chain,
    active: &[bool],
    is_target: &[bool],
    policy: &mut [u32],
    previous: &[u32],
) -> bool {
    let improper = improper_states(chain, active, is_target);
    let mut reverted = false;
    for (s, &bad) in improper.iter().enumerate() {
        if bad && policy[s] != previous[s] {
            policy[s] = previous[s];
            reverted = true;
        }
    }
    reverted
}
