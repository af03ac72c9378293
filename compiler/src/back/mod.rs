//! The stages after lowering that the compiler crate runs: they use the kernel IR (and, for
//! simulation, the checked model's continuous dynamics) rather than produce it.
//!
//! [`behavior`] (exact macro steps of behaviors and the semi-MDP planning model), [`learn`]
//! (TD and Q-learning over a `Stepper`), [`prism`] (the PRISM export for Storm), [`simulate`]
//! (the policy rolled through the true dynamics of [`crate::analysis::dynamics`]), [`shoot`]
//! (switching times and control arcs over a mode sequence, optimized on those dynamics),
//! [`bound`] (certified bounds on the continuous value, from the checked model by interval
//! arithmetic over grid cells).
//! Input: a `KernelIr`, a `Stepper`, the compiled kernel or the checked model, solved values.
//! Output: planning models, learned values, PRISM text, trajectories, optimized trajectories,
//! bounds.

pub mod behavior;
pub mod bound;
pub mod learn;
pub mod prism;
pub mod shoot;
pub mod simulate;
