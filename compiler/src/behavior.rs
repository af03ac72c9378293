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
//! - a behavior still running after `max_steps` steps (with more mass than that) is a run-time
//!   error naming the behavior and the state it started from.

use crate::interp::{Conditions, Interpreter, eval_expr, eval_in};
use crate::jit::CompiledKernel;
use crate::lower::{BehaviorIr, KernelIr};
use crate::model::Value;
use hybridc_runtime::explicit::ExplicitModel;
use hybridc_runtime::{Model, ModelError, Step};
use std::collections::BTreeMap;

/// Mass below which a probabilistic behavior counts as ended.
pub const NEGLIGIBLE_MASS: f64 = 1e-15;

/// One sampled step: `(successor, cost, discount, blocked)`.
pub type Sample = (usize, f64, f64, bool);

/// Picks the branch of `u` in [0, 1): the branch `i` with positive probability whose
/// preceding cumulative probability is at most `u` and is the largest such (so `u` falls in
/// `[cum(i-1), cum(i))`, and rounding that leaves `u` above the total picks the last positive
/// branch). Zero-probability branches are never picked.
pub fn pick<T: Copy>(branches: impl Iterator<Item = (T, f64)>, u: f64) -> Option<T> {
    let mut acc = 0.0;
    let mut chosen = None;
    for (t, p) in branches {
        if p > 0.0 && (chosen.is_none() || acc <= u) {
            chosen = Some(t);
        }
        acc += p;
    }
    chosen
}

/// What the condition terms `blocked` and `jumped` see of the step just taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct LastStep {
    /// The branch taken was blocked.
    pub blocked: bool,
    /// The step ended with an autonomous jump.
    pub jumped: bool,
}

/// The step behavior `which` takes at `state`: the first of its step choices allowed there
/// (`(choice id, step)`, with the successors in `out`), or `None` where it has none.
pub fn behavior_step(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    state: usize,
    out: &mut Vec<(usize, f64, bool)>,
) -> Result<Option<(usize, Step)>, ModelError> {
    let (mode, _) = ir.layout.decode(state as u64);
    for &c in &ir.behaviors[which].steps[mode] {
        if let Some(step) = sim.successors_blocked(state, c as u32, out)? {
            return Ok(Some((c, step)));
        }
    }
    Ok(None)
}

/// A model that can enumerate one step with the blocked flag of each branch. Its choice ids
/// include the steps of `hold` behaviors (after the primitive choices).
pub trait Stepper: Model {
    /// Successors `(state, probability, blocked)` of `(state, choice)`.
    fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError>;

    /// Whether behavior `b` of `ir` ends at `state` after a step (blocked or not, with or
    /// without a jump), `steps` steps in (its `until` only; targets and disallowed steps are
    /// the caller's).
    fn until(
        &self,
        ir: &KernelIr,
        b: usize,
        state: usize,
        last: LastStep,
        steps: u64,
    ) -> Result<bool, ModelError> {
        let (mode, vars) = ir.layout.decode(state as u64);
        let cond = Conditions {
            blocked: last.blocked,
            jumped: last.jumped,
            steps: steps as i64,
            time: steps as f64 * ir.behaviors[b].step_time,
            mode,
        };
        holds(&ir.behaviors[b].until, &vars, Some(&cond)).map_err(|message| ModelError {
            state,
            choice: None,
            message,
        })
    }

    /// Samples one step of `(state, choice)` with the uniform number `u` in [0, 1).
    fn sample(&self, state: usize, choice: u32, u: f64) -> Result<Option<Sample>, ModelError> {
        let mut out = Vec::new();
        let Some(step) = self.successors_blocked(state, choice, &mut out)? else {
            return Ok(None);
        };
        Ok(pick(out.iter().map(|&(t, p, b)| ((t, b), p)), u)
            .map(|(t, b)| (t, step.cost, step.discount, b)))
    }
}

impl Stepper for CompiledKernel {
    fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError> {
        CompiledKernel::successors_blocked(self, state, choice, out)
    }

    fn sample(&self, state: usize, choice: u32, u: f64) -> Result<Option<Sample>, ModelError> {
        CompiledKernel::sample(self, state, choice, u)
    }

    fn until(
        &self,
        ir: &KernelIr,
        b: usize,
        state: usize,
        last: LastStep,
        steps: u64,
    ) -> Result<bool, ModelError> {
        let time = steps as f64 * ir.behaviors[b].step_time;
        Ok(CompiledKernel::until(self, b, state, last, steps, time))
    }
}

impl Stepper for Interpreter {
    fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError> {
        Interpreter::successors_blocked(self, state, choice, out)
    }
}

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

fn holds(e: &crate::model::TExpr, vars: &[i64], cond: Option<&Conditions>) -> Result<bool, String> {
    Ok(matches!(eval_in(e, vars, cond)?, Value::Bool(true)))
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
                discount: total,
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
    }
    for (i, b) in ir.behaviors.iter().enumerate() {
        m.set_choice_name((k_prim + i) as u32, b.name.clone());
    }
    Ok(m)
}
