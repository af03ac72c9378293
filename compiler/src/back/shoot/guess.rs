//! The initial guess of a shooting problem, from the grid policy's trajectory.
//!
//! Input: the rows of a simulation of the solved policy through the true dynamics
//! ([`crate::simulate`]: each row's mode, and the controls in force over the step that ends
//! there) and the plan's sequence. Output: a [`Guess`]: each segment's duration and each
//! sub-interval's controls, and where they came from.
//! Invariants: when the trajectory reaches the target through exactly the plan's modes (a
//! mode change at each `jump:` or `switch:` row), each segment's duration is the time the
//! trajectory spends in that mode and each sub-interval's controls are those in force at its
//! middle; otherwise the durations split the trajectory's time (1 per segment when it never
//! reaches a target) evenly, with the controls at the middle of their ranges. Every duration
//! is at least 1% of the mean, so that each segment's controls act on the trajectory.

use super::Plan;
use crate::simulate::Row;

/// Where a guess came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// The grid policy's trajectory follows the sequence.
    Grid,
    /// It does not: the modes it follows, or none when it does not reach a target.
    Even(Option<Vec<usize>>),
}

/// Durations and controls to start the optimizer from.
#[derive(Clone, Debug)]
pub struct Guess {
    /// Each segment's duration.
    pub durations: Vec<f64>,
    /// Each segment's sub-intervals' controls.
    pub controls: Vec<Vec<Vec<f64>>>,
    /// Where they came from.
    pub source: Source,
}

impl Guess {
    /// The guess from the grid policy's trajectory `rows` (see the module docs).
    pub fn from_rows(plan: &Plan<'_>, rows: &[Row]) -> Guess {
        let runs = runs(rows);
        let reached = rows.last().is_some_and(|r| r.event == "target");
        let modes: Vec<usize> = runs.iter().map(|r| r.0).collect();
        let wanted: Vec<usize> = plan.segments.iter().map(|s| s.mode).collect();
        let n = plan.segments.len();
        let mid: Vec<f64> = plan.bounds.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
        let (durations, controls, source) = if reached && modes == wanted {
            let durations: Vec<f64> = runs.iter().map(|r| r.2 - r.1).collect();
            let controls = runs
                .iter()
                .map(|&(_, a, b)| {
                    (0..plan.intervals)
                        .map(|i| {
                            let t = a + (b - a) * (i as f64 + 0.5) / plan.intervals as f64;
                            in_force(rows, t).unwrap_or_else(|| mid.clone())
                        })
                        .collect()
                })
                .collect();
            (durations, controls, Source::Grid)
        } else {
            let total = match rows.last() {
                Some(r) if reached && r.t > 0.0 => r.t,
                _ => n as f64,
            };
            let followed = reached.then_some(modes);
            let controls = vec![vec![mid.clone(); plan.intervals]; n];
            (vec![total / n as f64; n], controls, Source::Even(followed))
        };
        let floor = 0.01 * durations.iter().sum::<f64>() / n as f64;
        Guess {
            durations: durations.iter().map(|d| d.max(floor)).collect(),
            controls,
            source,
        }
    }

    /// The optimizer's variable vector: sub-interval lengths (each segment's duration split
    /// evenly), then controls.
    pub fn variables(&self, plan: &Plan<'_>) -> Vec<f64> {
        let k = plan.intervals as f64;
        let mut z: Vec<f64> = self
            .durations
            .iter()
            .flat_map(|d| std::iter::repeat_n(d / k, plan.intervals))
            .collect();
        for seg in &self.controls {
            for u in seg {
                z.extend(
                    u.iter()
                        .zip(&plan.bounds)
                        .map(|(v, (lo, hi))| v.clamp(*lo, *hi)),
                );
            }
        }
        z
    }
}

/// The runs of one mode in the trajectory: (mode, start time, end time).
fn runs(rows: &[Row]) -> Vec<(usize, f64, f64)> {
    let mut out: Vec<(usize, f64, f64)> = Vec::new();
    for r in rows {
        match out.last_mut() {
            Some(last) if last.0 == r.mode => last.2 = r.t,
            Some(last) => {
                last.2 = r.t;
                out.push((r.mode, r.t, r.t));
            }
            None => out.push((r.mode, r.t, r.t)),
        }
    }
    out
}

/// The controls in force at time `t`: those of the first step row at or after it.
fn in_force(rows: &[Row], t: f64) -> Option<Vec<f64>> {
    rows.iter()
        .find(|r| r.t >= t && r.event == "step")
        .map(|r| r.u.clone())
}
