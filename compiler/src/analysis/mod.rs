//! Analyses of the checked model before it is lowered.
//!
//! [`graph`] (the mode graph: reachability, Zeno cycles, DOT), [`dynamics`] (the numeric
//! flows, integrators and jumps at real points, and the check that a flow step leaps over a
//! jump set, which lowering reports and `simulate` integrates with), [`interval`] (interval
//! arithmetic over the state box, shared by the Zeno check, the time step and the law-range
//! warning), [`chains`] (the jump sequences that can follow a flow step, and the time step)
//! and [`estimate`] (the discretized size, refused before allocation); [`lqr`] (the laws of
//! `lqr` behaviors: the flow linearized by [`derivative`], the gain by [`riccati`]).
//! Input: a [`crate::model::Model`]. Output: diagnostics, bounds and the size estimate.
//! Invariant: nothing here allocates in proportion to the state space (the leap check samples
//! at most `dynamics::LEAP_BUDGET` fine steps).

pub mod chains;
pub mod derivative;
pub mod dynamics;
pub mod estimate;
pub mod graph;
pub mod interval;
pub mod lqr;
pub mod riccati;
