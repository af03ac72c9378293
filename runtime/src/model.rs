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
//!   and policy [`NO_CHOICE`].

use std::fmt;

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

    /// The display name of a choice (for messages), e.g. `up` or `switch:to_on`.
    fn choice_name(&self, choice: u32) -> String {
        format!("choice {choice}")
    }

    /// The display name of a state (for messages), e.g. `(x=3, z=2)`.
    fn state_name(&self, state: usize) -> String {
        format!("state {state}")
    }
}
