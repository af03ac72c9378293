//! The planning model over behaviors as compressed rows: every allowed (state, choice) pair
//! with its cost, discount and successors, in flat arrays (CSR) rather than one slot per
//! (state, choice) and a `(usize, f64)` per successor.
//!
//! Input: states appended in increasing order ([`PlanningModel::push_state`]), each with its
//! choices in increasing choice order ([`PlanningModel::push_choice`]); the kernel's states
//! first (named by the layout), then the running states of behaviors planned step by step
//! (named after their kernel state and behavior). Output: a `runtime::Model`.
//!
//! Layout: a pair is its successor states (`u32`s) and the index of its *shape*, the choice,
//! cost, discount and successor probabilities it shares with every equal pair (a behavior's
//! step from most states of a grid is the same shape, so the table of shapes stays small and
//! in cache; a sweep reads 4 bytes per pair and per successor instead of 28 and 12).
//! Memory: per state 8 bytes (its first pair and first successor) and 16 (target value,
//! read only for states without pairs); per pair 4 (shape) plus, where its shape is new, 32
//! (choice, cost, discount, first probability and count; while the model is built, an entry
//! of about 20 more in the index of shapes by their bits); per successor 4, plus 8 (an `f64`
//! probability, never an `f32`) where the shape is new. Names are made on demand from the
//! layout.
//!
//! Invariants: the same arithmetic as `runtime::explicit::ExplicitModel` (`q = cost +
//! discount * sum p V(s')` summed from 0 in the order given, zero-probability successors
//! skipped, a renormalized choice read with `renormalized_mean`, ties to the lowest choice,
//! states held infeasible left so), so the two give bit-identical sweeps on the same pairs;
//! shapes are equal only where their bits are; a target has no pairs.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};

use hybridc_ir::kernel::Layout;
use hybridc_runtime::{
    Model, ModelError, NO_CHOICE, Objective, Step, relative_change, renormalized_mean,
};

/// The choice, cost, discount and probabilities of a pair, shared by equal pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Shape {
    choice: u32,
    cost: f64,
    discount: f64,
    /// The first of its probabilities in `PlanningModel::probability`.
    first: u32,
    /// How many successors it has.
    len: u32,
}

/// A planning model in compressed rows; see the module docs.
#[derive(Clone, Debug)]
pub struct PlanningModel {
    objective: Objective,
    num_choices: usize,
    layout: Layout,
    terminal: Vec<Option<f64>>,
    /// Per state, its first pair and first successor (one more entry at the end).
    row: Vec<(u32, u32)>,
    /// Per pair, its shape.
    pair: Vec<u32>,
    /// Per successor, its state.
    target: Vec<u32>,
    shapes: Vec<Shape>,
    /// Per shape's successor, its probability.
    probability: Vec<f64>,
    /// While the model is built: a shape per hash of a shape's bits (the last one with that
    /// hash), and per choice the last shape it used.
    shape_of: HashMap<u64, u32>,
    last_shape: Vec<u32>,
    /// Per running state (from the layout's last state on): its kernel state and the
    /// behavior's choice.
    running: Vec<(u32, u32)>,
    choice_names: Vec<String>,
    renormalized: Vec<bool>,
    /// Whether some choice is renormalized (the runtime then holds infeasible states).
    held: bool,
}

