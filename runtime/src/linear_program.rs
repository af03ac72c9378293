//! Linear programming: the Bellman equation as one linear program, solved by microlp's simplex.
//!
//! Input: the model and options (through the solver's context). Output: a [`Solution`]
//! whose values are the LP's optimum and whose policy is one Bellman step from them, or a
//! [`SolveError`].
//!
//! # The program
//!
//! The qualitative pre-pass (as for policy iteration: `graph::prob1e`, started from the
//! state-constrained feasible set) first splits the states into targets (fixed at their
//! terminal value), infeasible states (fixed at the infeasible value; not variables) and
//! the *active* states, one variable `V(s)` each. A pair `(s, c)` gives a row when `c` is
//! allowed at `s` and its successors stay among the feasible states (a renormalized choice
//! reads its feasible corners only, [`crate::within_feasible`], like every other method);
//! a pair that can move to an infeasible state has an infinite Q-value and constrains nothing.
//! Under [`Objective::Minimize`] the program is
//!
//! ```text
//! maximize  sum_s V(s)
//! subject to V(s) - b sum_{t active} p(t) V(t) <= cost + b sum_{t target} p(t) terminal(t)
//! ```
//!
//! for every row, and under [`Objective::Maximize`] its mirror (minimize, `>=`). The largest
//! sub-solution `V <= T V` is the optimal value: every feasible `V` is below the value of any
//! proper policy, which the pre-pass guarantees at every active state, so the program is
//! bounded; it is infeasible exactly when a loop of negative cost (positive reward) can be
//! repeated forever without discount, which is reported as [`SolveError::Diverged`]. A loop
//! of cost exactly 0 leaves the program bounded and gives the value of the best proper
//! policy (the greatest fixed point, the one value iteration reaches from its pessimistic
//! start).
//!
//! # Size limit
//!
//! The program has one row per allowed pair and one entry per (state, choice, successor).
//! A model with more than [`MAX_LP_ENTRIES`] such entries (counted through
//! [`crate::Model::successors`], before anything is built) is refused with
//! [`SolveError::Unsupported`], naming the limit and the iterative methods.
//!
//! # Policy and residual
//!
//! The simplex ends at a vertex: one tight row per active state, the equations of a policy,
//! each row holding to within [`FEASIBILITY`] (absolute). The policy is one Bellman step
//! from those values, as policy iteration improves: at each active state the lowest choice
//! whose Q-value is within [`TIE`] (relative) of the best. Where that policy is improper
//! (only possible through zero-cost loops that tie with a proper choice), its states take
//! tied choices that move towards the proper states (`policy::repair_improper`, as value
//! iteration's policy). That policy is
//! then evaluated (a dense LU up to [`crate::SolveOptions::exact_threshold`] states, else
//! Gauss-Seidel to `tolerance / 10`), which takes the values from the simplex's tolerance to
//! that of a linear solve, and the Bellman step is taken again from the evaluated values, now with the
//! tie [`EXACT_TIE`] (a choice less than 1e-9 worse may have been taken from the LP's
//! values): steps of policy iteration from the LP's policy, at most [`POLISH_ROUNDS`], until
//! the policy is stable or the residual within the tolerance. The result is the values and
//! greedy policy of the step (or of the LP itself) with the smallest residual. The residual is the relative Bellman residual
//! `max |T V - V| / max(|T V|, 1)` of the final values; it must be within the tolerance,
//! else the result is [`SolveError::NotConverged`] with those values as the last iterate.
//!
//! Invariants: the program is built sequentially in state order and the simplex is
//! sequential and deterministic, so results do not depend on the thread count.
//! [`crate::SolveOptions::max_iterations`] and the stop flag do not apply to the simplex,
//! which runs to its end once started (the size limit bounds it).

use rayon::prelude::*;

