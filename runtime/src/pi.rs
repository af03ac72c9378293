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
    active_states, check_stoppable, initial_values, iterate, pessimistic_start, sweep_until_proven,
    warm_tolerance,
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
    let (mut sweeps, _) = iterate(
        ctx,
        &sweeper,
        &mut values,
        &mut policy,
        &mut read,
        Clamp::None,
        Phase::WarmStart,
        warm_tolerance(ctx.opts.tolerance),
    )?;
    if !every_step_pays(ctx, &stats) {
        let tie = 2.0 * warm_tolerance(ctx.opts.tolerance);
        repair_improper(ctx, &values, &mut policy, &active, &stats.is_target, tie)?;
    }
    let mut chain = make_proper(ctx, &mut policy, &qual, &active, &stats.is_target)?;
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
