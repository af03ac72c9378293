//! The solver runtime of hybridc: value, policy and interval iteration, linear programming
//! and fast marching over a kernel interface.
//!
//! Input: a discretized (semi-)Markov decision problem behind the [`Model`] trait (compiled by
//! `hybridc-compiler` into JIT kernels, hand-written such as [`reference::SlipGrid`], or
//! tabulated as [`explicit::ExplicitModel`]) and [`SolveOptions`].
//!
//! Output: a [`Solution`] (optimal value and policy of every state, bounds when interval
//! iteration ran, iteration counts and the final residual) or a [`SolveError`] whose `Display`
//! is a user-level message naming states and choices with [`Model::state_name`] and
//! [`Model::choice_name`].
//!
//! Invariants:
//! - results are bit-identical for every thread count: states are cut into fixed blocks of
//!   [`SolveOptions::block_size`] states, and a block reads other blocks only from a snapshot
//!   taken at the start of the sweep;
//! - a returned value is never NaN: a NaN produced by the model is reported as an error naming
//!   the state;
//! - in a model where some step is undiscounted, a state from which no policy reaches a target
//!   with probability 1 (counting discounted steps as leaving with probability `1 - discount`)
//!   gets [`Objective::infeasible`] and [`NO_CHOICE`];
//! - interval iteration only returns bounds it has proven to be a sub- and a super-solution
//!   (up to floating-point rounding in the Bellman operator itself).
//!
//! Entry point: [`solve()`]. The method docs, the semantics and the convergence and divergence
//! rules are in [`mod@solve`].
//!
//! ```
//! use hybridc_runtime::reference::SlipGrid;
//! use hybridc_runtime::{Method, SolveOptions, solve};
//!
//! let grid = SlipGrid { n: 4 };
//! let options = SolveOptions { method: Method::IntervalIteration, ..SolveOptions::default() };
//! let solution = solve(&grid, &options).expect("the grid is solvable");
//! let (lower, upper) = (solution.lower.unwrap(), solution.upper.unwrap());
//! assert!(lower[0] <= solution.values[0] && solution.values[0] <= upper[0]);
//! assert_eq!(solution.values[15], 0.0); // The target (3, 3).
//! ```

#![forbid(unsafe_code)]

pub mod error_bound;
pub mod explicit;
pub mod fast_marching;
pub mod feasible;
pub mod linear_program;
pub mod model;
pub mod num;
pub mod reference;
pub mod solve;

mod end_components;
mod graph;
mod interval;
mod order;
mod pi;
mod policy;
mod sweep;
mod vi;

pub use model::*;
pub use solve::{
    MAX_THREADS, Method, Phase, Progress, ProgressCallback, Solution, SolveError, SolveOptions,
    Sweep, solve,
};

/// Relative change between an old and a new value, as [`Model::update_block`] defines it:
/// `|new - old| / max(|new|, 1)`, 0 when equal (equal infinities included), and infinite when
/// exactly one of them is infinite or either is NaN.
pub fn relative_change(new: f64, old: f64) -> f64 {
    if new == old {
        0.0
    } else if new.is_finite() && old.is_finite() {
        (new - old).abs() / new.abs().max(1.0)
    } else {
        f64::INFINITY
    }
}