use crate::error_bound::of_values;
use crate::graph::{Qualitative, Stats, prob1e, scan};
use crate::model::{NO_CHOICE, Objective};
use crate::policy::{build_chain, choice_value, evaluate, improper_states, repair_improper};
use crate::relative_change;
use crate::solve::{Ctx, Method, Solution, SolveError, VALUE_LIMIT};
use crate::sweep::Sweeper;
use crate::vi::{active_states, check_stoppable, initial_values};

/// Most (state, choice, successor) entries a model may have for `method linear_program`.
pub const MAX_LP_ENTRIES: usize = 20_000;

/// The LP solver's absolute feasibility tolerance: every row holds to within it at the
/// vertex the simplex returns (microlp's smallest; its default is `1e-7`).
pub const FEASIBILITY: f64 = 1e-10;

/// Relative gap within which two Q-values tie when the policy is extracted from the LP's
/// values (the lower choice index wins): ten times the simplex's row tolerance.
pub const TIE: f64 = 1e-9;

/// The tie of the extractions from evaluated values, exact to round-off (policy
/// iteration's).
pub const EXACT_TIE: f64 = 1e-12;

/// Most evaluations of an extracted policy (policy-iteration steps from the LP's policy).
pub const POLISH_ROUNDS: usize = 10;

/// The Bellman LP in row form over the active states.
struct BellmanLp {
    /// The variable of each state (`u32::MAX` where the state is not active).
    index: Vec<u32>,
    /// The state of each variable.
    states: Vec<usize>,
    /// Row `r` has entries `row_start[r]..row_start[r + 1]` of `col` and `coef`.
    row_start: Vec<usize>,
    col: Vec<u32>,
    coef: Vec<f64>,
    /// The right-hand side of each row.
    rhs: Vec<f64>,
}

/// Linear programming.
pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Solution, SolveError> {
    check_size(ctx)?;
    let (stats, graph) = scan(ctx, true)?;
    check_stoppable(&stats)?;
    let qual = prob1e(ctx, &graph, &stats.is_target);
    drop(graph);
    let active = active_states(&stats, &qual);
    let mut values = initial_values(ctx, &stats, Some(&qual.feasible), 0.0);
    let lp = build(ctx, &stats, &qual, &active)?;
    let (solved, pivots) = solve_lp(ctx, &lp)?;
    for (&s, &v) in lp.states.iter().zip(&solved) {
        if !v.is_finite() || v.abs() > VALUE_LIMIT {
            return Err(crate::sweep::diverged(ctx, s, v, 0));
        }
        values[s] = v;
    }
    let (mut policy, mut residual) = extract_policy(ctx, &values, &active, TIE)?;
    if stats.any_undiscounted() {
        repair_improper(ctx, &values, &mut policy, &active, &stats.is_target, TIE)?;
    }
    // Policy iteration from the LP's policy: evaluate, improve; keep the best residual.
    let mut sweeps = 0;
    let mut trial = policy.clone();
    for _ in 0..POLISH_ROUNDS {
        let Some((evaluated, evaluation_sweeps)) = polish(ctx, &values, &trial, &active, &stats)?
        else {
            break;
        };
        sweeps += evaluation_sweeps;
        let (mut next, next_residual) = extract_policy(ctx, &evaluated, &active, EXACT_TIE)?;
        if stats.any_undiscounted() {
            repair_improper(
                ctx,
                &evaluated,
                &mut next,
                &active,
                &stats.is_target,
                EXACT_TIE,
            )?;
        }
        let stable = next == trial;
        if next_residual <= residual {
            (values, policy, residual) = (evaluated, next.clone(), next_residual);
        }
        if stable || residual <= ctx.opts.tolerance {
            break;
        }
        trial = next;
    }
    let converged = residual <= ctx.opts.tolerance;
    let error_bound = if converged {
        let sweeper = Sweeper::new(ctx, Some(&qual.feasible));
        of_values(ctx, &sweeper, &stats, &active, &values, ctx.opts.tolerance)?
    } else {
        None
    };
    let solution = Solution {
        method: Method::LinearProgram,
        values,
        policy,
        lower: None,
        upper: None,
        iterations: pivots,
        sweeps,
        residual,
        error_bound,
        converged,
        infeasible_states: qual.infeasible,
    };
    if converged {
        Ok(solution)
    } else {
        Err(SolveError::NotConverged {
            what: "the linear program's values (their Bellman residual)".into(),
            iterations: pivots,
            residual,
            tolerance: ctx.opts.tolerance,
            partial: Box::new(solution),
        })
    }
}

