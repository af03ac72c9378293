//! Behaviors as macro-actions: the semi-Markov model of each `repeat ACTION until COND` and
//! `hold CONTROL = LAW until COND` from each state, and the planning model that offers them
//! beside (or instead of) the primitive choices.
//!
//! Input: a [`KernelIr`] with its behaviors and a [`Stepper`] (the compiled kernel, or the
//! interpreter) that enumerates one step's successors with their blocked flags. Output: for a
//! behavior and a start state, its [`MacroStep`] — the accumulated discounted cost, the
//! discount of its duration and the distribution of where it ends — and an explicit
//! `runtime::Model` over primitive choices and behaviors that every solver method can plan
//! with (a semi-MDP: `Q(s, b) = C(s, b) + D(s, b) * sum p(s'|s, b) V(s')`).
//!
//! Invariants and semantics:
//! - a behavior steps with the choices the lowering gave it per mode (`BehaviorIr::steps`: the
//!   repeated action, or the flow steps of a feedback law, whose guards exclude each other),
//!   taking the first allowed; it can start where its initiation guard holds and it has a
//!   step; after each step it ends when `COND` holds (with `blocked`, `jumped`, `steps`,
//!   `time` = steps times the step's time, `in MODE` of that step), when a target is reached,
//!   or when it has no step any more;
//! - the model is exact: the distribution over the states where the behavior is still running
//!   is propagated step by step (a deterministic behavior is a plain roll-out); only mass below
//!   1e-15 of the start's is dropped, which bounds the error of a probabilistic behavior that
//!   runs forever with vanishing probability;
//! - with the compiled kernel both the steps (its successor function) and the termination
//!   conditions (its `until` function) are compiled code; the interpreter gives the same
//!   answers (tested);
//! - the discount of a macro step is at most 1 (the summed mass of its ends, which rounding
//!   of the interpolation weights can push a few ulps above 1, is clamped there);
//! - a behavior still running after `max_steps` steps (with more mass than that) is a run-time
//!   error naming the behavior and the state it started from.

use hybridc_ir::expr::Value;
use hybridc_ir::interp::eval_expr;
use hybridc_ir::kernel::{BehaviorIr, KernelIr};
pub use hybridc_ir::stepper::{LastStep, Sample, Stepper, behavior_step, holds, pick};
use hybridc_runtime::ModelError;
use hybridc_runtime::explicit::ExplicitModel;
use std::collections::BTreeMap;

/// Mass below which a probabilistic behavior counts as ended.
pub const NEGLIGIBLE_MASS: f64 = 1e-15;

/// One behavior from one start state, as a single semi-Markov step.
#[derive(Clone, Debug, PartialEq)]
pub struct MacroStep {
    /// Expected accumulated discounted cost (reward) of its steps.
    pub cost: f64,
    /// Expected discount of its duration, `E[beta^steps]`.
    pub discount: f64,
    /// Where it ends: `(state, probability)`, weighted by the discount of each ending so that
    /// `discount * sum p V` is the expected discounted value at the end.
    pub ends: Vec<(usize, f64)>,
    /// Expected number of steps.
    pub steps: f64,
}

