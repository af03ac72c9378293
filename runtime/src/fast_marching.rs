//! Fast marching: a label-setting (Dijkstra-order) solver of the hybrid Bellman equation, with a
//! label-correcting fallback and a Gauss-Seidel finish.
//!
//! Input: a model (through the solver context) that minimizes non-negative step costs,
//! undiscounted or discounted. Output: the same [`Solution`] value iteration gives, within
//! the tolerance: the values after the finishing sweeps met value iteration's stopping rule,
//! and the greedy policy of the last sweep (so ties go to the lowest choice, as in value
//! iteration).
//!
//! # The three phases
//!
//! 1. **The pre-pass** of value iteration: the scan (which checks the model's contract and
//!    finds the least step cost), the reverse state graph and the "Prob1E" feasible set
//!    (`crate::graph`). Infeasible states are `inf` with no choice and never change; a model
//!    that maximizes, or has a negative step cost, is refused ([`SolveError::Unsupported`],
//!    naming `--method value_iteration`), since no value order exists there.
//! 2. **The march.** Every value starts at `+inf` (unknown) but the targets' terminal values.
//!    A binary heap hands out the state of least tentative value; it is *accepted*, and each
//!    feasible non-target predecessor (from the reverse graph) is re-evaluated: the least,
//!    over its allowed choices, of the choice's value at the current values, its self-loop
//!    solved exactly (`q = (cost + d * sum_{t != s} p_t V_t) / (1 - d * p_s)`). Interpolated
//!    choices read their corners within the feasible set (`Ctx::successors_within`, the rule
//!    value iteration's kernels apply) and count only once every corner other than the state
//!    is known, so their values are upper bounds of the solution (the Bellman operator is
//!    monotone). A discrete stochastic choice with some successors still unknown is
//!    estimated from the known ones, their weights scaled up to the whole (without this, a
//!    stochastic cycle such as the slip grid's is never reached). A new value is taken and
//!    queued; an accepted state whose value moves by more than the tolerance (relative) is
//!    re-opened, once at most (label correcting; what remains is the sweeps' work). While no
//!    stochastic choice has shown up, a model without interpolated choices is re-evaluated
//!    by its own compiled update of the one state. On a deterministic model with non-negative
//!    costs and no discount this is Dijkstra's algorithm: every accepted value is exact.
//! 3. **The finish.** Feasible states the march never reached (a stochastic cycle none of
//!    whose choices is usable before the others are known, or a discounted model without a
//!    target) get value iteration's starting value. Then Gauss-Seidel sweeps visit the
//!    feasible non-target states in acceptance order (the reached ones in the order they were
//!    first accepted, then the rest by index), each state updated by the model's own
//!    [`crate::Model::update_block`] on a block of one state reading the current values, until
//!    the largest relative change of a sweep is at most the tolerance: value iteration's
//!    stopping rule, at the same fixed point. On a deterministic model the first sweep changes
//!    nothing and the solve ends after it.
//!
//! # Invariants
//!
//! - The march and the sweeps are sequential and visit states in an order fixed by the
//!   values and the state indices (heap ties go to the lower index), so results do not depend
//!   on the thread count; only the pre-pass runs in parallel.
//! - `iterations` and `sweeps` count the finishing sweeps (at least one); reaching
//!   [`crate::SolveOptions::max_iterations`] sweeps, or a stop request, without a proven bound
//!   ([`crate::SolveOptions::stop`], checked during the march too), gives
//!   [`SolveError::NotConverged`] with the last values.
//! - A NaN or a value beyond [`crate::solve::VALUE_LIMIT`] is reported as value iteration
//!   reports it.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error_bound::{every_step_pays, of_values, proper};
use crate::graph::{Graph, Qualitative, Stats, prob1e, scan};
use crate::model::{NO_CHOICE, Objective, Step};
use crate::policy::repair_improper;
use crate::relative_change;
use crate::solve::{Ctx, Method, Phase, Solution, SolveError};
use crate::sweep::{Sweeper, check_value};
use crate::vi::{active_states, check_stoppable, pessimistic_start, smallest_stop};

/// How many pops pass between two looks at [`crate::SolveOptions::stop`].
const STOP_POLL: usize = 1 << 14;

