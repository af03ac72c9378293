//! One parallel, deterministic sweep of [`crate::Model::update_block`] over fixed blocks.
//!
//! Input: the current values and policy, a snapshot buffer, the sweep kind. Output: the values
//! and policy after one sweep and its residual, or the first error in state order.
//!
//! Invariants: blocks are `block_size` states wide whatever the thread count; a block reads
//! other blocks only from the snapshot `read`, taken before any block is updated, so the
//! result does not depend on scheduling. After `update_block` returns, each block is checked
//! (NaN, divergence), infeasible states are reset to the infeasible value with
//! [`NO_CHOICE`], and an optional clamp keeps bounds monotone.

use rayon::prelude::*;

use crate::model::{NO_CHOICE, Objective};
pub(crate) use crate::order::Order;
use crate::order::Schedule;
use crate::relative_change;
use crate::solve::{Ctx, SolveError, VALUE_LIMIT};

/// Keeps a bound monotone across a sweep (interval iteration), against rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Clamp {
    /// No clamp (value iteration).
    None,
    /// A lower bound: never decreases.
    NoDecrease,
    /// An upper bound: never increases.
    NoIncrease,
}

/// Sweeps a model's values, holding the infeasible states fixed.
pub(crate) struct Sweeper<'a> {
    ctx: &'a Ctx<'a>,
    feasible: Option<&'a [bool]>,
    block_has_infeasible: Vec<bool>,
    infeasible_value: f64,
    schedule: Schedule,
}

/// The error for a value that diverged (too large, or infinite of the wrong sign).
pub(crate) fn diverged(ctx: &Ctx<'_>, s: usize, v: f64, sweeps: u64) -> SolveError {
    let reward = match ctx.objective {
        Objective::Minimize => "a loop with negative cost",
        Objective::Maximize => "a loop with positive reward",
    };
    SolveError::Diverged {
        state: s,
        message: format!(
            "the value at {} reached {} after {sweeps} sweeps, beyond the limit {VALUE_LIMIT:e}: \
             {reward} can be repeated forever, or the model has no discount (or its values \
             are truly that large: measure its costs in larger units)",
            ctx.state(s),
            crate::num::scientific(v)
        ),
    }
}

/// The error for a NaN value.
pub(crate) fn not_a_number(ctx: &Ctx<'_>, s: usize, sweeps: u64) -> SolveError {
    SolveError::NotANumber {
        state: s,
        message: format!(
            "the model computed NaN (not a number) as the value of {} in sweep {sweeps}; \
             look for 0/0, inf - inf or 0 * inf in its costs, probabilities or dynamics there",
            ctx.state(s)
        ),
    }
}

/// Checks one new value: NaN, wrong-sign infinity and [`VALUE_LIMIT`].
pub(crate) fn check_value(ctx: &Ctx<'_>, s: usize, v: f64, sweeps: u64) -> Result<(), SolveError> {
    if v.is_nan() {
        return Err(not_a_number(ctx, s, sweeps));
    }
    let bad_infinity = v.is_infinite() && v != ctx.objective.infeasible();
    if bad_infinity || (v.is_finite() && v.abs() > VALUE_LIMIT) {
        return Err(diverged(ctx, s, v, sweeps));
    }
    Ok(())
}

impl<'a> Sweeper<'a> {
    /// A sweeper; `feasible` (when given) marks the states that are not held infeasible.
    pub fn new(ctx: &'a Ctx<'a>, feasible: Option<&'a [bool]>) -> Self {
        let block_has_infeasible = match feasible {
            Some(f) => f
                .chunks(ctx.block_size)
                .map(|c| c.iter().any(|&ok| !ok))
                .collect(),
            None => vec![false; ctx.blocks()],
        };
        Sweeper {
            ctx,
            feasible,
            block_has_infeasible,
            infeasible_value: ctx.objective.infeasible(),
            schedule: Schedule::new(ctx),
        }
    }

    /// The order of Gauss-Seidel sweep `k` (from 0): see [`crate::order`].
    pub fn order(&self, k: u64) -> Order {
        self.schedule.order(k)
    }

    /// Aims the following sweeps' orders at the flow of `policy` towards better `values`
    /// (see [`crate::order`]).
    pub fn aim(&self, policy: &[u32], values: &[f64]) -> Result<(), SolveError> {
        self.schedule.aim(self.ctx, policy, values)
    }