/// The macro step of behavior `b` from `start`, or `None` where it cannot start.
pub fn macro_step(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    max_steps: u64,
) -> Result<Option<MacroStep>, ModelError> {
    let b: &BehaviorIr = &ir.behaviors[which];
    let fail = |state: usize, message: String| ModelError {
        state,
        choice: None,
        message,
        source: None,
    };
    if sim.terminal(start).is_some() {
        return Ok(None);
    }
    let (mode, vars) = ir.layout.decode(start as u64);
    let exists = holds(&ir.modes[mode].exists, &vars, None).map_err(|m| fail(start, m))?;
    let can_start = exists && holds(&b.guard, &vars, None).map_err(|m| fail(start, m))?;
    let mut buf = Vec::new();
    if !can_start || behavior_step(sim, ir, which, start, &mut buf)?.is_none() {
        return Ok(None);
    }
    let mut running: BTreeMap<usize, f64> = BTreeMap::from([(start, 1.0)]);
    let mut ends: BTreeMap<usize, f64> = BTreeMap::new();
    let (mut cost, mut steps, mut weight) = (0.0, 0.0, 1.0);
    for k in 1..=max_steps {
        let mut next: BTreeMap<usize, f64> = BTreeMap::new();
        let mut step_discount = 1.0;
        for (&t, &mass) in &running {
            let Some((c, step)) = behavior_step(sim, ir, which, t, &mut buf)? else {
                // No step is allowed here any more: the behavior ends before stepping.
                *ends.entry(t).or_insert(0.0) += weight * mass;
                continue;
            };
            let jumped = ir.choice(c).is_some_and(|c| c.jumped);
            step_discount = step.discount;
            cost += weight * mass * step.cost;
            steps += mass;
            for &(u, p, blocked) in &buf {
                if p == 0.0 {
                    continue;
                }
                let m = mass * p;
                let last = LastStep { blocked, jumped };
                let done = sim.terminal(u).is_some() || sim.until(ir, which, u, last, k)?;
                if done {
                    *ends.entry(u).or_insert(0.0) += weight * step.discount * m;
                } else {
                    *next.entry(u).or_insert(0.0) += m;
                }
            }
        }
        weight *= step_discount;
        let remaining: f64 = next.values().sum();
        if remaining <= NEGLIGIBLE_MASS {
            let total: f64 = ends.values().sum();
            let ends = ends.into_iter().map(|(s, d)| (s, d / total)).collect();
            return Ok(Some(MacroStep {
                cost,
                // Each step's probabilities sum to 1 only up to rounding (interpolation
                // weights such as 0.1 + 0.9), so the summed mass of the ends can exceed 1 by
                // a few ulps where no step discounts; `E[beta^steps]` is at most 1.
                discount: total.min(1.0),
                ends,
                steps,
            }));
        }
        running = next;
    }
    Err(fail(
        start,
        format!(
            "behavior `{}` started at {} has not ended after {max_steps} steps (max_steps); its condition may never hold there: raise `max_steps` in the solve block or change the condition",
            b.name,
            ir.layout.state_name(start as u64)
        ),
    ))
}

/// The planning model: the primitive choices (when `ir.primitives`) followed by one choice per
/// behavior, as an explicit model every solver method accepts.
pub fn planning_model(
    sim: &dyn Stepper,
    ir: &KernelIr,
    max_steps: u64,
) -> Result<ExplicitModel, ModelError> {
    let n = sim.num_states();
    let k_prim = if ir.primitives { sim.num_choices() } else { 0 };
    let k = k_prim + ir.behaviors.len();
    let mut m = ExplicitModel::new(n, k, sim.objective());
    let mut buf = Vec::new();
    for s in 0..n {
        m.set_state_name(s, ir.layout.state_name(s as u64));
        if let Some(t) = sim.terminal(s) {
            m.set_target(s, t);
            continue;
        }
        let (mode, vars) = ir.layout.decode(s as u64);
        let exists = matches!(
            eval_expr(&ir.modes[mode].exists, &vars),
            Ok(Value::Bool(true))
        );
        if !exists {
            continue;
        }
        for c in 0..k_prim as u32 {
            if let Some(step) = sim.successors(s, c, &mut buf)? {
                m.add_choice(s, c, step.cost, step.discount, &buf);
            }
        }
        for i in 0..ir.behaviors.len() {
            if let Some(ms) = macro_step(sim, ir, i, s, max_steps)? {
                m.add_choice(s, (k_prim + i) as u32, ms.cost, ms.discount, &ms.ends);
            }
        }
    }
    for c in 0..k_prim as u32 {
        m.set_choice_name(c, sim.choice_name(c));
        m.set_renormalized(c, sim.renormalized(c));
    }
    for (i, b) in ir.behaviors.iter().enumerate() {
        let c = (k_prim + i) as u32;
        m.set_choice_name(c, b.name.clone());
        // A behavior made of interpolated steps ends on interpolation corners: its end
        // distribution is read like theirs, infeasible ends dropped and the rest renormalized.
        let interpolated = b
            .steps
            .iter()
            .flatten()
            .all(|&s| ir.choice(s).is_some_and(|c| c.renormalized));
        m.set_renormalized(c, interpolated && b.steps.iter().any(|s| !s.is_empty()));
    }
    Ok(m)
}