/// Fast marching; see the module docs.
pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Solution, SolveError> {
    if ctx.objective == Objective::Maximize {
        return Err(SolveError::Unsupported(
            "fast marching solves minimization problems with non-negative costs, and this \
             model maximizes a reward: use --method value_iteration (or policy_iteration)"
                .into(),
        ));
    }
    let (stats, graph) = scan(ctx, true)?;
    check_stoppable(&stats)?;
    if stats.cost_min < 0.0 {
        return Err(negative_cost(ctx));
    }
    let qual = prob1e(ctx, &graph, &stats.is_target);
    let mut march = March::new(ctx, &stats, &qual, &graph);
    march.run()?;
    let start = if stats.any_undiscounted() {
        pessimistic_start(ctx, &stats, &qual)
    } else {
        0.0
    };
    let (order, mut values) = march.into_order(start);
    let mut policy = vec![NO_CHOICE; ctx.n];
    // Finish under value iteration's stopping rule: sweep to the tolerance, then to smaller
    // residuals until the error is proven within it (`crate::error_bound`).
    let sweeper = Sweeper::new(ctx, Some(&qual.feasible));
    let active = active_states(&stats, &qual);
    let floor = smallest_stop(ctx.opts.tolerance);
    let (mut stop_at, mut sweeps, mut residual, mut error_bound) =
        (ctx.opts.tolerance, 0, f64::INFINITY, None);
    loop {
        let before = sweeps;
        let (now, last) = finish(
            ctx,
            &graph,
            &order,
            &mut values,
            &mut policy,
            stop_at,
            sweeps,
        )?;
        if now == before && now > 0 {
            break;
        }
        (sweeps, residual) = (now, last);
        if residual > stop_at || order.is_empty() {
            break;
        }
        error_bound = of_values(ctx, &sweeper, &stats, &active, &values, ctx.opts.tolerance)?;
        if error_bound.is_some() || stop_at <= floor {
            break;
        }
        stop_at = (stop_at / 10.0).max(floor);
    }
    for (p, v) in policy.iter_mut().zip(&values) {
        if *v == f64::INFINITY {
            *p = NO_CHOICE;
        }
    }
    // As in value iteration: where a free loop holds values (the start below the solution, or
    // the march's order), the repaired policy still loops, and policy iteration answers.
    let free_step = stats.any_undiscounted() && !every_step_pays(ctx, &stats);
    if free_step && error_bound.is_none() && residual <= ctx.opts.tolerance {
        let tie = 2.0 * ctx.opts.tolerance;
        repair_improper(ctx, &values, &mut policy, &active, &stats.is_target, tie)?;
        if !proper(ctx, &stats, &active, &policy)? {
            return crate::pi::run(ctx);
        }
    }
    // As in value iteration: at the iteration limit or a stop without a proof, a small last
    // change is not convergence (a slow walk's change per sweep is far below its error).
    let b = stats.discount_max;
    let far = b < 1.0 && b / (1.0 - b) * residual > 1e3 * ctx.opts.tolerance;
    let cut_short =
        error_bound.is_none() && (sweeps >= ctx.opts.max_iterations || ctx.stopped() || far);
    let converged = order.is_empty() || (residual <= ctx.opts.tolerance && !cut_short);
    let solution = Solution {
        method: Method::FastMarching,
        values,
        policy,
        lower: None,
        upper: None,
        iterations: sweeps,
        sweeps,
        residual: if sweeps == 0 { 0.0 } else { residual },
        error_bound: if order.is_empty() {
            Some(0.0)
        } else {
            error_bound
        },
        converged,
        infeasible_states: qual.infeasible,
    };
    if solution.converged {
        Ok(solution)
    } else {
        Err(SolveError::NotConverged {
            what: "fast marching".into(),
            iterations: sweeps,
            residual,
            tolerance: ctx.opts.tolerance,
            partial: Box::new(solution),
        })
    }
}

/// The refusal of a model with a negative step cost, naming the first such pair.
fn negative_cost(ctx: &Ctx<'_>) -> SolveError {
    let mut buf = Vec::new();
    let found = (0..ctx.n).find_map(|s| {
        (0..ctx.k as u32).find_map(|c| match ctx.model.successors(s, c, &mut buf) {
            Ok(Some(step)) if step.cost < 0.0 => Some((s, c, step.cost)),
            _ => None,
        })
    });
    let at = match found {
        Some((s, c, cost)) => format!(
            "choice `{}` at {} costs {}",
            ctx.choice(c),
            ctx.state(s),
            crate::num::Precision::Readable.show(cost)
        ),
        None => "some step has a negative cost".into(),
    };
    SolveError::Unsupported(format!(
        "fast marching needs non-negative step costs, and {at}: use --method value_iteration \
         (or policy_iteration)"
    ))
}

