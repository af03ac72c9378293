//! The one-step lookahead of TD(0) control: the value `Q(s, c) = cost + discount * sum p V(s')`
//! of a choice through the model, which the learner uses to choose greedily from state values
//! alone.
//!
//! Input: the [`Stepper`] (the compiled kernel), the [`KernelIr`] (its behaviors), how many of
//! the learner's choices are primitive, the most steps of one behavior, and the learner's
//! state values `V` (terminal values at the targets, the infeasible value at the states where
//! nothing is allowed). Output: `Q(s, c)` for a state and an allowed choice.
//!
//! Invariants:
//! - a primitive choice is read from the kernel's transitions (`Model::successors`, the step
//!   the planner backs up); a behavior from its macro model ([`MacroStep`]: the expected
//!   discounted cost of its run, `E[beta^steps]` and where it ends), the one the planner's
//!   semi-MDP uses ([`crate::behavior::planning_model`]): by the dynamic programme of
//!   [`Runs`] (one per behavior, shared by every start, so suffixes are computed once) where
//!   the condition reads neither `steps` nor `time`, by enumeration where it does;
//! - a behavior's macro model at a state is computed the first time the learner looks there
//!   and kept, so the work is that of the states the episodes visit;
//! - an interpolated choice (`renormalized`) reads its successors as the planner does
//!   ([`renormalized_mean`]: infeasible corners dropped, the rest renormalized); any other
//!   choice with an infeasible successor of positive probability is infeasible; an
//!   infeasible `Q` is the objective's infeasible value, never NaN.

use crate::behavior::{MacroStep, Runs, enumerated_macro_step, interpolated, reads_counters};
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::Stepper;
use hybridc_runtime::{ModelError, renormalized_mean};

/// No macro model computed yet for a (state, behavior).
const UNSEEN: usize = usize::MAX;
/// The behavior cannot start at the state.
const CANNOT_START: usize = usize::MAX - 1;

/// The lookahead of one learning run; see the module docs.
pub(super) struct Lookahead<'a> {
    sim: &'a dyn Stepper,
    ir: &'a KernelIr,
    prims: usize,
    max_steps: u64,
    infeasible: f64,
    /// Whether each choice (primitive, then behavior) is interpolated.
    renormalized: Vec<bool>,
    /// The dynamic programme of each behavior, made when first needed (`None` for those
    /// whose condition reads a counter, and before).
    runs: Vec<Option<Runs<'a>>>,
    /// Per `state * behaviors + behavior`: the index of its macro model in `macros`,
    /// [`UNSEEN`] or [`CANNOT_START`]; empty until a behavior is first looked at.
    index: Vec<usize>,
    macros: Vec<MacroStep>,
    buf: Vec<(usize, f64)>,
}

impl<'a> Lookahead<'a> {
    /// A lookahead with nothing computed yet.
    pub(super) fn new(
        sim: &'a dyn Stepper,
        ir: &'a KernelIr,
        prims: usize,
        max_steps: u64,
    ) -> Self {
        let behaviors = ir.behaviors.len();
        let mut renormalized: Vec<bool> = (0..prims as u32).map(|c| sim.renormalized(c)).collect();
        renormalized.extend((0..behaviors).map(|b| interpolated(ir, b)));
        Lookahead {
            sim,
            ir,
            prims,
            max_steps,
            infeasible: sim.objective().infeasible(),
            renormalized,
            runs: (0..behaviors).map(|_| None).collect(),
            index: Vec::new(),
            macros: Vec::new(),
            buf: Vec::new(),
        }
    }

