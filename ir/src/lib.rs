//! The kernel IR layer of hybridc, between the compiler's front end and its back ends.
//!
//! - [`expr`]: typed expressions in two spaces, the checked model's ([`expr::TExpr`], over
//!   variable values) and the kernel IR's ([`expr::GExpr`], over grid coordinates);
//! - [`build`]: constructors of expressions;
//! - [`ops`], [`eval`], [`span`]: the operators, their one semantics on values, source spans;
//! - [`kernel`]: the discretized model ([`kernel::KernelIr`]) that lowering builds;
//! - [`interp`]: its reference interpreter (the oracle of the JIT, the explainer of failures);
//! - [`num`]: how values and grid coordinates are written (readable or full precision);
//! - [`stepper`]: the one-step interface behaviors and learning drive;
//! - [`print`](mod@print): its text form.
//!
//! Depends on `hybridc-runtime` only for the `Model` trait the interpreter implements; knows
//! nothing of parsing, checking or cranelift.

#![forbid(unsafe_code)]

pub mod build;
pub mod eval;
pub mod expr;
pub mod interp;
pub mod kernel;
pub mod num;
pub mod ops;
pub mod print;
pub mod span;
pub mod stepper;