/// A table index as a `u32`.
///
/// # Panics
///
/// Past `u32::MAX` (the size estimate refuses such tables first).
fn index(i: usize) -> u32 {
    u32::try_from(i).expect("a planning table index below u32::MAX")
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
            row: vec![(0, 0)],
            pair: Vec::new(),
            target: Vec::new(),
            shapes: Vec::new(),
            probability: Vec::new(),
            shape_of: HashMap::new(),
            last_shape: vec![u32::MAX; choice_names.len()],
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
    /// If no state was pushed, it is a target, the choice is out of range or not above the
    /// state's last, or the table outgrows `u32` indices.
    pub fn push_choice(&mut self, choice: u32, step: Step, successors: &[(usize, f64)]) {
        assert!((choice as usize) < self.num_choices, "choice {choice}");
        let last = self.row.len() - 1;
        assert!(last > 0, "a state is pushed first");
        assert!(self.terminal[last - 1].is_none(), "a target has no choices");
        let start = self.row[last - 1].0 as usize;
        assert!(
            self.pair.len() == start || self.shape(self.pair.len() - 1).choice < choice,
            "choices in increasing order"
        );
        let shape = self.shape_for(choice, step, successors);
        self.pair.push(shape);
        for &(t, _) in successors {
            self.target.push(index(t));
        }
        self.row[last] = (index(self.pair.len()), index(self.target.len()));
    }

    /// The shape of a new pair: the choice's last one where it is equal, else the one with
    /// the same bits, else a new one.
    fn shape_for(&mut self, choice: u32, step: Step, successors: &[(usize, f64)]) -> u32 {
        let same = |m: &Self, id: u32| {
            let sh = m.shapes[id as usize];
            let probs = &m.probability[sh.first as usize..][..sh.len as usize];
            sh.cost.to_bits() == step.cost.to_bits()
                && sh.discount.to_bits() == step.discount.to_bits()
                && probs.len() == successors.len()
                && probs
                    .iter()
                    .zip(successors)
                    .all(|(p, s)| p.to_bits() == s.1.to_bits())
        };
        let last = self.last_shape[choice as usize];
        if last != u32::MAX && same(self, last) {
            return last;
        }
        let mut hasher = std::hash::DefaultHasher::new();
        (choice, step.cost.to_bits(), step.discount.to_bits()).hash(&mut hasher);
        successors
            .iter()
            .for_each(|s| s.1.to_bits().hash(&mut hasher));
        let key = hasher.finish();
        let id = match self.shape_of.get(&key) {
            Some(&id) if self.shapes[id as usize].choice == choice && same(self, id) => id,
            _ => {
                let id = index(self.shapes.len());
                self.shapes.push(Shape {
                    choice,
                    cost: step.cost,
                    discount: step.discount,
                    first: index(self.probability.len()),
                    len: index(successors.len()),
                });
                self.probability.extend(successors.iter().map(|s| s.1));
                self.shape_of.insert(key, id);
                id
            }
        };
        self.last_shape[choice as usize] = id;
        id
    }

    /// Frees the index of shapes by their bits, once every pair is pushed (pairs pushed
    /// after it share a shape only with their choice's last one).
    pub fn finish(&mut self) {
        self.shape_of = HashMap::new();
    }

    /// The shape of pair `i`.
    fn shape(&self, i: usize) -> Shape {
        self.shapes[self.pair[i] as usize]
    }

    /// The pairs of `state`, each with its shape and successor states.
    fn pairs(&self, state: usize) -> impl Iterator<Item = (Shape, &[u32])> + '_ {
        let (a, mut k) = self.row[state];
        let b = self.row[state + 1].0;
        self.pair[a as usize..b as usize].iter().map(move |&id| {
            let sh = self.shapes[id as usize];
            let targets = &self.target[k as usize..][..sh.len as usize];
            k += sh.len;
            (sh, targets)
        })
    }

    /// The best choice at `state` and its value, successors read through `value`.
    #[inline(always)]
    fn best(&self, state: usize, value: impl Fn(usize) -> f64) -> (f64, u32) {
        let (a, k) = self.row[state];
        let b = self.row[state + 1].0;
        let mut k = k as usize;
        let (mut best, mut best_choice) = (self.objective.infeasible(), NO_CHOICE);
        for &id in &self.pair[a as usize..b as usize] {
            let sh = &self.shapes[id as usize];
            let n = sh.len as usize;
            let targets = &self.target[k..k + n];
            let probs = &self.probability[sh.first as usize..sh.first as usize + n];
            k += n;
            let acc = if self.held && self.renormalized[sh.choice as usize] {
                renormalized_mean(
                    probs
                        .iter()
                        .zip(targets)
                        .map(|(&p, &t)| (p, value(t as usize))),
                    self.objective.infeasible(),
                )
            } else {
                let mut acc = 0.0;
                for (&p, &t) in probs.iter().zip(targets) {
                    if p != 0.0 {
                        acc += p * value(t as usize);
                    }
                }
                acc
            };
            let q = sh.cost + sh.discount * acc;
            // Selects without a branch: which choice is best varies from state to state.
            let take = best_choice == NO_CHOICE || self.objective.better(q, best);
            best = if take { q } else { best };
            best_choice = if take { sh.choice } else { best_choice };
        }
        (best, best_choice)
    }
}

impl PlanningModel {
    /// Updates state `first + i` of the block `values` (and `policy`): returns its new value
    /// and its old one.
    #[inline(always)]
    fn update_one(
        &self,
        first: usize,
        i: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
    ) -> (f64, f64) {
        let len = values.len();
        let s = first + i;
        let old = values[i];
        let (new, best) = if self.row[s].0 == self.row[s + 1].0 {
            // Without pairs: a target keeps its value, any other state is infeasible.
            let value = self.terminal[s].unwrap_or(self.objective.infeasible());
            (value, NO_CHOICE)
        } else if self.held && read[s] == self.objective.infeasible() {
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
        (new, old)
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
        let Some((sh, targets)) = self.pairs(state).find(|(sh, _)| sh.choice == choice) else {
            return Ok(None);
        };
        let probs = &self.probability[sh.first as usize..][..targets.len()];
        out.extend(targets.iter().zip(probs).map(|(&t, &p)| (t as usize, p)));
        Ok(Some(Step {
            cost: sh.cost,
            discount: sh.discount,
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
        for step in 0..len {
            let i = if forward { step } else { len - 1 - step };
            let (new, old) = self.update_one(first, i, read, values, policy, in_place);
            // Divides only where the change may exceed the largest so far, with a margin
            // above the product's rounding: the same maximum, without a division per state.
            // (A NaN change or bound is not below it, so it is divided.)
            let change = (new - old).abs();
            let below = change <= residual * new.abs().max(1.0) * (1.0 - 1e-12);
            if !below {
                residual = residual.max(relative_change(new, old));
            }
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
