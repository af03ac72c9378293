//! Behaviors as macro-actions: the semi-Markov model of each `repeat ACTION until COND` and
//! `hold CONTROL = LAW until COND` from each state, and the planning model that offers them
//! beside (or instead of) the primitive choices.
//!
//! Input: a [`KernelIr`] with its behaviors and a [`Stepper`] (the compiled kernel, or the
//! interpreter) that enumerates one step's successors with their blocked flags. Output: for a
//! behavior and a start state, its [`MacroStep`] — the accumulated discounted cost, the
//! discount of its duration and the distribution of where it ends — and a tabulated
//! `runtime::Model` ([`PlanningModel`], compressed rows in [`table`]) over primitive choices
//! and behaviors that every solver method can plan with (a semi-MDP: `Q(s, b) = C(s, b) +
//! D(s, b) * sum p(s'|s, b) V(s')`). A behavior whose macro models would take more than
//! [`MACRO_ENTRIES_PER_STATE`] end entries per state to compute is planned step by step
//! instead ([`stepwise`]: its running states become states of the planning model after the
//! kernel's, with the same values at the kernel's states).
//!
//! How the macro steps are computed:
//! - where the condition reads neither `steps` nor `time` (whether a run ends after a step
//!   depends only on where the step lands and its `blocked` and `jumped`), by the dynamic
//!   programme of [`runs`]: the macro step from a running state is its step plus the macro
//!   steps of the states it moves to without ending, computed once per state and shared by
//!   every run through it (cycles among running states solved by Gauss-Seidel sweeps);
//! - where it reads either, by [`enumerate`]: each start's run propagated step by step (the
//!   definition, and the oracle the dynamic programme is tested against).
//!
//! Invariants and semantics:
//! - a behavior steps with the choices the lowering gave it per mode (`BehaviorIr::steps`: the
//!   repeated action, or the flow steps of a feedback law, whose guards exclude each other),
//!   taking the first allowed; it can start where its initiation guard holds and it has a
//!   step; after each step it ends when `COND` holds (with `blocked`, `jumped`, `steps`,
//!   `time` = steps times the step's time, `in MODE` of that step), when a target is reached,
//!   or when it has no step any more;
//! - the model is exact up to mass below [`NEGLIGIBLE_MASS`] of the start's still running
//!   (dropped), which bounds the error of a probabilistic behavior that runs forever with
//!   vanishing probability; the two ways agree to 1e-12 relative (their sums run in
//!   different orders);
//! - with the compiled kernel both the steps (its successor function) and the termination
//!   conditions (its `until` function) are compiled code; the interpreter gives the same
//!   answers (tested);
//! - the discount of a macro step is at most 1 (the summed mass of its ends, which rounding
//!   of the interpolation weights can push a few ulps above 1, is clamped there), and exactly
//!   1 where no step of the run discounts; its end probabilities sum to 1 to rounding;
//! - a behavior still running after `max_steps` steps (with more mass than that) is a run-time
//!   error naming the behavior and the state it started from (how each way counts the steps:
//!   [`runs`]); a behavior planned step by step is not checked (a run that never ends leaves
//!   its states without a finite value instead).

pub mod enumerate;
pub mod runs;
pub mod stepwise;
pub mod table;

pub use enumerate::enumerated_macro_step;
use hybridc_ir::expr::{ExprKind, Value};
use hybridc_ir::interp::eval_expr;
use hybridc_ir::kernel::KernelIr;
pub use hybridc_ir::stepper::{
    LastStep, Sample, Stepper, behavior_step, behavior_step_at, holds, pick,
};
use hybridc_runtime::{ModelError, Step};
pub use runs::Runs;
pub use stepwise::Running;
pub use table::PlanningModel;

/// Mass below which a probabilistic behavior counts as ended.
pub const NEGLIGIBLE_MASS: f64 = 1e-15;

/// One behavior from one start state, as a single semi-Markov step.
#[derive(Clone, Debug, PartialEq)]
pub struct MacroStep {
    /// Expected accumulated discounted cost (reward) of its steps.
    pub cost: f64,
    /// Expected discount of its duration, `E[beta^steps]`.
    pub discount: f64,
    /// Where it ends: `(state, probability)` in increasing state order, weighted by the
    /// discount of each ending so that `discount * sum p V` is the expected discounted value
    /// at the end.
    pub ends: Vec<(usize, f64)>,
    /// Expected number of steps (infinite for a discounted run that never ends).
    pub steps: f64,
}