    /// `Q(s, c)` under the state values `v`: the choice's cost plus its discount times the
    /// expected value where it lands (see the module docs); the infeasible value where it is
    /// not allowed or reaches no feasible state.
    ///
    /// # Errors
    ///
    /// A failure of the model's code, or a behavior's run still going after `max_steps`.
    pub(super) fn q(&mut self, s: usize, c: u32, v: &[f64]) -> Result<f64, ModelError> {
        let (renormalized, infeasible) = (self.renormalized[c as usize], self.infeasible);
        let (cost, discount, mean) = if (c as usize) < self.prims {
            let Some(step) = self.sim.successors(s, c, &mut self.buf)? else {
                return Ok(self.infeasible);
            };
            let mean = expected(&self.buf, renormalized, v, infeasible);
            (step.cost, step.discount, mean)
        } else {
            let Some(m) = self.macro_step(s, c as usize - self.prims)? else {
                return Ok(infeasible);
            };
            let mean = expected(&m.ends, renormalized, v, infeasible);
            (m.cost, m.discount, mean)
        };
        let q = if mean.is_finite() {
            cost + discount * mean
        } else {
            self.infeasible
        };
        if q.is_nan() {
            return Err(ModelError {
                state: s,
                choice: Some(c),
                message: format!(
                    "the model computed NaN (not a number) for choice `{}` at {}",
                    self.choice_name(c),
                    self.ir.layout.state_name(s as u64)
                ),
                source: None,
            });
        }
        Ok(q)
    }

    /// The name of choice `c`: the kernel's for a primitive, the behavior's otherwise.
    fn choice_name(&self, c: u32) -> String {
        match (c as usize).checked_sub(self.prims) {
            None => self.sim.choice_name(c),
            Some(b) => self.ir.behaviors[b].name.clone(),
        }
    }

    /// Behavior `b`'s macro model from `s` (computed on first use), `None` where it cannot
    /// start.
    fn macro_step(&mut self, s: usize, b: usize) -> Result<Option<&MacroStep>, ModelError> {
        let behaviors = self.ir.behaviors.len();
        if self.index.is_empty() {
            self.index = vec![UNSEEN; self.sim.num_states() * behaviors];
        }
        let i = s * behaviors + b;
        if self.index[i] == UNSEEN {
            let computed = if reads_counters(self.ir, b) {
                enumerated_macro_step(self.sim, self.ir, b, s, self.max_steps)?
            } else {
                let (sim, ir, max_steps) = (self.sim, self.ir, self.max_steps);
                self.runs[b]
                    .get_or_insert_with(|| Runs::new(sim, ir, b, max_steps))
                    .macro_step(s)?
            };
            self.index[i] = match computed {
                Some(m) => {
                    self.macros.push(m);
                    self.macros.len() - 1
                }
                None => CANNOT_START,
            };
        }
        Ok(match self.index[i] {
            CANNOT_START => None,
            k => Some(&self.macros[k]),
        })
    }
}

/// The expected value `sum p V(t)` over `succ`: renormalized over the feasible successors for
/// an interpolated choice, infeasible for any other with an infeasible successor of positive
/// probability (zero-probability successors are skipped: `0 * inf` would be NaN).
fn expected(succ: &[(usize, f64)], renormalized: bool, v: &[f64], infeasible: f64) -> f64 {
    if renormalized {
        return renormalized_mean(succ.iter().map(|&(t, p)| (p, v[t])), infeasible);
    }
    let mut acc = 0.0;
    for &(t, p) in succ.iter().filter(|e| e.1 != 0.0) {
        if !v[t].is_finite() {
            return infeasible;
        }
        acc += p * v[t];
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::expected;

    #[test]
    fn an_infeasible_successor_makes_a_plain_choice_infeasible_and_is_dropped_by_an_interpolated_one()
     {
        let v = [2.0, f64::INFINITY, 4.0];
        let succ = [(0, 0.25), (1, 0.5), (2, 0.25)];
        assert_eq!(expected(&succ, false, &v, f64::INFINITY), f64::INFINITY);
        // Renormalized over the feasible corners: (0.25 * 2 + 0.25 * 4) / 0.5 = 3.
        assert_eq!(expected(&succ, true, &v, f64::INFINITY), 3.0);
        // A zero-probability infeasible successor is no successor.
        let succ = [(0, 0.5), (1, 0.0), (2, 0.5)];
        assert_eq!(expected(&succ, false, &v, f64::INFINITY), 3.0);
    }
}
