//! The order in which Gauss-Seidel sweeps visit each block's states, aimed at the flow of the
//! greedy policy.
//!
//! Input: the context (the model's row structure, the block size), and, once some sweeps have
//! run, the greedy policy. Output: the [`Order`] of each sweep.
//!
//! Until a policy is measured ([`Schedule::aim`]), sweeps cycle through every order (forward
//! and backward in turn; where every block is made of whole rows of more than one state, the
//! four orders of a fast-sweeping method). A Gauss-Seidel sweep reads fresh values from the
//! states it has already visited, so it gains most when it visits a state after the states
//! its chosen step moves to: a policy whose probability mass mostly moves to higher indices
//! is best swept backward. [`Schedule::aim`] weighs, under the greedy policy, the probability
//! that moves to a higher and to a lower index, separately for the row and (between states
//! of one row) for the position in the row; where one way carries at least [`LEAN`] times
//! the other, sweeps keep to the matching direction along that axis, otherwise both
//! directions stay in turn. On the slip grid (every move towards the far corner but for
//! slips) this leaves the backward order alone: 396 sweeps at N = 1000 against 637 in the
//! four orders. Where the flow goes every way (the double integrator's), the cycle of four
//! stays as it was.
//!
//! Invariants: the order of sweep `k` depends only on `k`, the model and the policies
//! measured, which are the same for every thread count (the flow is summed block by block
//! in block order), so results stay bit-identical for every thread count. The order never
//! changes what a converged value is, only how many sweeps reach it.

use std::sync::atomic::{AtomicU8, Ordering};

use rayon::prelude::*;

use crate::model::{NO_CHOICE, Objective};
use crate::solve::{Ctx, SolveError};

/// The order in which a sweep visits each block's states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Order {
    /// Increasing state index.
    Forward,
    /// Decreasing state index.
    Backward,
    /// Rows increasing, each row's states decreasing.
    RowsForward,
    /// Rows decreasing, each row's states increasing.
    RowsBackward,
}

/// The four orders in the sequence of the default cycle.
const ALL: [Order; 4] = [
    Order::Forward,
    Order::Backward,
    Order::RowsForward,
    Order::RowsBackward,
];

/// How many times the probability moving one way along an axis must exceed the other way's
/// for sweeps to keep to one direction along it.
pub(crate) const LEAN: f64 = 3.0;

impl Order {
    /// Whether the order visits rows (or, without rows, states) in increasing order.
    fn rows_increasing(self) -> bool {
        matches!(self, Order::Forward | Order::RowsForward)
    }

    /// Whether the order visits the states of a row in increasing order.
    fn within_increasing(self) -> bool {
        matches!(self, Order::Forward | Order::RowsBackward)
    }
}

/// Which directions along one axis sweeps use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lean {
    /// The flow goes to higher indices: sweep decreasing only.
    Up,
    /// The flow goes to lower indices: sweep increasing only.
    Down,
    /// Both directions in turn.
    Both,
}

impl Lean {
    /// The lean of an axis whose probability moves `up` to higher and `down` to lower indices.
    fn of(up: f64, down: f64) -> Lean {
        if up > 0.0 && up >= LEAN * down {
            Lean::Up
        } else if down > 0.0 && down >= LEAN * up {
            Lean::Down
        } else {
            Lean::Both
        }
    }

    /// Whether sweeping in increasing order (`true`) or decreasing order fits this lean.
    fn allows(self, increasing: bool) -> bool {
        match self {
            Lean::Up => !increasing,
            Lean::Down => increasing,
            Lean::Both => true,
        }
    }
}

/// The orders of a solve's sweeps: the default cycle until [`Schedule::aim`] measured a
/// policy, then the orders that fit its flow, in turn.
pub(crate) struct Schedule {
    /// Whether blocks are made of whole rows of more than one state (`row` states each).
    rows: Option<usize>,
    /// The orders in use, one bit per entry of [`ALL`] (0: not aimed yet).
    chosen: AtomicU8,
}

impl Schedule {
    /// The schedule of a context, not aimed yet.
    pub fn new(ctx: &Ctx<'_>) -> Schedule {
        let row = ctx.model.row_len();
        let rows = row > 1 && ctx.block_size.is_multiple_of(row) && ctx.n.is_multiple_of(row);
        Schedule {
            rows: rows.then_some(row),
            chosen: AtomicU8::new(0),
        }
    }

    /// The order of sweep `k` (from 0).
    pub fn order(&self, k: u64) -> Order {
        let default = if self.rows.is_some() { 0b1111 } else { 0b0011 };
        let chosen = match self.chosen.load(Ordering::Relaxed) {
            0 => default,
            c => c,
        };
        let turn = (k % u64::from(chosen.count_ones())) as usize;
        let mut orders = (0..4).filter(|i| chosen & (1 << i) != 0).map(|i| ALL[i]);
        orders.nth(turn).unwrap_or(Order::Forward)
    }

    /// Measures the flow of `policy` (one choice per state; [`NO_CHOICE`] where none) towards
    /// better `values`, and keeps the orders that fit it from now on.
    pub fn aim(&self, ctx: &Ctx<'_>, policy: &[u32], values: &[f64]) -> Result<(), SolveError> {
        let flow = self.flow(ctx, policy, values)?;
        let (across, within) = (Lean::of(flow[0], flow[1]), Lean::of(flow[2], flow[3]));
        let fits = |o: Order| match self.rows {
            Some(_) => across.allows(o.rows_increasing()) && within.allows(o.within_increasing()),
            None => {
                matches!(o, Order::Forward | Order::Backward) && across.allows(o == Order::Forward)
            }
        };
        let chosen = (0..4)
            .filter(|&i| fits(ALL[i]))
            .fold(0u8, |bits, i| bits | (1 << i));
        self.chosen.store(chosen, Ordering::Relaxed);
        Ok(())
    }

