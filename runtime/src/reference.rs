//! Hand-written reference models: the "hand-written kernel" that benchmarks compare compiled
//! kernels against.
//!
//! Input: the grid size. Output: a [`Model`] implemented directly in Rust, with an
//! allocation-free, dyn-free [`Model::update_block`].
//!
//! Invariants of [`SlipGrid`]: the state `(x, y)` with `0 <= x, y < n` has index `x * n + y`;
//! the target is `(n - 1, n - 1)` with terminal value 0; the choices are `0 = up` (`y + 1`),
//! `1 = down` (`y - 1`), `2 = left` (`x - 1`), `3 = right` (`x + 1`); a move goes in the
//! intended direction with probability 0.8 and in each perpendicular direction with
//! probability 0.1 (left and right for up and down, up and down for left and right); a move
//! off the grid stays put; every move costs 1 and is undiscounted; the objective is minimize.
//! `update_block` computes exactly what [`crate::explicit::ExplicitModel::from_model`] of the
//! grid computes (same summation order), so both give bit-identical sweeps.

use crate::model::{Model, ModelError, NO_CHOICE, Objective, Step};
use crate::relative_change;

/// Probability of the intended direction.
const INTENDED: f64 = 0.8;
/// Probability of each perpendicular direction.
const SLIP: f64 = 0.1;

/// The `n x n` stochastic slip grid; see the module docs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlipGrid {
    /// Side length (at least 1).
    pub n: usize,
}

impl SlipGrid {
    /// The four neighbours `(up, down, left, right)` of state `s = x * n + y`, off-grid moves
    /// staying put.
    #[inline(always)]
    fn neighbours(&self, s: usize, x: usize, y: usize) -> [usize; 4] {
        let n = self.n;
        [
            if y + 1 < n { s + 1 } else { s },
            if y > 0 { s - 1 } else { s },
            if x > 0 { s - n } else { s },
            if x + 1 < n { s + n } else { s },
        ]
    }
}

/// `(intended, first perpendicular, second perpendicular)` directions of each choice, as
/// indices into [`SlipGrid::neighbours`].
const DIRECTIONS: [[usize; 3]; 4] = [[0, 2, 3], [1, 2, 3], [2, 0, 1], [3, 0, 1]];

impl Model for SlipGrid {
    fn num_states(&self) -> usize {
        self.n * self.n
    }

    fn num_choices(&self) -> usize {
        4
    }

    fn objective(&self) -> Objective {
        Objective::Minimize
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        (state + 1 == self.n * self.n).then_some(0.0)
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        if state + 1 == self.n * self.n || choice >= 4 {
            return Ok(None);
        }
        let nb = self.neighbours(state, state / self.n, state % self.n);
        let [a, b, c] = DIRECTIONS[choice as usize];
        out.extend_from_slice(&[(nb[a], INTENDED), (nb[b], SLIP), (nb[c], SLIP)]);
        Ok(Some(Step {
            cost: 1.0,
            discount: 1.0,
        }))
    }

    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError> {
        let n = self.n;
        let len = values.len();
        if len == 0 {
            return Ok(0.0);
        }
        let target = n * n - 1;
        let start = if forward { first } else { first + len - 1 };
        let (mut x, mut y) = (start / n, start % n);
        let mut residual = 0.0f64;
        for step in 0..len {
            let i = if forward { step } else { len - 1 - step };
            let s = first + i;
            let old = values[i];
            let (new, best) = if s == target {
                (0.0, NO_CHOICE)
            } else {
                let nb = self.neighbours(s, x, y);
                let get = |t: usize| {
                    if in_place && t.wrapping_sub(first) < len {
                        values[t - first]
                    } else {
                        read[t]
                    }
                };
                let (vu, vd, vl, vr) = (get(nb[0]), get(nb[1]), get(nb[2]), get(nb[3]));
                // Same order as ExplicitModel: 0 + p1 v1 + p2 v2 + p3 v3, then cost + 1 * sum.
                let q = [
                    1.0 + (INTENDED * vu + SLIP * vl + SLIP * vr),
                    1.0 + (INTENDED * vd + SLIP * vl + SLIP * vr),
                    1.0 + (INTENDED * vl + SLIP * vu + SLIP * vd),
                    1.0 + (INTENDED * vr + SLIP * vu + SLIP * vd),
                ];
                // Lowest index wins ties: a later choice replaces only when strictly better.
                let (q01, c01) = if q[1] < q[0] { (q[1], 1) } else { (q[0], 0) };
                let (q23, c23) = if q[3] < q[2] { (q[3], 3) } else { (q[2], 2) };
                if q23 < q01 { (q23, c23) } else { (q01, c01) }
            };
            values[i] = new;
            policy[i] = best;
            if new.is_finite() && old.is_finite() {
                // The relative change is at most the absolute one: divide only when it can
                // raise the maximum.
                let diff = (new - old).abs();
                if diff > residual {
                    residual = residual.max(diff / new.abs().max(1.0));
                }
            } else {
                residual = residual.max(relative_change(new, old));
            }
            // Move (x, y) to the next state in sweep order.
            if forward {
                y += 1;
                if y == n {
                    y = 0;
                    x += 1;
                }
            } else if y == 0 {
                y = n - 1;
                x = x.wrapping_sub(1);
            } else {
                y -= 1;
            }
        }
        Ok(residual)
    }