/// A heap entry: a tentative value and its state, ordered so that [`BinaryHeap`] pops the
/// least value first, ties to the lower state index.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    value: f64,
    state: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .value
            .total_cmp(&self.value)
            .then_with(|| other.state.cmp(&self.state))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The state of the march: tentative values (upper bounds), which states are accepted, the
/// order of first acceptance, and the heap.
struct March<'a> {
    ctx: &'a Ctx<'a>,
    graph: &'a Graph,
    is_target: &'a [bool],
    feasible: &'a [bool],
    values: Vec<f64>,
    accepted: Vec<bool>,
    /// Whether a state is already in `order`.
    ordered: Vec<bool>,
    order: Vec<u32>,
    heap: BinaryHeap<Entry>,
    buf: Vec<(usize, f64)>,
    /// Whether a state is re-evaluated by [`crate::Model::update_block`] on a block of one
    /// (the compiled kernel evaluates every choice in one call): exact on a deterministic
    /// model, where a predecessor of an accepted state always has a choice with a value.
    /// Starts true for a model without interpolated choices and turns false for good at the
    /// first predecessor without one (a stochastic choice), after which
    /// [`choice_estimate`] (self-loops solved, unknown successors estimated) is used.
    whole_state: bool,
    /// Whether a state was re-opened once already (it is not re-opened again).
    reopened: Vec<bool>,
}