impl MacroStep {
    /// The macro step whose ends carry the discount-weighted masses `weighted` (in increasing
    /// state order): its discount is their sum, its ends the masses divided by it. Where no
    /// step of the run discounts (`discounted` false), the discount is exactly 1.
    fn from_weighted(
        start: usize,
        cost: f64,
        weighted: impl Iterator<Item = (usize, f64)>,
        steps: f64,
        discounted: bool,
    ) -> Self {
        let weighted: Vec<(usize, f64)> = weighted.collect();
        let total: f64 = weighted.iter().map(|e| e.1).sum();
        if total <= 0.0 {
            // A discounted run that never ends: its cost is all there is (a discount of 0 to
            // the start itself, so that the step still has a successor).
            return MacroStep {
                cost,
                discount: 0.0,
                ends: vec![(start, 1.0)],
                steps,
            };
        }
        // Without a discount `E[beta^steps]` is 1: what the ends' mass lacks (the runs
        // dropped below NEGLIGIBLE_MASS, rounding of the interpolation weights such as
        // 0.1 + 0.9) is not a discount, and read as one it would make a state that can never
        // reach a target look as if it did (a discount below 1 ends every cycle). With a
        // discount the mass is `E[beta^steps]`, which rounding can push a few ulps above 1;
        // it is clamped there.
        let discount = if discounted { total.min(1.0) } else { 1.0 };
        MacroStep {
            cost,
            discount,
            ends: weighted.into_iter().map(|(s, d)| (s, d / total)).collect(),
            steps,
        }
    }
}

/// Whether behavior `which`'s condition reads the counters `steps` or `time`, so that whether
/// a run ends depends on how long it has run (and runs from different starts share nothing).
pub fn reads_counters(ir: &KernelIr, which: usize) -> bool {
    // A law over `time` steps differently at each step (its condition ends it by a time bound).
    let mut found = !ir.behaviors[which].schedule.is_empty();
    ir.behaviors[which]
        .until
        .visit(&mut |e| found |= matches!(e.kind, ExprKind::Steps | ExprKind::Time));
    found
}

/// Whether behavior `which` can start at `start`: not a target, the state exists, the
/// initiation guard holds and the behavior has a step there (`buf` is scratch).
///
/// # Errors
///
/// A failure evaluating the guards or stepping.
pub fn can_start(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    buf: &mut Vec<(usize, f64, bool)>,
) -> Result<bool, ModelError> {
    if sim.terminal(start).is_some() {
        return Ok(false);
    }
    let (mode, vars) = ir.layout.decode(start as u64);
    let exists = holds(&ir.modes[mode].exists, &vars, None).map_err(|m| fail(start, m))?;
    let guard = exists && guard_holds(ir, which, start)?;
    Ok(guard && behavior_step(sim, ir, which, start, buf)?.is_some())
}

/// An error evaluating a guard at `state`.
fn fail(state: usize, message: String) -> ModelError {
    ModelError {
        state,
        choice: None,
        message,
        source: None,
    }
}

/// Whether behavior `which`'s initiation guard holds at `state` (without evaluating a guard
/// that is the constant `true`).
fn guard_holds(ir: &KernelIr, which: usize, state: usize) -> Result<bool, ModelError> {
    let guard = &ir.behaviors[which].guard;
    if matches!(guard.kind, ExprKind::Bool(true)) {
        return Ok(true);
    }
    let (_, vars) = ir.layout.decode(state as u64);
    holds(guard, &vars, None).map_err(|m| fail(state, m))
}

/// The error of a run from `start` still going after `max_steps` steps.
fn never_ends(ir: &KernelIr, which: usize, start: usize, max_steps: u64) -> ModelError {
    ModelError {
        state: start,
        choice: None,
        message: format!(
            "behavior `{}` started at {} has not ended after {max_steps} steps (max_steps); its condition may never hold there: raise `max_steps` in the solve block or change the condition",
            ir.behaviors[which].name,
            ir.layout.state_name(start as u64)
        ),
        source: None,
    }
}