    fn choice_name(&self, choice: u32) -> String {
        match choice {
            0 => "up".into(),
            1 => "down".into(),
            2 => "left".into(),
            3 => "right".into(),
            _ => format!("choice {choice}"),
        }
    }

    fn state_name(&self, state: usize) -> String {
        format!("(x={}, y={})", state / self.n, state % self.n)
    }
}

/// A hand-written semi-Lagrangian kernel of the minimum-time double integrator
/// `x' = v, v' = u`, `u in {-1, 0, 1}`, on an `n x n` grid over `[-1, 1]^2` (index
/// `i * n + j` for `x = -1 + i h`, `v = -1 + j h`), one Euler step of length `dt` per choice
/// with bilinear interpolation, cost `dt` per step, undiscounted; the target is
/// `|x| <= 0.05 && |v| <= 0.05`. A step whose end leaves the square is not allowed. It is the
/// limit that the compiled kernel of `bench/double_integrator.hyb` is measured against.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoubleIntegrator {
    /// Grid points per axis (at least 2).
    pub n: usize,
    /// Time step.
    pub dt: f64,
}

impl DoubleIntegrator {
    fn h(&self) -> f64 {
        2.0 / (self.n - 1) as f64
    }

    fn coords(&self, s: usize) -> (f64, f64) {
        let h = self.h();
        (
            -1.0 + h * (s / self.n) as f64,
            -1.0 + h * (s % self.n) as f64,
        )
    }

    fn is_target(&self, s: usize) -> bool {
        let (x, v) = self.coords(s);
        x.abs() <= 0.05 && v.abs() <= 0.05
    }

    /// The four interpolation corners `(state, weight)` of the step's end, if inside.
    #[inline(always)]
    fn corners(&self, x: f64, v: f64, u: f64) -> Option<[(usize, f64); 4]> {
        let (x1, v1) = (x + self.dt * v, v + self.dt * u);
        if !((-1.0..=1.0).contains(&x1) && (-1.0..=1.0).contains(&v1)) {
            return None;
        }
        let inv_h = (self.n - 1) as f64 / 2.0;
        let (gx, gv) = ((x1 + 1.0) * inv_h, (v1 + 1.0) * inv_h);
        let ix = (gx.floor() as usize).min(self.n - 2);
        let iv = (gv.floor() as usize).min(self.n - 2);
        let wx = (gx - ix as f64).clamp(0.0, 1.0);
        let wv = (gv - iv as f64).clamp(0.0, 1.0);
        let s = ix * self.n + iv;
        Some([
            (s, (1.0 - wx) * (1.0 - wv)),
            (s + self.n, wx * (1.0 - wv)),
            (s + 1, (1.0 - wx) * wv),
            (s + self.n + 1, wx * wv),
        ])
    }
}

impl Model for DoubleIntegrator {
    fn num_states(&self) -> usize {
        self.n * self.n
    }

    fn num_choices(&self) -> usize {
        3
    }

    fn objective(&self) -> Objective {
        Objective::Minimize
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        self.is_target(state).then_some(0.0)
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        if choice >= 3 || state >= self.num_states() || self.is_target(state) {
            return Ok(None);
        }
        let (x, v) = self.coords(state);
        let Some(c) = self.corners(x, v, f64::from(choice) - 1.0) else {
            return Ok(None);
        };
        out.extend_from_slice(&c);
        Ok(Some(Step {
            cost: self.dt,
            discount: 1.0,
        }))
    }

    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError> {
        let len = values.len();
        let mut residual = 0.0f64;
        for step in 0..len {
            let i = if forward { step } else { len - 1 - step };
            let s = first + i;
            let old = values[i];
            let (new, best) = if self.is_target(s) {
                (0.0, NO_CHOICE)
            } else {
                let (x, v) = self.coords(s);
                let mut best = (f64::INFINITY, NO_CHOICE);
                for c in 0..3u32 {
                    let Some(corners) = self.corners(x, v, f64::from(c) - 1.0) else {
                        continue;
                    };
                    let mut acc = 0.0;
                    for (t, p) in corners {
                        let val = if in_place && t.wrapping_sub(first) < len {
                            values[t - first]
                        } else {
                            read[t]
                        };
                        acc += if p == 0.0 { 0.0 } else { p * val };
                    }
                    let q = self.dt + acc;
                    if best.1 == NO_CHOICE || q < best.0 {
                        best = (q, c);
                    }
                }
                best
            };
            values[i] = new;
            policy[i] = best;
            residual = residual.max(relative_change(new, old));
        }
        Ok(residual)
    }
}