    /// One sweep; `sweeps` (from 1) numbers it in messages. Returns the residual over the
    /// feasible states.
    #[allow(clippy::too_many_arguments)]
    pub fn sweep(
        &self,
        values: &mut [f64],
        policy: &mut [u32],
        read: &mut [f64],
        in_place: bool,
        order: Order,
        clamp: Clamp,
        sweeps: u64,
    ) -> Result<f64, SolveError> {
        let ctx = self.ctx;
        let bs = ctx.block_size;
        read.par_chunks_mut(bs)
            .zip(values.par_chunks(bs))
            .for_each(|(r, v)| r.copy_from_slice(v));
        let read: &[f64] = read;
        let results: Vec<Result<f64, SolveError>> = values
            .par_chunks_mut(bs)
            .zip(policy.par_chunks_mut(bs))
            .enumerate()
            .map(|(b, (vals, pol))| {
                self.update_one_block(b, read, vals, pol, in_place, order, clamp, sweeps)
            })
            .collect();
        let mut residual = 0.0f64;
        for r in results {
            residual = residual.max(r?);
        }
        Ok(residual)
    }

    /// One Jacobi Bellman step of `read`, block by block, without storing it: `keep(first,
    /// step)` gets each block's new values (the block starting at state `first`) and the
    /// answer is whether it returned `true` for every block. Where `policy` is given, the
    /// step's choices are written to it. The update, the infeasible reset and the value checks
    /// are those of [`Sweeper::sweep`] with `in_place = false`; each thread holds one block of
    /// scratch values, not a vector over all states.
    pub fn step_each_block(
        &self,
        read: &[f64],
        policy: Option<&mut [u32]>,
        keep: impl Fn(usize, &[f64]) -> bool + Sync,
    ) -> Result<bool, SolveError> {
        let bs = self.ctx.block_size;
        let check = |b: usize, scratch: &mut Vec<f64>, pol: &mut [u32]| {
            let first = b * bs;
            scratch.clear();
            scratch.extend_from_slice(&read[first..(first + bs).min(read.len())]);
            let order = Order::Forward;
            self.update_one_block(b, read, scratch, pol, false, order, Clamp::None, 0)?;
            Ok(keep(first, scratch))
        };
        let results: Vec<Result<bool, SolveError>> = match policy {
            Some(policy) => policy
                .par_chunks_mut(bs)
                .enumerate()
                .map_init(Vec::new, |scratch, (b, pol)| check(b, scratch, pol))
                .collect(),
            None => (0..self.ctx.blocks())
                .into_par_iter()
                .map_init(
                    || (Vec::new(), vec![NO_CHOICE; bs]),
                    |(scratch, pol), b| {
                        let len = bs.min(read.len() - b * bs);
                        check(b, scratch, &mut pol[..len])
                    },
                )
                .collect(),
        };
        let mut all = true;
        for r in results {
            all &= r?;
        }
        Ok(all)
    }

    /// Updates block `b` (its values `vals` and choices `pol`, read in `read` for the other
    /// blocks), then resets its infeasible states, checks its values and clamps them; returns
    /// the block's residual.
    #[allow(clippy::too_many_arguments)]
    fn update_one_block(
        &self,
        b: usize,
        read: &[f64],
        vals: &mut [f64],
        pol: &mut [u32],
        in_place: bool,
        order: Order,
        clamp: Clamp,
        sweeps: u64,
    ) -> Result<f64, SolveError> {
        let ctx = self.ctx;
        let first = b * ctx.block_size;
        let r = match order {
            Order::Forward => ctx
                .model
                .update_block(first, read, vals, pol, in_place, true)?,
            Order::Backward => ctx
                .model
                .update_block(first, read, vals, pol, in_place, false)?,
            Order::RowsForward => ctx
                .model
                .update_block_rows(first, read, vals, pol, in_place, true)?,
            Order::RowsBackward => ctx
                .model
                .update_block_rows(first, read, vals, pol, in_place, false)?,
        };
        if self.block_has_infeasible[b] {
            let feasible = self.feasible.unwrap_or(&[]);
            for (i, (v, p)) in vals.iter_mut().zip(pol.iter_mut()).enumerate() {
                if !feasible[first + i] {
                    *v = self.infeasible_value;
                    *p = NO_CHOICE;
                }
            }
        }
        let recompute = r.is_nan() || self.block_has_infeasible[b] || clamp != Clamp::None;
        // Fast path: every value finite and within the limit (vectorizes).
        let all_small = vals.iter().all(|v| v.abs() <= VALUE_LIMIT);
        if all_small && !recompute {
            return Ok(r);
        }
        let mut residual = if recompute { 0.0 } else { r };
        for (i, v) in vals.iter_mut().enumerate() {
            let s = first + i;
            if self.feasible.is_some_and(|f| !f[s]) {
                continue;
            }
            let old = read[s];
            if !all_small {
                check_value(ctx, s, *v, sweeps)?;
            }
            match clamp {
                Clamp::None => {}
                Clamp::NoDecrease => *v = v.max(old),
                Clamp::NoIncrease => *v = v.min(old),
            }
            if recompute {
                residual = residual.max(relative_change(*v, old));
            }
        }
        Ok(residual)
    }
}