    /// The probability moving under `policy` to a successor whose value is strictly better
    /// than the state's, summed over the states: `[to a higher row, to a lower row, to a
    /// higher place in the same row, to a lower place in the same row]` (without rows, each
    /// state is its own row). Summed block by block, in block order.
    fn flow(&self, ctx: &Ctx<'_>, policy: &[u32], values: &[f64]) -> Result<[f64; 4], SolveError> {
        let better = |t: f64, s: f64| match ctx.objective {
            Objective::Minimize => t < s,
            Objective::Maximize => t > s,
        };
        let row = self.rows.unwrap_or(1);
        let bs = ctx.block_size;
        let per_block: Vec<Result<[f64; 4], SolveError>> = policy
            .par_chunks(bs)
            .enumerate()
            .map_init(Vec::new, |buf, (b, pol)| {
                let mut flow = [0.0; 4];
                for (i, &c) in pol.iter().enumerate() {
                    let s = b * bs + i;
                    if c == NO_CHOICE || ctx.model.successors(s, c, buf)?.is_none() {
                        continue;
                    }
                    for &(t, p) in buf.iter() {
                        if !better(values[t], values[s]) {
                            continue;
                        }
                        let (rs, rt) = (s / row, t / row);
                        let slot = match (rt.cmp(&rs), t.cmp(&s)) {
                            (std::cmp::Ordering::Greater, _) => 0,
                            (std::cmp::Ordering::Less, _) => 1,
                            (_, std::cmp::Ordering::Greater) => 2,
                            (_, std::cmp::Ordering::Less) => 3,
                            _ => continue,
                        };
                        flow[slot] += p;
                    }
                }
                Ok(flow)
            })
            .collect();
        let mut flow = [0.0; 4];
        for block in per_block {
            for (total, f) in flow.iter_mut().zip(block?) {
                *total += f;
            }
        }
        Ok(flow)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explicit::ExplicitModel;
    use crate::model::Model;
    use crate::solve::SolveOptions;

    /// A walk on `0..n` towards `target`: one choice, moving towards it with probability
    /// 0.8 and away with 0.2 (blocked at the ends); its values, the exact expected steps up
    /// to a factor, fall towards the target.
    fn towards(n: usize, target: usize) -> (ExplicitModel, Vec<f64>) {
        let mut m = ExplicitModel::new(n, 1, Objective::Minimize);
        m.set_target(target, 0.0);
        for s in (0..n).filter(|&s| s != target) {
            let (near, far) = if s < target {
                (s + 1, s.saturating_sub(1))
            } else {
                (s - 1, (s + 1).min(n - 1))
            };
            m.add_choice(s, 0, 1.0, 1.0, &[(near, 0.8), (far, 0.2)]);
        }
        let values = (0..n).map(|s| s.abs_diff(target) as f64).collect();
        (m, values)
    }

    /// The orders a schedule aimed at `policy` (choice 0 everywhere) and `values` uses.
    fn aimed(m: &ExplicitModel, values: &[f64]) -> Vec<Order> {
        let opts = SolveOptions::default();
        let ctx = Ctx::of_model(m, &opts);
        let schedule = Schedule::new(&ctx);
        assert_eq!(schedule.order(0), Order::Forward);
        assert_eq!(schedule.order(1), Order::Backward);
        let policy: Vec<u32> = (0..ctx.n)
            .map(|s| {
                if m.terminal(s).is_none() {
                    0
                } else {
                    NO_CHOICE
                }
            })
            .collect();
        schedule.aim(&ctx, &policy, values).expect("a valid model");
        (0..4).map(|k| schedule.order(k)).collect()
    }

    #[test]
    fn a_flow_to_higher_indices_is_swept_backward_and_to_lower_forward() {
        let (up, values) = towards(50, 49);
        assert_eq!(aimed(&up, &values), [Order::Backward; 4]);
        let (down, values) = towards(50, 0);
        assert_eq!(aimed(&down, &values), [Order::Forward; 4]);
    }

    #[test]
    fn a_flow_both_ways_keeps_both_orders_and_a_plateau_has_no_flow() {
        // Target in the middle: as much flow each way.
        let (middle, values) = towards(51, 25);
        let both = [
            Order::Forward,
            Order::Backward,
            Order::Forward,
            Order::Backward,
        ];
        assert_eq!(aimed(&middle, &values), both);
        // Equal values everywhere (a pessimistic plateau): no successor is better, no lean.
        let (up, _) = towards(50, 49);
        assert_eq!(aimed(&up, &[7.0; 50]), both);
    }

    #[test]
    fn a_lean_needs_the_factor_and_some_flow() {
        assert_eq!(Lean::of(0.9, 0.1), Lean::Up);
        assert_eq!(Lean::of(0.31, 0.1), Lean::Up);
        assert_eq!(Lean::of(0.29, 0.1), Lean::Both);
        assert_eq!(Lean::of(0.1, 0.5), Lean::Down);
        assert_eq!(Lean::of(0.0, 0.0), Lean::Both);
        assert_eq!(Lean::of(1.0, 0.0), Lean::Up);
    }
}