/// Refuses a model with more than [`MAX_LP_ENTRIES`] (state, choice, successor) entries,
/// counting them through the model without storing any.
fn check_size(ctx: &Ctx<'_>) -> Result<(), SolveError> {
    let refuse = |what: String| {
        SolveError::Unsupported(format!(
            "the model is too large for method linear_program: {what}, and the limit is \
             {MAX_LP_ENTRIES} (state, choice, successor) entries; use value_iteration, \
             policy_iteration or interval_iteration, which have no such limit"
        ))
    };
    if ctx.n.saturating_mul(ctx.k) > MAX_LP_ENTRIES {
        return Err(refuse(format!(
            "{} states times the {} choices the model declares (allowed or not at each \
             state) is already more",
            ctx.n, ctx.k
        )));
    }
    let bs = ctx.block_size;
    let counts: Vec<Result<usize, SolveError>> = (0..ctx.blocks())
        .into_par_iter()
        .map_init(Vec::new, |buf, b| {
            let mut count = 0usize;
            for s in b * bs..((b + 1) * bs).min(ctx.n) {
                for c in 0..ctx.k as u32 {
                    if ctx.model.successors(s, c, buf)?.is_some() {
                        count += buf.len();
                    }
                }
            }
            Ok(count)
        })
        .collect();
    let mut entries = 0usize;
    for c in counts {
        entries = entries.saturating_add(c?);
    }
    if entries > MAX_LP_ENTRIES {
        return Err(refuse(format!(
            "its {} states and {} choices have {entries} entries",
            ctx.n, ctx.k
        )));
    }
    Ok(())
}

/// Builds the rows of every allowed pair of an active state that stays among the feasible
/// states; merges repeated successors and moves targets to the right-hand side.
fn build(
    ctx: &Ctx<'_>,
    stats: &Stats,
    qual: &Qualitative,
    active: &[bool],
) -> Result<BellmanLp, SolveError> {
    let mut lp = BellmanLp {
        index: vec![u32::MAX; ctx.n],
        states: (0..ctx.n).filter(|&s| active[s]).collect(),
        row_start: vec![0],
        col: Vec::new(),
        coef: Vec::new(),
        rhs: Vec::new(),
    };
    for (i, &s) in lp.states.iter().enumerate() {
        lp.index[s] = i as u32;
    }
    let feasible = &qual.feasible;
    let mut buf = Vec::new();
    let mut row: Vec<(u32, f64)> = Vec::new();
    for &s in &lp.states {
        for c in 0..ctx.k as u32 {
            let Some(step) = ctx.successors_within(s, c, &mut buf, |t| feasible[t])? else {
                continue;
            };
            if buf.iter().any(|&(t, p)| p > 0.0 && !feasible[t]) {
                continue;
            }
            let b = step.discount;
            let mut rhs = step.cost;
            row.clear();
            row.push((lp.index[s], 1.0));
            for &(t, p) in buf.iter().filter(|e| e.1 != 0.0) {
                if stats.is_target[t] {
                    rhs += b * p * stats.terminal(t);
                } else {
                    row.push((lp.index[t], -b * p));
                }
            }
            row.sort_unstable_by_key(|e| e.0);
            row.dedup_by(|later, kept| {
                let same = later.0 == kept.0;
                if same {
                    kept.1 += later.1;
                }
                same
            });
            row.retain(|e| e.1 != 0.0);
            if row.is_empty() {
                // A certain undiscounted self-loop: `0 <= cost` (`>=` when maximizing).
                if ctx.objective.better(rhs, 0.0) {
                    return Err(endless_loop(ctx, s, c));
                }
                continue;
            }
            lp.col.extend(row.iter().map(|e| e.0));
            lp.coef.extend(row.iter().map(|e| e.1));
            lp.rhs.push(rhs);
            lp.row_start.push(lp.col.len());
        }
    }
    Ok(lp)
}

