//! An explicit (tabulated) model: every allowed (state, choice) pair stored with its cost,
//! discount and successor list.
//!
//! Input: the model built call by call ([`ExplicitModel::new`], [`ExplicitModel::set_target`],
//! [`ExplicitModel::add_choice`]), or tabulated from any other model with
//! [`ExplicitModel::from_model`]. Output: a [`Model`] whose [`Model::update_block`] is the
//! generic Bellman update over the table.
//!
//! Invariants: `add_choice` checks indices (it panics on a state or choice out of range) but
//! not probabilities, discounts or costs, so that tests can build invalid models and check
//! the solver's diagnostics. In `update_block`, `q = cost + discount * sum p V(s')` sums the
//! successors in the order given, starting from 0, and skips zero-probability successors (so
//! an infinite successor value with probability 0 does not give NaN); ties go to the lowest
//! choice. A choice marked with [`ExplicitModel::set_renormalized`] takes
//! [`renormalized_mean`] instead of the plain sum.

use crate::model::{Model, ModelError, NO_CHOICE, Objective, Step, renormalized_mean};
use crate::relative_change;

/// One allowed (state, choice) pair.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Slot {
    step: Step,
    start: usize,
    end: usize,
}

/// A tabulated model; see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct ExplicitModel {
    objective: Objective,
    num_choices: usize,
    terminal: Vec<Option<f64>>,
    /// Indexed by `state * num_choices + choice`.
    slots: Vec<Option<Slot>>,
    transitions: Vec<(usize, f64)>,
    state_names: Vec<Option<String>>,
    choice_names: Vec<Option<String>>,
    /// Per choice: [`Model::renormalized`].
    renormalized: Vec<bool>,
}

impl ExplicitModel {
    /// A model with `num_states` states, `num_choices` choices, no allowed choice and no target.
    pub fn new(num_states: usize, num_choices: usize, objective: Objective) -> Self {
        ExplicitModel {
            objective,
            num_choices,
            terminal: vec![None; num_states],
            slots: vec![None; num_states * num_choices],
            transitions: Vec::new(),
            state_names: vec![None; num_states],
            choice_names: vec![None; num_choices],
            renormalized: vec![false; num_choices],
        }
    }

    /// Marks `choice` as an interpolated step (see [`Model::renormalized`]).
    ///
    /// # Panics
    ///
    /// If the choice is out of range.
    pub fn set_renormalized(&mut self, choice: u32, renormalized: bool) {
        self.renormalized[choice as usize] = renormalized;
    }

    /// Tabulates any model (its names included).
    ///
    /// # Errors
    ///
    /// The first error of [`Model::successors`].
    pub fn from_model(model: &dyn Model) -> Result<Self, ModelError> {
        let (n, k) = (model.num_states(), model.num_choices());
        let mut out = ExplicitModel::new(n, k, model.objective());
        let mut buf = Vec::new();
        for s in 0..n {
            out.state_names[s] = Some(model.state_name(s));
            if let Some(t) = model.terminal(s) {
                out.set_target(s, t);
                continue;
            }
            for c in 0..k as u32 {
                if let Some(step) = model.successors(s, c, &mut buf)? {
                    out.add_choice(s, c, step.cost, step.discount, &buf);
                }
            }
        }
        for c in 0..k as u32 {
            out.choice_names[c as usize] = Some(model.choice_name(c));
            out.renormalized[c as usize] = model.renormalized(c);
        }
        Ok(out)
    }

    /// Makes `state` a target with terminal value `terminal` (removing its choices).
    ///
    /// # Panics
    ///
    /// If `state` is out of range.
    pub fn set_target(&mut self, state: usize, terminal: f64) {
        self.terminal[state] = Some(terminal);
        let k = self.num_choices;
        self.slots[state * k..(state + 1) * k].fill(None);
    }

