//! The kernel interface: what a compiled (or hand-written, or interpreted) model offers the solvers.
//!
//! Input: nothing; this module only defines the [`Model`] trait and its small data types.
//! Invariants every implementation keeps:
//! - states are `0..num_states()`, choices are `0..num_choices()` (the same list at every state;
//!   a choice may be *not allowed* at a state);
//! - at a target state the value is its terminal term and no choice is taken;
//! - [`Model::update_block`] and [`Model::successors`] describe the same Bellman equation:
//!   for a non-target state `s`, `new(s) = best over allowed c of cost(s,c) + discount(s,c) *
//!   sum p(s'|s,c) V(s')`, where "best" is min under [`Objective::Minimize`] and max under
//!   [`Objective::Maximize`]; a state with no allowed choice gets `+inf` (`-inf` when maximizing)
//!   and policy [`NO_CHOICE`];
//! - a choice for which [`Model::renormalized`] is true (an interpolated step: its successors
//!   are the corners of an interpolation) is read through [`within_feasible`]: its successors
//!   that are infeasible (value `+inf` when minimizing, `-inf` when maximizing) are dropped
//!   and the rest renormalized, and the choice is not allowed where none is left. Which
//!   states are feasible is decided beforehand, by [`crate::feasible`].

use std::fmt;

/// Restricts the successors `succ` of a renormalized choice to the states where `feasible`
/// holds, renormalizing their probabilities to sum to 1; returns whether some feasible one has
/// a positive probability (when none has, the choice is not allowed and `succ` is left as it
/// was). Where every positive successor is feasible the list is left untouched (not divided by
/// a sum that rounds to 1), so that a model without infeasible states gives bit-identical
/// values.
///
/// This is how an interpolated step reads the state-constrained feasible set (which
/// [`crate::feasible`] computes): its value is interpolated from the feasible corners only.
pub fn within_feasible(succ: &mut Vec<(usize, f64)>, feasible: impl Fn(usize) -> bool) -> bool {
    let mut kept = 0.0;
    let mut all = true;
    for &(t, p) in succ.iter() {
        if p > 0.0 {
            if feasible(t) {
                kept += p;
            } else {
                all = false;
            }
        }
    }
    if all {
        return true;
    }
    if kept <= 0.0 {
        return false;
    }
    succ.retain(|&(t, p)| p > 0.0 && feasible(t));
    for e in succ.iter_mut() {
        e.1 /= kept;
    }
    true
}

/// The Q-value at state `s` of a choice with cost `cost`, discount `beta` and successors
/// `succ` (state, probability), its branches back to `s` (probability `stay`) solved for
/// exactly: `(cost + beta * acc) / (1 - beta * stay)`, `acc` summing the branches that leave,
/// where `beta * stay < 1` (the fixed point of `q = cost + beta * (acc + stay * q)`, which one
/// Gauss-Seidel update with the old `V(s)` would only approach). Where `beta * stay` is 1 (an
/// undiscounted choice that only stays) that equation has no solution when the loop pays
/// against the objective (a positive cost minimized, a negative reward maximized): the choice
/// is then worth `infeasible`, as it is at the fixed point, however low `V(s)` is now;
/// otherwise it is the plain `(cost + beta * acc) + beta * stay * V(s)`. The compiled kernel computes
/// the same in the same order (`choice_q` in the JIT); the proofs of convergence hold for it
/// (`error_bound`).
pub fn stay_solved(
    s: usize,
    step: Step,
    infeasible: f64,
    succ: impl Iterator<Item = (usize, f64)>,
    value: impl Fn(usize) -> f64,
) -> f64 {
    let Step {
        cost,
        discount: beta,
    } = step;
    // The sum starts from its first term, as in the compiled kernel.
    let mut acc: Option<f64> = None;
    let mut stay = 0.0;
    for (t, p) in succ {
        if t == s {
            stay += p;
            continue;
        }
        // A zero-probability branch contributes nothing (not 0 * inf).
        let term = if p == 0.0 { 0.0 } else { p * value(t) };
        acc = Some(acc.map_or(term, |a| a + term));
    }
    let rest = discounted(cost, beta, acc.unwrap_or(0.0));
    let keep = beta * stay;
    if stay == 0.0 || keep < 1.0 {
        rest / (1.0 - keep)
    } else if rest * infeasible > 0.0 {
        infeasible
    } else {
        rest + keep * value(s)
    }
}