impl<'a> March<'a> {
    /// Values unknown (`+inf`) but the targets', which seed the heap.
    fn new(ctx: &'a Ctx<'a>, stats: &'a Stats, qual: &'a Qualitative, graph: &'a Graph) -> Self {
        let mut heap = BinaryHeap::with_capacity(stats.targets);
        let values: Vec<f64> = (0..ctx.n)
            .map(|s| {
                if stats.is_target[s] {
                    heap.push(Entry {
                        value: stats.terminal(s),
                        state: s as u32,
                    });
                    stats.terminal(s)
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        March {
            ctx,
            graph,
            is_target: &stats.is_target,
            feasible: &qual.feasible,
            values,
            accepted: vec![false; ctx.n],
            ordered: vec![false; ctx.n],
            order: Vec::new(),
            heap,
            buf: Vec::new(),
            whole_state: ctx.constraint.is_none(),
            reopened: vec![false; ctx.n],
        }
    }

    /// Accepts states in value order until the heap is empty or a stop is requested.
    fn run(&mut self) -> Result<(), SolveError> {
        let mut pops = 0usize;
        while let Some(Entry { value, state }) = self.heap.pop() {
            let s = state as usize;
            if self.accepted[s] || value != self.values[s] {
                continue; // A stale entry: the state was accepted or improved since.
            }
            pops += 1;
            if pops.is_multiple_of(STOP_POLL) && self.ctx.stopped() {
                break;
            }
            self.accepted[s] = true;
            if !self.ordered[s] && !self.is_target[s] {
                self.ordered[s] = true;
                self.order.push(state);
            }
            self.relax_predecessors(s)?;
        }
        Ok(())
    }

    /// Re-evaluates the feasible non-target predecessors of the state just accepted: a new
    /// value is taken and queued; an accepted state is re-opened when its value moved by
    /// more than the tolerance (relative) and it was not re-opened before.
    fn relax_predecessors(&mut self, s: usize) -> Result<(), SolveError> {
        let g = self.graph;
        let (lo, hi) = (g.rev_start[s] as usize, g.rev_start[s + 1] as usize);
        for &p in &g.rev[lo..hi] {
            let p = p as usize;
            if self.is_target[p] || !self.feasible[p] {
                continue;
            }
            let new = self.estimate(p)?;
            let old = self.values[p];
            if new == old || new == f64::INFINITY {
                continue;
            }
            check_value(self.ctx, p, new, 0)?;
            self.values[p] = new;
            if self.accepted[p] {
                if self.reopened[p] || relative_change(new, old) <= self.ctx.opts.tolerance {
                    continue; // Left to the finishing sweeps.
                }
                self.reopened[p] = true;
                self.accepted[p] = false;
            }
            self.heap.push(Entry {
                value: new,
                state: p as u32,
            });
        }
        Ok(())
    }

    /// The least value of `p` over its usable choices (`+inf` when none is usable); see
    /// [`choice_estimate`]. While [`March::whole_state`] holds, the model's own update of
    /// the one state gives it instead (see there).
    fn estimate(&mut self, p: usize) -> Result<f64, SolveError> {
        if self.whole_state {
            let mut value = [self.values[p]];
            let mut choice = [NO_CHOICE];
            self.ctx
                .model
                .update_block(p, &self.values, &mut value, &mut choice, false, true)?;
            if value[0] < f64::INFINITY {
                return Ok(value[0]);
            }
            // `p` can move to the state just accepted, yet no choice has a value: that
            // choice has another successor still unknown, so the model is not deterministic.
            self.whole_state = false;
        }
        let mut best = f64::INFINITY;
        let feasible = self.feasible;
        for c in 0..self.ctx.k as u32 {
            let Some(step) = self
                .ctx
                .successors_within(p, c, &mut self.buf, |t| feasible[t])?
            else {
                continue;
            };
            let estimate = !self.ctx.model.renormalized(c);
            let q = choice_estimate(p, step, &self.buf, &self.values, estimate);
            if q < best {
                best = q;
            }
        }
        Ok(best)
    }

    /// The finishing order and the starting values of the sweeps: the states in the order of
    /// first acceptance, then the feasible non-target states never accepted (by index), those
    /// still unknown given `start`.
    fn into_order(mut self, start: f64) -> (Vec<u32>, Vec<f64>) {
        for s in 0..self.ctx.n {
            if self.ordered[s] || self.is_target[s] || !self.feasible[s] {
                continue;
            }
            self.order.push(s as u32);
            if self.values[s] == f64::INFINITY {
                self.values[s] = start;
            }
        }
        (self.order, self.values)
    }
}

/// The value of one choice of `p` (cost `step`, successors `succ`) at the current `values`,
/// its self-loop solved exactly: `q = (cost + d * sum_{t != p} w_t V_t) / (1 - d * w_p)`.
/// When `estimate` is true, successors whose value is still unknown (`+inf`) are left out and
/// the known ones' weights scaled up to the whole weight off `p` (an estimate, exact once
/// every successor is known; a deterministic choice is never estimated); when it is false
/// the choice needs every successor known. `+inf` when it is not usable so, when no
/// successor other than `p` is known, or when the choice only loops undiscounted.
fn choice_estimate(
    p: usize,
    step: Step,
    succ: &[(usize, f64)],
    values: &[f64],
    estimate: bool,
) -> f64 {
    let (mut acc, mut stay, mut known, mut unknown) = (0.0, 0.0, 0.0, 0.0);
    for &(t, w) in succ {
        if w == 0.0 {
            continue;
        }
        if t == p {
            stay += w;
        } else if values[t].is_finite() {
            acc += w * values[t];
            known += w;
        } else {
            unknown += w;
        }
    }
    let loops = step.discount * stay;
    if loops >= 1.0 || (unknown > 0.0 && (known == 0.0 || !estimate)) {
        return f64::INFINITY;
    }
    let mean = if unknown > 0.0 {
        acc * ((known + unknown) / known)
    } else {
        acc
    };
    if stay == 0.0 {
        step.cost + step.discount * mean
    } else {
        (step.cost + step.discount * mean) / (1.0 - loops)
    }
}

/// Gauss-Seidel sweeps over `order` (alternately forwards and backwards) by the model's own
/// update of one state, until the largest relative change of a sweep is at most `stop_at`
/// (at least one sweep), the iteration limit or a stop request; `from` sweeps ran before
/// (they count towards the limit). Returns the sweeps run in all and the last residual
/// (infinite when none ran).
///
/// A sweep skips the states none of whose successors (nor the state itself) changed since
/// the state's last update: the update is a function of those values only, so it would give
/// the same value and choice again. The sweeps, their values and residuals are those of full
/// sweeps; `graph` (every positive successor of every allowed choice, reversed) says whom a
/// change concerns.
fn finish(
    ctx: &Ctx<'_>,
    graph: &Graph,
    order: &[u32],
    values: &mut [f64],
    policy: &mut [u32],
    stop_at: f64,
    from: u64,
) -> Result<(u64, f64), SolveError> {
    let mut residual = f64::INFINITY;
    let mut sweeps = from;
    if order.is_empty() {
        return Ok((0, 0.0));
    }
    let mut stale = vec![true; ctx.n];
    while sweeps < ctx.opts.max_iterations && !ctx.stopped() {
        residual = 0.0f64;
        let backward = sweeps % 2 == 1;
        for i in 0..order.len() {
            let s = order[if backward { order.len() - 1 - i } else { i }] as usize;
            if !stale[s] {
                continue;
            }
            stale[s] = false;
            let mut value = [values[s]];
            let mut choice = [policy[s]];
            ctx.model
                .update_block(s, values, &mut value, &mut choice, false, true)?;
            check_value(ctx, s, value[0], sweeps + 1)?;
            policy[s] = choice[0];
            if value[0] == values[s] {
                continue;
            }
            residual = residual.max(relative_change(value[0], values[s]));
            values[s] = value[0];
            stale[s] = true;
            let (lo, hi) = (graph.rev_start[s] as usize, graph.rev_start[s + 1] as usize);
            for &p in &graph.rev[lo..hi] {
                stale[p as usize] = true;
            }
        }
        sweeps += 1;
        ctx.report(Phase::FastMarching, sweeps, residual);
        if residual <= stop_at {
            break;
        }
    }
    Ok((sweeps, residual))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;

    use crate::explicit::ExplicitModel;
    use crate::model::{NO_CHOICE, Objective};
    use crate::solve::{Method, Solution, SolveError, SolveOptions, solve};

    fn options() -> SolveOptions {
        SolveOptions {
            method: Method::FastMarching,
            tolerance: 1e-12,
            ..SolveOptions::default()
        }
    }

    fn marched(m: &ExplicitModel) -> Solution {
        solve(m, &options()).expect("fast marching solves it")
    }

    /// A weighted graph (states 0..5, target 0) whose shortest paths were worked out by hand:
    /// 1 -> 0 costs 7, 1 -> 2 costs 1, 2 -> 0 costs 4, 2 -> 3 costs 1, 3 -> 0 costs 1,
    /// 4 -> 1 costs 0.5, 4 -> 3 costs 5, and state 5 only loops on itself (no target: `inf`).
    /// So V(3) = 1, V(2) = min(4, 1 + 1) = 2, V(1) = min(7, 1 + 2) = 3, V(4) = min(0.5 + 3,
    /// 5 + 1) = 3.5.
    fn graph() -> ExplicitModel {
        let mut m = ExplicitModel::new(6, 2, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 7.0, 1.0, &[(0, 1.0)]);
        m.add_choice(1, 1, 1.0, 1.0, &[(2, 1.0)]);
        m.add_choice(2, 0, 4.0, 1.0, &[(0, 1.0)]);
        m.add_choice(2, 1, 1.0, 1.0, &[(3, 1.0)]);
        m.add_choice(3, 0, 1.0, 1.0, &[(0, 1.0)]);
        m.add_choice(4, 0, 0.5, 1.0, &[(1, 1.0)]);
        m.add_choice(4, 1, 5.0, 1.0, &[(3, 1.0)]);
        m.add_choice(5, 0, 1.0, 1.0, &[(5, 1.0)]);
        m
    }

    #[test]
    fn a_deterministic_graph_is_solved_exactly_in_one_pass() {
        let sol = marched(&graph());
        let inf = f64::INFINITY;
        assert_eq!(sol.values, vec![0.0, 3.0, 2.0, 1.0, 3.5, inf]);
        assert_eq!(sol.policy, vec![NO_CHOICE, 1, 1, 0, 0, NO_CHOICE]);
        // The one finishing sweep changed nothing.
        assert_eq!((sol.sweeps, sol.residual), (1, 0.0));
        assert_eq!(sol.infeasible_states, 1);
        assert_eq!(sol.method, Method::FastMarching);
    }

    #[test]
    fn a_self_loop_is_solved_in_the_march() {
        // Success with probability 1/4 per try at cost 1: the expected cost is 1 / (1/4) = 4,
        // and the second state pays 2 to reach the first: 6. Both exact in binary.
        let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 1.0, 1.0, &[(0, 0.25), (1, 0.75)]);
        m.add_choice(2, 0, 2.0, 1.0, &[(1, 1.0)]);
        let sol = marched(&m);
        assert_eq!(sol.values, vec![0.0, 4.0, 6.0]);
        assert_eq!(sol.sweeps, 1);
    }

    #[test]
    fn a_stochastic_cycle_reaches_the_fixed_point() {
        // 1 -> {target 1/2, 2 1/2} and 2 -> {target 1/2, 1 1/2}, cost 1 each: neither choice
        // is known before the other, so the march only estimates and the sweeps finish.
        // V1 = 1 + V2 / 2 and V2 = 1 + V1 / 2 give V1 = V2 = 2.
        let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 1.0, 1.0, &[(0, 0.5), (2, 0.5)]);
        m.add_choice(2, 0, 1.0, 1.0, &[(0, 0.5), (1, 0.5)]);
        let sol = marched(&m);
        for s in [1, 2] {
            assert!((sol.values[s] - 2.0).abs() < 1e-10, "{:?}", sol.values);
        }
        assert!(sol.residual <= 1e-12);
    }

    #[test]
    fn a_discounted_model_without_a_target_is_finished_by_the_sweeps() {
        // Cost 1 per step discounted by 1/2 forever: 1 / (1 - 1/2) = 2 at both states, which
        // the march never reaches (there is no target to start from).
        let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
        m.add_choice(0, 0, 1.0, 0.5, &[(1, 1.0)]);
        m.add_choice(1, 0, 1.0, 0.5, &[(0, 1.0)]);
        let sol = marched(&m);
        for s in [0, 1] {
            assert!((sol.values[s] - 2.0).abs() < 1e-10, "{:?}", sol.values);
        }
    }

    #[test]
    fn an_interpolated_choice_reads_only_feasible_corners() {
        // State 1's interpolated step has corners the target (weight 3/4) and the dead end 2
        // (no choice, so infeasible); its stay probability is 3/4 >= 1/2, so it is feasible
        // and the step is renormalized onto the target: V(1) = 1. State 3 steps onto 1 and
        // itself, 1/4 and 3/4, at cost 1 (stay probability also 3/4): V(3) = (1 + V(1) / 4)
        // / (1 - 3/4) = 5.
        let mut m = ExplicitModel::new(4, 1, Objective::Minimize);
        m.set_renormalized(0, true);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 1.0, 1.0, &[(0, 0.75), (2, 0.25)]);
        m.add_choice(3, 0, 1.0, 1.0, &[(1, 0.25), (3, 0.75)]);
        let sol = marched(&m);
        assert_eq!(sol.values, vec![0.0, 1.0, f64::INFINITY, 5.0]);
        assert_eq!(sol.policy, vec![NO_CHOICE, 0, NO_CHOICE, 0]);
        let vi = solve(
            &m,
            &SolveOptions {
                tolerance: 1e-12,
                ..SolveOptions::default()
            },
        );
        let vi = vi.expect("value iteration solves it");
        assert!((vi.values[3] - 5.0).abs() < 1e-9 && vi.values[2] == f64::INFINITY);
    }