/// The macro step of behavior `which` from `start`, or `None` where it cannot start: by the
/// dynamic programme over its runs where its condition reads no counter, by enumeration
/// where it does (see the module docs). To build every start's, use [`Runs`] once.
///
/// # Errors
///
/// A failure of the stepper, or a run still going after `max_steps` steps.
pub fn macro_step(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    max_steps: u64,
) -> Result<Option<MacroStep>, ModelError> {
    if reads_counters(ir, which) {
        enumerated_macro_step(sim, ir, which, start, max_steps)
    } else {
        Runs::new(sim, ir, which, max_steps).macro_step(start)
    }
}

/// How many end entries per kernel state a behavior's macro models may hold before it is
/// planned step by step instead (see [`planning_model_with`]).
pub const MACRO_ENTRIES_PER_STATE: usize = 16;

/// The planning model: the primitive choices (when `ir.primitives`) followed by one choice per
/// behavior, as an explicit model every solver method accepts; [`planning_model_with`] with
/// the budget of [`MACRO_ENTRIES_PER_STATE`] end entries per state.
///
/// # Errors
///
/// A failure of the stepper, or a behavior's run still going after `max_steps` steps.
pub fn planning_model(
    sim: &dyn Stepper,
    ir: &KernelIr,
    max_steps: u64,
) -> Result<PlanningModel, ModelError> {
    let budget = MACRO_ENTRIES_PER_STATE.saturating_mul(sim.num_states());
    planning_model_with(sim, ir, max_steps, budget)
}

/// How one behavior enters the planning model.
enum Plan {
    /// Its macro step from each start (in increasing start order).
    Macro(Vec<(usize, MacroStep)>),
    /// Step by step, through its running states.
    Stepwise(Running),
}

/// The planning model with each behavior's macro models (the semi-MDP) where computing them
/// takes at most `budget` end entries (see [`Runs::with_budget`]), and where it would take
/// more (runs that spread over many ends from each start), the behavior planned step by step
/// through its running states ([`stepwise`]: the same values at the kernel's states, with the
/// running states after them). Behaviors whose conditions read `steps` or `time`, or whose
/// steps are interpolated, always get macro models.
///
/// # Errors
///
/// A failure of the stepper, or a behavior's run still going after `max_steps` steps.
pub fn planning_model_with(
    sim: &dyn Stepper,
    ir: &KernelIr,
    max_steps: u64,
    budget: usize,
) -> Result<PlanningModel, ModelError> {
    let n = sim.num_states();
    let k_prim = if ir.primitives { sim.num_choices() } else { 0 };
    let existing: Vec<bool> = (0..n)
        .map(|s| {
            let (mode, vars) = ir.layout.decode(s as u64);
            sim.terminal(s).is_none()
                && matches!(
                    eval_expr(&ir.modes[mode].exists, &vars),
                    Ok(Value::Bool(true))
                )
        })
        .collect();
    let plans = (0..ir.behaviors.len())
        .map(|i| plan_behavior(sim, ir, i, &existing, max_steps, budget))
        .collect::<Result<Vec<Plan>, ModelError>>()?;
    let (names, renormalized) = choice_names(sim, ir, k_prim);
    let mut m = PlanningModel::new(sim.objective(), ir.layout.clone(), names, renormalized);
    // Where each plan's next start is, and where each behavior's running states begin.
    let mut next = vec![0usize; plans.len()];
    let mut offsets = Vec::with_capacity(plans.len());
    let mut offset = n;
    for plan in &plans {
        offsets.push(offset);
        if let Plan::Stepwise(r) = plan {
            offset += r.running.len();
        }
    }
    let mut buf = Vec::new();
    for (s, &exists) in existing.iter().enumerate() {
        m.push_state(sim.terminal(s), None);
        if !exists {
            continue;
        }
        for c in 0..k_prim as u32 {
            if let Some(step) = sim.successors(s, c, &mut buf)? {
                m.push_choice(c, step, &buf);
            }
        }
        for (i, plan) in plans.iter().enumerate() {
            let c = (k_prim + i) as u32;
            match plan {
                Plan::Macro(steps) => {
                    if let Some((_, ms)) = steps.get(next[i]).filter(|(t, _)| *t == s) {
                        let step = Step {
                            cost: ms.cost,
                            discount: ms.discount,
                        };
                        m.push_choice(c, step, &ms.ends);
                        next[i] += 1;
                    }
                }
                Plan::Stepwise(r) => {
                    if r.starts.get(next[i]) == Some(&s) {
                        // To the running state where the behavior started here runs.
                        let to = r.running_state(s, offsets[i]);
                        m.push_choice(
                            c,
                            Step {
                                cost: 0.0,
                                discount: 1.0,
                            },
                            &[(to, 1.0)],
                        );
                        next[i] += 1;
                    }
                }
            }
        }
    }
    push_running(&mut m, &plans, &offsets, k_prim);
    m.finish();
    Ok(m)
}