/// The divergence of a choice that loops on its state forever with a cost that improves.
fn endless_loop(ctx: &Ctx<'_>, s: usize, c: u32) -> SolveError {
    let kind = match ctx.objective {
        Objective::Minimize => "negative cost",
        Objective::Maximize => "positive reward",
    };
    SolveError::Diverged {
        state: s,
        message: format!(
            "linear program: choice `{}` at {} stays there with {kind} and no discount, so \
             repeating it improves the value without bound",
            ctx.choice(c),
            ctx.state(s)
        ),
    }
}

/// Solves the program with microlp's simplex; the values of the variables and the simplex
/// pivots.
fn solve_lp(ctx: &Ctx<'_>, lp: &BellmanLp) -> Result<(Vec<f64>, u64), SolveError> {
    use microlp::{ComparisonOp, Error, OptimizationDirection, Problem};
    if lp.states.is_empty() {
        return Ok((Vec::new(), 0));
    }
    let (direction, op) = match ctx.objective {
        Objective::Minimize => (OptimizationDirection::Maximize, ComparisonOp::Le),
        Objective::Maximize => (OptimizationDirection::Minimize, ComparisonOp::Ge),
    };
    let mut problem = Problem::new(direction);
    let vars: Vec<_> = lp
        .states
        .iter()
        .map(|_| problem.add_var(1.0, (f64::NEG_INFINITY, f64::INFINITY)))
        .collect();
    let mut terms = Vec::new();
    for r in 0..lp.rhs.len() {
        terms.clear();
        terms.extend(
            (lp.row_start[r]..lp.row_start[r + 1]).map(|j| (vars[lp.col[j] as usize], lp.coef[j])),
        );
        problem.add_constraint(&terms[..], op, lp.rhs[r]);
    }
    let mut options = microlp::SolveOptions::default();
    options.tolerances.feasibility = FEASIBILITY;
    let outcome = problem.solve_with(options).map_err(|e| match e {
        Error::Infeasible => no_solution(ctx, lp),
        other => SolveError::Unsupported(format!(
            "the LP solver failed on the linear program: {other}; use value_iteration or \
             policy_iteration"
        )),
    })?;
    let pivots = outcome.stats().lp_iterations;
    let solution = outcome.into_solution().map_err(|_| {
        SolveError::Unsupported(
            "the LP solver stopped before a solution; use value_iteration or policy_iteration"
                .into(),
        )
    })?;
    Ok((
        vars.iter().map(|&v| solution.var_value(v)).collect(),
        pivots,
    ))
}

/// The divergence of a program without a solution: a loop that improves the value without
/// bound (the pre-pass has made every active state able to reach a target).
fn no_solution(ctx: &Ctx<'_>, lp: &BellmanLp) -> SolveError {
    let kind = match ctx.objective {
        Objective::Minimize => "a loop with negative cost",
        Objective::Maximize => "a loop with positive reward",
    };
    SolveError::Diverged {
        state: lp.states[0],
        message: format!(
            "the linear program has no solution: {kind} that never reaches a target can be \
             repeated forever, and the model has no discount"
        ),
    }
}