/// `cost + beta * acc`; a discount of 1 is left out (multiplying by it is exact).
pub fn discounted(cost: f64, beta: f64, acc: f64) -> f64 {
    cost + if beta == 1.0 { acc } else { beta * acc }
}

/// The expected value `sum p V(s')` of a renormalized choice's successors under
/// [`within_feasible`]'s rule, with `infeasible` the objective's infeasible value: the
/// feasible (finite-valued) corners' interpolation, renormalized, or `infeasible` where no
/// corner with a positive weight is feasible.
pub fn renormalized_mean(succ: impl Iterator<Item = (f64, f64)>, infeasible: f64) -> f64 {
    let (mut num, mut den, mut all) = (0.0, 0.0, true);
    for (p, v) in succ {
        if p == 0.0 {
            continue;
        }
        if v.is_finite() {
            num += p * v;
            den += p;
        } else {
            all = false;
        }
    }
    if all {
        num
    } else if den > 0.0 {
        num / den
    } else {
        infeasible
    }
}

/// Policy entry of a state where no choice is taken (target, or nothing allowed).
pub const NO_CHOICE: u32 = u32::MAX;

/// Whether the solver minimizes cost or maximizes reward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Objective {
    /// `objective minimize cost`: best is the smallest value.
    Minimize,
    /// `objective maximize reward`: best is the largest value.
    Maximize,
}

impl Objective {
    /// The value of a state with no feasible choice.
    pub fn infeasible(self) -> f64 {
        match self {
            Objective::Minimize => f64::INFINITY,
            Objective::Maximize => f64::NEG_INFINITY,
        }
    }

    /// True when `a` is strictly better than `b` under this objective.
    pub fn better(self, a: f64, b: f64) -> bool {
        match self {
            Objective::Minimize => a < b,
            Objective::Maximize => a > b,
        }
    }
}

/// The immediate part of one allowed (state, choice) pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Cost (or reward, when maximizing) paid for taking the choice.
    pub cost: f64,
    /// Factor applied to the expected value of the successors (1 when undiscounted).
    pub discount: f64,
}

/// A run-time failure inside a model's code, located at a state (and choice, when known).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelError {
    /// The state where the failure happened.
    pub state: usize,
    /// The choice being evaluated, if the failure belongs to one.
    pub choice: Option<u32>,
    /// What went wrong, in the model's own words (the model formats state and expression).
    pub message: String,
    /// Where known, the byte range `(start, end)` of the model's source text that the
    /// failing expression came from, for a diagnostic that points at it.
    pub source: Option<(usize, usize)>,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ModelError {}

/// A discretized (semi-)Markov decision problem, evaluated matrix-free.
///
/// Implementations must be `Sync`: the solvers call [`Model::update_block`] from several
/// threads at once on disjoint blocks.
pub trait Model: Sync {
    /// Number of states; states are `0..num_states()`.
    fn num_states(&self) -> usize;

    /// Number of choices; choices are `0..num_choices()`.
    fn num_choices(&self) -> usize;

    /// Minimize cost or maximize reward.
    fn objective(&self) -> Objective;

    /// The terminal value of `state` when it is a target state, else `None`.
    fn terminal(&self, state: usize) -> Option<f64>;

    /// Successors of `(state, choice)`: clears `out` and pushes `(successor, probability)`
    /// pairs (probabilities sum to 1; a successor may appear more than once). Returns
    /// `Ok(None)` when the choice is not allowed at the state or the state is a target.
    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError>;

    /// One Bellman update of the states `first .. first + values.len()`.
    ///
    /// `read` holds the value of every state (length `num_states()`); `values` and `policy`
    /// are this block's slices of the output (same length). On entry `values` holds the
    /// block's previous values. When `in_place` is true, a successor inside the block is read
    /// from `values` (already updated states of this block: Gauss-Seidel within the block) and
    /// the block's states are updated in increasing order when `forward` is true, decreasing
    /// otherwise; when `in_place` is false every successor is read from `read` (Jacobi).
    /// Writes each state's new value and best choice ([`NO_CHOICE`] at targets and where
    /// nothing is allowed; ties go to the lowest choice index). Returns the largest relative
    /// change `|new - old| / max(|new|, 1)` over the block (0 where new equals old,
    /// including equal infinities).
    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError>;