/// Appends the running states of the behaviors planned step by step (behavior `i`'s from
/// `offsets[i]` on), each with its behavior's step.
fn push_running(m: &mut PlanningModel, plans: &[Plan], offsets: &[usize], k_prim: usize) {
    let mut succ = Vec::new();
    for (i, plan) in plans.iter().enumerate() {
        let Plan::Stepwise(r) = plan else { continue };
        let c = (k_prim + i) as u32;
        for (u, step, branches) in &r.running {
            m.push_state(None, Some((*u, c as usize)));
            match step {
                Some(step) => {
                    r.successors(branches, offsets[i], &mut succ);
                    m.push_choice(c, *step, &succ);
                }
                // The run ended here: the planner decides at the kernel's state.
                None => m.push_choice(
                    c,
                    Step {
                        cost: 0.0,
                        discount: 1.0,
                    },
                    &[(*u, 1.0)],
                ),
            }
        }
    }
}

/// Behavior `which`'s macro steps from the `existing` states, or [`Plan::Stepwise`] where
/// the dynamic programme outgrows `budget`.
fn plan_behavior(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    existing: &[bool],
    max_steps: u64,
    budget: usize,
) -> Result<Plan, ModelError> {
    let existing: Vec<usize> = (0..existing.len()).filter(|&s| existing[s]).collect();
    let mut steps = Vec::new();
    if reads_counters(ir, which) {
        for &s in &existing {
            if let Some(ms) = enumerated_macro_step(sim, ir, which, s, max_steps)? {
                steps.push((s, ms));
            }
        }
        return Ok(Plan::Macro(steps));
    }
    let interpolated = interpolated(ir, which);
    let budget = if interpolated { usize::MAX } else { budget };
    let mut runs = Runs::new(sim, ir, which, max_steps).with_budget(budget);
    for &s in &existing {
        if let Some(ms) = runs.macro_step(s)? {
            steps.push((s, ms));
        }
        if runs.over_budget() {
            drop(steps);
            // The existing states where the guard holds; `find` keeps those with a step.
            let mut candidates = Vec::new();
            for &s in &existing {
                if guard_holds(ir, which, s)? {
                    candidates.push(s);
                }
            }
            return Ok(Plan::Stepwise(Running::find(sim, ir, which, &candidates)?));
        }
    }
    Ok(Plan::Macro(steps))
}

/// Whether behavior `which` steps by interpolated choices (its ends are interpolation
/// corners, read with infeasible ones dropped and the rest renormalized).
pub fn interpolated(ir: &KernelIr, which: usize) -> bool {
    let b = &ir.behaviors[which];
    b.steps
        .iter()
        .flatten()
        .all(|&s| ir.choice(s).is_some_and(|c| c.renormalized))
        && b.steps.iter().any(|s| !s.is_empty())
}

/// The planning model's choice names and which are interpolated (renormalized).
fn choice_names(sim: &dyn Stepper, ir: &KernelIr, k_prim: usize) -> (Vec<String>, Vec<bool>) {
    let mut names: Vec<String> = (0..k_prim as u32).map(|c| sim.choice_name(c)).collect();
    let mut renormalized: Vec<bool> = (0..k_prim as u32).map(|c| sim.renormalized(c)).collect();
    for (i, b) in ir.behaviors.iter().enumerate() {
        names.push(b.name.clone());
        // A behavior made of interpolated steps ends on interpolation corners: its end
        // distribution is read like theirs, infeasible ends dropped and the rest renormalized.
        renormalized.push(interpolated(ir, i));
    }
    (names, renormalized)
}
