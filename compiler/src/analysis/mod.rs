//! Analyses of the checked model before it is lowered.
//!
//! [`graph`] (the mode graph: reachability, Zeno cycles, DOT), [`interval`] (interval
//! arithmetic over the state box, shared by the Zeno check, the time step and the law-range
//! warning) and [`estimate`] (the discretized size, refused before allocation).
//! Input: a [`crate::model::Model`]. Output: diagnostics, bounds and the size estimate.
//! Invariant: nothing here allocates in proportion to the state space.

pub mod estimate;
pub mod graph;
pub mod interval;