    #[test]
    fn maximizing_and_negative_costs_are_refused_with_the_alternative() {
        let mut max = ExplicitModel::new(2, 1, Objective::Maximize);
        max.set_target(0, 0.0);
        max.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0)]);
        let Err(SolveError::Unsupported(m)) = solve(&max, &options()) else {
            panic!("a maximization must be refused");
        };
        assert!(
            m.contains("maximizes") && m.contains("--method value_iteration"),
            "{m}"
        );
        let mut neg = graph();
        neg.add_choice(4, 1, -5.0, 1.0, &[(3, 1.0)]);
        let Err(SolveError::Unsupported(m)) = solve(&neg, &options()) else {
            panic!("a negative cost must be refused");
        };
        assert!(
            m.contains("choice `choice 1` at state 4 costs -5")
                && m.contains("--method value_iteration"),
            "{m}"
        );
    }

    #[test]
    fn the_iteration_limit_and_a_stop_give_the_last_iterate() {
        let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
        m.set_target(0, 0.0);
        m.add_choice(1, 0, 1.0, 1.0, &[(0, 0.5), (2, 0.5)]);
        m.add_choice(2, 0, 1.0, 1.0, &[(0, 0.5), (1, 0.5)]);
        let limited = SolveOptions {
            max_iterations: 1,
            ..options()
        };
        let Err(SolveError::NotConverged { partial, .. }) = solve(&m, &limited) else {
            panic!("one sweep cannot reach 1e-12 here");
        };
        assert_eq!((partial.sweeps, partial.converged), (1, false));
        assert!(partial.values[1].is_finite());
        let stopped = SolveOptions {
            stop: Some(Arc::new(AtomicBool::new(true))),
            ..options()
        };
        let Err(SolveError::NotConverged { partial, .. }) = solve(&graph(), &stopped) else {
            panic!("a stop request must stop the solve");
        };
        assert_eq!(partial.sweeps, 0);
    }
}
