//! Value iteration on the two abstractions.
//!
//! Input: an [`Abstraction`] and the options. Output: the lower (optimistic) and upper
//! (pessimistic) values per cell, the sweeps taken and whether the tolerance was met.
//!
//! Invariants: the lower iteration starts at 0 and the upper one at `inf`; the operators are
//! monotone, so the lower values only rise and the upper ones only fall, and every iterate is
//! a sound bound (see the parent module). Gauss-Seidel sweeps alternate the direction.

use super::BoundOptions;
use super::abstraction::{Abstraction, Part, Succ};

/// Calls `f` with every cell index `succ` meets.
fn for_cells(abs: &Abstraction, succ: &Succ, f: &mut dyn FnMut(usize)) {
    let axes = &abs.axes;
    let base = succ.mode * abs.cells;
    let mut idx: Vec<i64> = succ.ranges.iter().map(|r| r.0).collect();
    loop {
        let mut c = 0usize;
        for (a, &i) in axes.iter().zip(&idx) {
            let n = a.points as i64;
            c = c * a.points + i.rem_euclid(n) as usize;
        }
        f(base + c);
        // Next index, the last axis fastest.
        let mut k = idx.len();
        loop {
            if k == 0 {
                return;
            }
            k -= 1;
            if idx[k] < succ.ranges[k].1 {
                idx[k] += 1;
                break;
            }
            idx[k] = succ.ranges[k].0;
        }
    }
}

/// An outcome's value given the successors' values, with the least (`worst = false`) or the
/// greatest of them.
fn outcome(abs: &Abstraction, p: &Part, values: &[f64], worst: bool) -> f64 {
    let Some(s) = &p.succ else {
        return p.cost;
    };
    let mut v = if worst {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    };
    for_cells(abs, s, &mut |c| {
        v = if worst {
            v.max(values[c])
        } else {
            v.min(values[c])
        };
    });
    // inf * 0 is NaN: a successor of infinite value keeps the outcome infinite.
    if v.is_infinite() {
        v
    } else {
        p.cost + p.gamma * v
    }
}

/// Sweeps `update` over every cell, from `values`, until no value changes by more than the
/// tolerance.
fn iterate(
    abs: &Abstraction,
    options: &BoundOptions,
    mut values: Vec<f64>,
    update: &dyn Fn(usize, &[f64]) -> f64,
) -> (Vec<f64>, u64, bool) {
    let n = abs.rules.len();
    for sweep in 1..=options.max_sweeps {
        let mut change = 0.0f64;
        let order: Box<dyn Iterator<Item = usize>> = if sweep % 2 == 1 {
            Box::new(0..n)
        } else {
            Box::new((0..n).rev())
        };
        for c in order {
            let new = update(c, &values);
            let old = values[c];
            if new != old {
                let d = if old.is_infinite() || new.is_infinite() {
                    f64::INFINITY
                } else {
                    (new - old).abs() / old.abs().max(new.abs()).max(1.0)
                };
                change = change.max(d);
                values[c] = new;
            }
        }
        if change <= options.tolerance {
            return (values, sweep, true);
        }
    }
    (values, options.max_sweeps, false)
}

/// The optimistic abstraction's values (lower bounds).
pub fn lower(abs: &Abstraction, options: &BoundOptions) -> (Vec<f64>, u64, bool) {
    iterate(abs, options, vec![0.0; abs.rules.len()], &|c, values| {
        abs.rules[c]
            .lower
            .iter()
            .map(|p| outcome(abs, p, values, false))
            .fold(f64::INFINITY, f64::min)
    })
}

/// The pessimistic abstraction's values (upper bounds).
pub fn upper(abs: &Abstraction, options: &BoundOptions) -> (Vec<f64>, u64, bool) {
    iterate(abs, options, upper_start(abs), &|c, values| {
        abs.rules[c]
            .upper
            .iter()
            .map(|cand| {
                cand.iter()
                    .map(|p| outcome(abs, p, values, true))
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
            // A candidate is never below what it had: the iteration only falls from `inf`.
            .min(values[c])
    })
}

/// Where the pessimistic iteration starts: `inf`, except where the model bounds the cost of
/// a run that never ends ([`Abstraction::endless_run_bound`]): there every cell from which
/// some controller keeps the run inside such cells forever (the greatest set closed under
/// some candidate: a safety fixed point) starts at that bound.
fn upper_start(abs: &Abstraction) -> Vec<f64> {
    let n = abs.rules.len();
    let Some(m) = abs.endless_run_bound else {
        return vec![f64::INFINITY; n];
    };
    // The safety fixed point: drop cells with no candidate whose outcomes stay in the set.
    let mut safe: Vec<bool> = abs.rules.iter().map(|r| !r.upper.is_empty()).collect();
    loop {
        let mut changed = false;
        for c in 0..n {
            if !safe[c] {
                continue;
            }
            let keeps = abs.rules[c].upper.iter().any(|cand| {
                cand.iter().all(|p| match &p.succ {
                    None => p.cost.is_finite(),
                    Some(s) => {
                        let mut all = true;
                        for_cells(abs, s, &mut |d| all &= safe[d]);
                        all
                    }
                })
            });
            if !keeps {
                safe[c] = false;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    safe.iter()
        .map(|&s| if s { m } else { f64::INFINITY })
        .collect()
}
