//! Stepping one choice at a time with the blocked flag of each branch: the interface that
//! behaviors (macro steps) and learning (sampled episodes) drive, implemented by the
//! reference interpreter here and by the compiled kernel in `hybridc-jit`.
//!
//! Input: a [`KernelIr`] and a state and choice id (the planner's choices, then the steps of
//! `hold` behaviors). Output: the step's cost, discount and successors with blocked flags, a
//! sampled successor, or whether a behavior's `until` holds.
//! Invariants: zero-probability branches are never sampled; a behavior takes the first of its
//! step choices allowed at a state.

use crate::expr::{GExpr, Value};
use crate::interp::{Conditions, Interpreter, eval_in};
use crate::kernel::KernelIr;
use hybridc_runtime::{Model, ModelError, Step};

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
    behavior_step_at(sim, ir, which, state, 0, out)
}

/// [`behavior_step`] after `k` steps of the run: the step of a law over `time` at time
/// `k * step_time` (the same as `behavior_step` for any other behavior).
pub fn behavior_step_at(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    state: usize,
    k: u64,
    out: &mut Vec<(usize, f64, bool)>,
) -> Result<Option<(usize, Step)>, ModelError> {
    let (mode, _) = ir.layout.decode(state as u64);
    for &c in ir.behaviors[which].steps_at(mode, k) {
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
            source: None,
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

/// Whether a bool expression holds at the coordinates `vars` (with condition terms when given).
pub fn holds(e: &GExpr, vars: &[i64], cond: Option<&Conditions>) -> Result<bool, String> {
    Ok(matches!(eval_in(e, vars, cond)?, Value::Bool(true)))
}