/// The values of `policy` (proper, else `None`) recomputed from the LP's `values` by policy
/// evaluation: the equations of the vertex's tight rows, solved by a dense LU (at most
/// [`crate::SolveOptions::exact_threshold`] states) or by Gauss-Seidel to `tolerance / 10`.
/// The simplex holds its rows only to within [`FEASIBILITY`]; this takes its values to the
/// accuracy of a linear solve. Also returns the evaluation's sweeps (0 for the LU).
fn polish(
    ctx: &Ctx<'_>,
    values: &[f64],
    policy: &[u32],
    active: &[bool],
    stats: &Stats,
) -> Result<Option<(Vec<f64>, u64)>, SolveError> {
    let chain = build_chain(ctx, policy, active)?;
    if improper_states(&chain, active, &stats.is_target)
        .iter()
        .any(|&b| b)
    {
        return Ok(None);
    }
    let mut polished = values.to_vec();
    let evaluation = evaluate(
        ctx,
        &chain,
        active,
        &mut polished,
        None,
        ctx.opts.tolerance / 10.0,
    )?;
    Ok(evaluation
        .converged
        .then_some((polished, evaluation.sweeps)))
}

/// The Q-values of every allowed choice of `s` that reads only finite values, in choice
/// order, pushed into `out`.
fn q_values(
    ctx: &Ctx<'_>,
    values: &[f64],
    s: usize,
    buf: &mut Vec<(usize, f64)>,
    out: &mut Vec<(u32, f64)>,
) -> Result<(), SolveError> {
    out.clear();
    for c in 0..ctx.k as u32 {
        let Some(q) = choice_value(ctx, values, s, c, buf)? else {
            continue;
        };
        if q.is_finite() {
            out.push((c, q));
        }
    }
    Ok(())
}

/// The best Q-value of `qs` and the lowest choice within `tie` (relative) of it.
fn best_choice(obj: Objective, qs: &[(u32, f64)], tie: f64) -> Option<(u32, f64)> {
    let best = qs
        .iter()
        .map(|e| e.1)
        .reduce(|a, b| if obj.better(b, a) { b } else { a })?;
    let tied = |q: f64| (q - best).abs() <= tie * best.abs().max(1.0);
    qs.iter().find(|e| tied(e.1)).map(|e| (e.0, best))
}