    /// Allows `choice` at `state` with the given cost, discount and `(successor, probability)`
    /// list, replacing an earlier definition of the same pair; makes the state a non-target.
    ///
    /// # Panics
    ///
    /// If the state, the choice or a successor is out of range.
    pub fn add_choice(
        &mut self,
        state: usize,
        choice: u32,
        cost: f64,
        discount: f64,
        successors: &[(usize, f64)],
    ) {
        let n = self.terminal.len();
        assert!(state < n, "state {state} out of range (0..{n})");
        assert!(
            (choice as usize) < self.num_choices,
            "choice {choice} out of range (0..{})",
            self.num_choices
        );
        for &(t, _) in successors {
            assert!(t < n, "successor {t} out of range (0..{n})");
        }
        self.terminal[state] = None;
        let start = self.transitions.len();
        self.transitions.extend_from_slice(successors);
        self.slots[state * self.num_choices + choice as usize] = Some(Slot {
            step: Step { cost, discount },
            start,
            end: self.transitions.len(),
        });
    }

    /// Names a state (for messages); unnamed states are `state <index>`.
    pub fn set_state_name(&mut self, state: usize, name: impl Into<String>) {
        self.state_names[state] = Some(name.into());
    }

    /// Names a choice (for messages); unnamed choices are `choice <index>`.
    pub fn set_choice_name(&mut self, choice: u32, name: impl Into<String>) {
        self.choice_names[choice as usize] = Some(name.into());
    }

    /// The step and successors of an allowed pair, `None` when not allowed.
    pub fn choice(&self, state: usize, choice: u32) -> Option<(Step, &[(usize, f64)])> {
        let slot = self.slots[state * self.num_choices + choice as usize]?;
        Some((slot.step, &self.transitions[slot.start..slot.end]))
    }
}

impl Model for ExplicitModel {
    fn num_states(&self) -> usize {
        self.terminal.len()
    }

    fn num_choices(&self) -> usize {
        self.num_choices
    }

    fn objective(&self) -> Objective {
        self.objective
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        self.terminal[state]
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        match self.choice(state, choice) {
            Some((step, succ)) => {
                out.extend_from_slice(succ);
                Ok(Some(step))
            }
            None => Ok(None),
        }
    }

    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError> {
        let len = values.len();
        let k = self.num_choices;
        let mut residual = 0.0f64;
        let held = self.renormalized.iter().any(|&r| r);
        for step in 0..len {
            let i = if forward { step } else { len - 1 - step };
            let s = first + i;
            let old = values[i];
            let (new, best) = if let Some(t) = self.terminal[s] {
                (t, NO_CHOICE)
            } else if held && read[s] == self.objective.infeasible() {
                // Outside the feasible set the runtime holds (see `Model::renormalized`).
                (self.objective.infeasible(), NO_CHOICE)
            } else {
                let mut best = (self.objective.infeasible(), NO_CHOICE);
                for (c, slot) in self.slots[s * k..(s + 1) * k].iter().enumerate() {
                    let Some(slot) = slot else { continue };
                    let value = |t: usize| {
                        if in_place && t.wrapping_sub(first) < len {
                            values[t - first]
                        } else {
                            read[t]
                        }
                    };
                    let succ = &self.transitions[slot.start..slot.end];
                    let acc = if self.renormalized[c] {
                        renormalized_mean(
                            succ.iter().map(|&(t, p)| (p, value(t))),
                            self.objective.infeasible(),
                        )
                    } else {
                        let mut acc = 0.0;
                        for &(t, p) in succ {
                            if p != 0.0 {
                                acc += p * value(t);
                            }
                        }
                        acc
                    };
                    let q = slot.step.cost + slot.step.discount * acc;
                    if best.1 == NO_CHOICE || self.objective.better(q, best.0) {
                        best = (q, c as u32);
                    }
                }
                best
            };
            values[i] = new;
            policy[i] = best;
            residual = residual.max(relative_change(new, old));
        }
        Ok(residual)
    }

    fn renormalized(&self, choice: u32) -> bool {
        self.renormalized[choice as usize]
    }

    fn choice_name(&self, choice: u32) -> String {
        match self.choice_names.get(choice as usize) {
            Some(Some(name)) => name.clone(),
            _ => format!("choice {choice}"),
        }
    }

    fn state_name(&self, state: usize) -> String {
        match self.state_names.get(state) {
            Some(Some(name)) => name.clone(),
            _ => format!("state {state}"),
        }
    }
}
