//! The planning model over behaviors as compressed rows: every allowed (state, choice) pair
//! with its cost, discount and successors, in flat arrays (CSR) rather than one slot per
//! (state, choice) and a `(usize, f64)` per successor.
//!
//! Input: states appended in increasing order ([`PlanningModel::push_state`]), each with its
//! choices in increasing choice order ([`PlanningModel::push_choice`]); the kernel's states
//! first (named by the layout), then the running states of behaviors planned step by step
//! (named after their kernel state and behavior). Output: a `runtime::Model`.
//!
//! Memory: per state 8 bytes (row start) and 16 (target value); per allowed pair 28 (choice
//! id, cost, discount, successor start); per successor 12 (a `u32` state and an `f64`
//! probability, never an `f32`). Names are made on demand from the layout.
//!
//! Invariants: the same arithmetic as `runtime::explicit::ExplicitModel` (`q = cost +
//! discount * sum p V(s')` summed from 0 in the order given, zero-probability successors
//! skipped, a renormalized choice read with `renormalized_mean`, ties to the lowest choice,
//! states held infeasible left so), so the two give bit-identical sweeps on the same pairs.

use hybridc_ir::kernel::Layout;
use hybridc_runtime::{
    Model, ModelError, NO_CHOICE, Objective, Step, relative_change, renormalized_mean,
};

/// A planning model in compressed rows; see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanningModel {
    objective: Objective,
    num_choices: usize,
    layout: Layout,
    terminal: Vec<Option<f64>>,
    /// Per state, the first of its pairs (one more entry at the end).
    row: Vec<usize>,
    /// Per pair: choice id, cost, discount, first successor (one more entry at the end).
    choice: Vec<u32>,
    cost: Vec<f64>,
    discount: Vec<f64>,
    first: Vec<usize>,
    /// Per successor.
    target: Vec<u32>,
    probability: Vec<f64>,
    /// Per running state (from the layout's last state on): its kernel state and the
    /// behavior's choice.
    running: Vec<(u32, u32)>,
    choice_names: Vec<String>,
    renormalized: Vec<bool>,
    /// Whether some choice is renormalized (the runtime then holds infeasible states).
    held: bool,
}

impl PlanningModel {
    /// An empty model over `layout`'s states (and the running states pushed after them) with
    /// choices named `choice_names`, each marked renormalized or not.
    pub fn new(
        objective: Objective,
        layout: Layout,
        choice_names: Vec<String>,
        renormalized: Vec<bool>,
    ) -> Self {
        PlanningModel {
            objective,
            num_choices: choice_names.len(),
            layout,
            terminal: Vec::new(),
            row: vec![0],
            choice: Vec::new(),
            cost: Vec::new(),
            discount: Vec::new(),
            first: vec![0],
            target: Vec::new(),
            probability: Vec::new(),
            running: Vec::new(),
            choice_names,
            held: renormalized.iter().any(|&r| r),
            renormalized,
        }
    }

    /// Appends the next state (a target with value `terminal`, or not); a running state past
    /// the layout's states records its kernel state and its behavior's choice for its name.
    pub fn push_state(&mut self, terminal: Option<f64>, running: Option<(usize, usize)>) {
        if let Some((state, choice)) = running {
            self.running.push((state as u32, choice as u32));
        }
        self.terminal.push(terminal);
        self.row.push(self.row[self.row.len() - 1]);
    }

    /// Appends an allowed choice to the last state pushed (choices in increasing order).
    ///
    /// # Panics
    ///
    /// If no state was pushed, the choice is out of range or not above the state's last, or
    /// a successor is not below `u32::MAX`.
    pub fn push_choice(&mut self, choice: u32, step: Step, successors: &[(usize, f64)]) {
        assert!((choice as usize) < self.num_choices, "choice {choice}");
        let last = self.row.len() - 1;
        assert!(last > 0, "a state is pushed first");
        let start = self.row[last - 1];
        assert!(
            self.choice.len() == start || *self.choice.last().expect("a pair") < choice,
            "choices in increasing order"
        );
        self.choice.push(choice);
        self.cost.push(step.cost);
        self.discount.push(step.discount);
        for &(t, p) in successors {
            self.target
                .push(u32::try_from(t).expect("a state index below u32::MAX"));
            self.probability.push(p);
        }
        self.first.push(self.target.len());
        self.row[last] += 1;
    }

    /// The pairs of `state`.
    fn pairs(&self, state: usize) -> std::ops::Range<usize> {
        self.row[state]..self.row[state + 1]
    }

    /// The best choice at `state` and its value, successors read through `value`.
    fn best(&self, state: usize, value: impl Fn(usize) -> f64) -> (f64, u32) {
        let mut best = (self.objective.infeasible(), NO_CHOICE);
        for i in self.pairs(state) {
            let range = self.first[i]..self.first[i + 1];
            let succ = self.target[range.clone()]
                .iter()
                .zip(&self.probability[range]);
            let c = self.choice[i];
            let acc = if self.renormalized[c as usize] {
                renormalized_mean(
                    succ.map(|(&t, &p)| (p, value(t as usize))),
                    self.objective.infeasible(),
                )
            } else {
                let mut acc = 0.0;
                for (&t, &p) in succ {
                    if p != 0.0 {
                        acc += p * value(t as usize);
                    }
                }
                acc
            };
            let q = self.cost[i] + self.discount[i] * acc;
            if best.1 == NO_CHOICE || self.objective.better(q, best.0) {
                best = (q, c);
            }
        }
        best
    }
}

impl Model for PlanningModel {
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
        let Some(i) = self.pairs(state).find(|&i| self.choice[i] == choice) else {
            return Ok(None);
        };
        let range = self.first[i]..self.first[i + 1];
        out.extend(
            self.target[range.clone()]
                .iter()
                .zip(&self.probability[range])
                .map(|(&t, &p)| (t as usize, p)),
        );
        Ok(Some(Step {
            cost: self.cost[i],
            discount: self.discount[i],
        }))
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
        let mut residual = 0.0f64;
        let held = self.held;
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
                let values = &*values;
                self.best(s, |t| {
                    if in_place && t.wrapping_sub(first) < len {
                        values[t - first]
                    } else {
                        read[t]
                    }
                })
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
            Some(name) => name.clone(),
            None => format!("choice {choice}"),
        }
    }

    fn state_name(&self, state: usize) -> String {
        let n = self.layout.num_states as usize;
        match state.checked_sub(n) {
            None => self.layout.state_name(state as u64),
            Some(j) => match self.running.get(j) {
                Some(&(u, b)) => format!(
                    "{} running `{}`",
                    self.layout.state_name(u as u64),
                    self.choice_name(b)
                ),
                None => format!("state {state}"),
            },
        }
    }
}