    /// The length of a row: the number of values of the fastest-varying coordinate of the
    /// state index (1, the default, when the model has no such structure). Blocks made of
    /// whole rows can then be swept in the two mixed orders of
    /// [`Model::update_block_rows`].
    fn row_len(&self) -> usize {
        1
    }

    /// Like [`Model::update_block`] in place or not, but visiting the block's rows in
    /// increasing order when `rows_forward` is true (decreasing otherwise) and the states of
    /// each row in the opposite order: the two sweep orders that, with the two of
    /// `update_block`, make the four of a fast-sweeping method on a 2-D grid. The caller
    /// passes blocks of whole rows (`first` and the length multiples of [`Model::row_len`]).
    /// The default sweeps the block in the order of `rows_forward` (any order converges to
    /// the same values; this one only propagates them sooner).
    fn update_block_rows(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        rows_forward: bool,
    ) -> Result<f64, ModelError> {
        self.update_block(first, read, values, policy, in_place, rows_forward)
    }

    /// Whether `choice` is an interpolated step whose successors are read through
    /// [`within_feasible`] (and whose [`Model::update_block`] uses [`renormalized_mean`]).
    /// The default, `false`, takes the successors as they are. A model with such a choice
    /// must also leave a state whose value in `read` is the infeasible value unchanged in
    /// [`Model::update_block`] (infeasible, [`NO_CHOICE`]): the runtime holds those states
    /// outside the feasible set, and a value computed for one in place would make it look
    /// feasible to the states updated after it.
    fn renormalized(&self, choice: u32) -> bool {
        let _ = choice;
        false
    }

    /// A compiled form of this model's stay-probability model (see [`crate::feasible`]), used
    /// to find the feasible set when some choice is [`Model::renormalized`]; the default,
    /// `None`, evaluates it through [`Model::successors`]
    /// ([`crate::feasible::StayProbability`]).
    fn stay_probability(&self) -> Option<&dyn Model> {
        None
    }

    /// The display name of a choice (for messages), e.g. `up` or `switch:to_on`.
    fn choice_name(&self, choice: u32) -> String {
        format!("choice {choice}")
    }

    /// The display name of a state (for messages), e.g. `(x=3, z=2)`.
    fn state_name(&self, state: usize) -> String {
        format!("state {state}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feasible_corners_are_renormalized_where_there_is_one() {
        let feasible = |t: usize| t != 2;
        let mut succ = vec![(1, 0.25), (2, 0.25), (3, 0.5)];
        assert!(within_feasible(&mut succ, feasible));
        assert_eq!(succ, vec![(1, 1.0 / 3.0), (3, 2.0 / 3.0)]);
        let mut short = vec![(1, 0.25), (2, 0.75)];
        assert!(within_feasible(&mut short, feasible));
        assert_eq!(short, vec![(1, 1.0)]);
        let mut none = vec![(2, 1.0), (1, 0.0)];
        assert!(!within_feasible(&mut none, feasible));
        assert_eq!(none, vec![(2, 1.0), (1, 0.0)]);
        // A zero-weight infeasible corner changes nothing.
        let mut zero = vec![(1, 1.0), (2, 0.0)];
        assert!(within_feasible(&mut zero, feasible));
        assert_eq!(zero, vec![(1, 1.0), (2, 0.0)]);
    }

    #[test]
    fn the_renormalized_mean_drops_infinite_corners() {
        let inf = f64::INFINITY;
        let mean = |s: &[(f64, f64)]| renormalized_mean(s.iter().copied(), inf);
        assert_eq!(mean(&[(0.25, 4.0), (0.75, 8.0)]), 7.0);
        assert_eq!(mean(&[(0.25, 4.0), (0.25, inf), (0.5, 10.0)]), 8.0);
        assert_eq!(mean(&[(0.4, 4.0), (0.6, inf)]), 4.0);
        assert_eq!(mean(&[(1.0, inf), (0.0, 4.0)]), inf);
        assert_eq!(mean(&[(1.0, 4.0), (0.0, inf)]), 4.0);
        assert_eq!(
            renormalized_mean([(0.5, -inf), (0.5, 2.0)].into_iter(), -inf),
            2.0
        );
    }
}