/// One Bellman step from the LP's values: the policy (ties to the lowest choice) and the
/// relative Bellman residual.
fn extract_policy(
    ctx: &Ctx<'_>,
    values: &[f64],
    active: &[bool],
    tie: f64,
) -> Result<(Vec<u32>, f64), SolveError> {
    let mut policy = vec![NO_CHOICE; ctx.n];
    let mut residual = 0.0f64;
    let (mut buf, mut qs) = (Vec::new(), Vec::new());
    for s in (0..ctx.n).filter(|&s| active[s]) {
        q_values(ctx, values, s, &mut buf, &mut qs)?;
        match best_choice(ctx.objective, &qs, tie) {
            Some((c, best)) => {
                policy[s] = c;
                residual = residual.max(relative_change(best, values[s]));
            }
            None => residual = f64::INFINITY,
        }
    }
    Ok((policy, residual))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explicit::ExplicitModel;
    use crate::reference::SlipGrid;
    use crate::{SolveOptions, solve};

    fn lp() -> SolveOptions {
        SolveOptions {
            method: Method::LinearProgram,
            tolerance: 1e-12,
            ..SolveOptions::default()
        }
    }

    #[test]
    fn a_model_above_the_limit_is_refused_before_the_lp_is_built() {
        // 100 x 100 states times 4 choices is over the limit before any successor is
        // counted; 70 x 70 times 4 = 19600 is under it, but the 3 successors of each of the
        // 4 choices of the 4899 non-target states make 58788 entries.
        for (n, entries) in [(100, "already more"), (70, "have 58788 entries")] {
            let err = solve(&SlipGrid { n }, &lp()).unwrap_err();
            let SolveError::Unsupported(message) = &err else {
                panic!("{err}");
            };
            assert!(
                message.contains("too large for method linear_program"),
                "{message}"
            );
            assert!(message.contains(entries), "{message}");
            assert!(message.contains("the limit is 20000"), "{message}");
            assert!(message.contains("use value_iteration"), "{message}");
        }
    }

    #[test]
    fn a_zero_cost_loop_that_ties_does_not_make_the_policy_improper() {
        // State 1 may loop on itself for free (choice 0) or pay 1 to reach the target 0
        // (choice 1); state 2 may move to 1 for free (choice 0) or pay 3 to the target.
        // The largest sub-solution is V(1) = 1, V(2) = 1: both choices of state 1 tie at 1,
        // and the lowest one never reaches the target, so the policy must take `exit`.
        let mut m = ExplicitModel::new(3, 2, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 0.0, 1.0, &[(1, 1.0)]);
        m.add_choice(1, 1, 1.0, 1.0, &[(0, 1.0)]);
        m.add_choice(2, 0, 0.0, 1.0, &[(1, 1.0)]);
        m.add_choice(2, 1, 3.0, 1.0, &[(0, 1.0)]);
        let sol = solve(&m, &lp()).expect("solves");
        assert_eq!(sol.values, vec![0.0, 1.0, 1.0]);
        assert_eq!(sol.policy, vec![NO_CHOICE, 1, 0]);
        assert!(sol.converged && sol.residual <= 1e-12);
    }

    #[test]
    fn two_zero_cost_loops_are_made_proper_from_the_target_outward() {
        // States 1 and 2 swap for free (choice 0 of each); only 1 may exit to the target at
        // cost 2 (choice 1), and 2 at cost 5. V(1) = V(2) = 2; the extracted policy first
        // loops 1 <-> 2, then 1 exits, then 2 keeps moving to 1.
        let mut m = ExplicitModel::new(3, 2, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 0.0, 1.0, &[(2, 1.0)]);
        m.add_choice(1, 1, 2.0, 1.0, &[(0, 1.0)]);
        m.add_choice(2, 0, 0.0, 1.0, &[(1, 1.0)]);
        m.add_choice(2, 1, 5.0, 1.0, &[(0, 1.0)]);
        let sol = solve(&m, &lp()).expect("solves");
        assert_eq!(sol.values, vec![0.0, 2.0, 2.0]);
        assert_eq!(sol.policy, vec![NO_CHOICE, 1, 0]);
    }

    #[test]
    fn a_bellman_residual_above_the_tolerance_is_not_converged() {
        // The slip grid's LP values are exact to round-off: their residual is a few ulps.
        // Asked for half of it, the solve returns them as the last iterate.
        let grid = SlipGrid { n: 5 };
        let sol = solve(&grid, &lp()).expect("solves");
        assert!(
            sol.residual > 0.0 && sol.residual < 1e-14,
            "{}",
            sol.residual
        );
        let tight = SolveOptions {
            tolerance: sol.residual / 2.0,
            ..lp()
        };
        let err = solve(&grid, &tight).unwrap_err();
        let SolveError::NotConverged { partial, .. } = &err else {
            panic!("{err}");
        };
        assert!(!partial.converged);
        assert_eq!(partial.values, sol.values);
        assert!(
            err.to_string().contains("the linear program's values"),
            "{err}"
        );
    }

    #[test]
    fn ties_go_to_the_lowest_choice() {
        // Within 1e-9 (relative) of the best, the lowest choice in the list wins.
        assert_eq!(
            best_choice(
                Objective::Minimize,
                &[(0, 2.0), (1, 1.0), (2, 1.0 + 1e-12)],
                TIE
            ),
            Some((1, 1.0))
        );
        assert_eq!(
            best_choice(Objective::Maximize, &[(3, 2.0), (5, 2.0 - 1e-10)], TIE),
            Some((3, 2.0))
        );
        assert_eq!(best_choice(Objective::Maximize, &[], TIE), None);
        // Under the exact tie of evaluated values, 1e-10 apart is not a tie.
        assert_eq!(
            best_choice(
                Objective::Maximize,
                &[(5, 2.0 - 1e-10), (3, 2.0)],
                EXACT_TIE
            ),
            Some((3, 2.0))
        );
    }
}
