//! A small nonlinear programme solver: minimize `f(z)` subject to `e(z) = 0`, `c(z) <= 0` and
//! bounds `lo <= z <= hi`, for the few dozen variables of a shooting problem.
//!
//! Method: an augmented Lagrangian (Powell-Hestenes-Rockafellar; inequalities through
//! `max(0, mu + rho c)`) whose inner problems are solved by a projected Levenberg-Marquardt
//! iteration: the gradient and the Gauss-Newton Hessian `rho J^T J` of the constraint terms
//! (the objective's own curvature is left to the damping) from central finite differences
//! (one-sided at a bound), a step on the variables that are not held at a bound, projected
//! back onto the bounds, accepted when the merit function decreases. The dense linear algebra
//! is nalgebra's Cholesky factorization. Bang-bang arcs arise as variables held at their
//! bounds.
//!
//! Input: a [`Problem`] (bounds and an evaluation function) and a start point. Output: an
//! [`Outcome`]: the last point, its values, the largest constraint violation, and counts.
//! Invariants: every point evaluated lies within the bounds; the work is bounded by
//! [`Options::max_evaluations`]; an evaluation that fails at a trial point rejects the step
//! (it fails the solve only at the start point); no panic on singular systems (the damping
//! grows instead).

use nalgebra::{DMatrix, DVector};

/// The values of the problem's functions at a point.
#[derive(Clone, Debug)]
pub struct Values {
    /// The objective.
    pub cost: f64,
    /// The equality constraints (`= 0`).
    pub eq: Vec<f64>,
    /// The inequality constraints (`<= 0`).
    pub ineq: Vec<f64>,
}

impl Values {
    /// The largest violation of a constraint.
    pub fn violation(&self) -> f64 {
        let e = self.eq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.ineq.iter().fold(e, |m, v| m.max(*v))
    }
}

/// The problem: bounds of the variables and the function that evaluates a point.
pub struct Problem<'a> {
    /// Lower bounds.
    pub lo: Vec<f64>,
    /// Upper bounds (`lo == hi` fixes a variable).
    pub hi: Vec<f64>,
    /// The objective and constraints at a point within the bounds.
    pub eval: &'a dyn Fn(&[f64]) -> Result<Values, String>,
}

/// Stopping rules.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// The largest constraint violation accepted as feasible.
    pub feasibility: f64,
    /// Most evaluations of the problem's functions in all.
    pub max_evaluations: usize,
}

/// The result of a solve.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The last point.
    pub z: Vec<f64>,
    /// The functions there.
    pub values: Values,
    /// Outer (multiplier) iterations.
    pub iterations: usize,
    /// Evaluations of the functions.
    pub evaluations: usize,
}

/// The solver's state: the problem, the multipliers, the penalty and the evaluation count.
struct Solver<'a, 'b> {
    p: &'b Problem<'a>,
    lam: Vec<f64>,
    mu: Vec<f64>,
    rho: f64,
    evaluations: usize,
    max_evaluations: usize,
}

impl Solver<'_, '_> {
    /// Evaluates a point, counting it.
    fn eval(&mut self, z: &[f64]) -> Result<Values, String> {
        self.evaluations += 1;
        (self.p.eval)(z)
    }

    /// The augmented Lagrangian at the current multipliers and penalty.
    fn merit(&self, v: &Values) -> f64 {
        let rho = self.rho;
        let mut l = v.cost;
        for (e, lam) in v.eq.iter().zip(&self.lam) {
            l += lam * e + 0.5 * rho * e * e;
        }
        for (c, mu) in v.ineq.iter().zip(&self.mu) {
            let t = (mu + rho * c).max(0.0);
            l += (t * t - mu * mu) / (2.0 * rho);
        }
        l
    }

    /// The finite-difference Jacobian of (cost, eq, ineq) at `z`, one column per variable.
    fn jacobian(&mut self, z: &[f64], at: &Values) -> Result<DMatrix<f64>, String> {
        let rows = 1 + at.eq.len() + at.ineq.len();
        let mut jac = DMatrix::zeros(rows, z.len());
        let flat = |v: &Values| -> Vec<f64> {
            let mut out = vec![v.cost];
            out.extend(&v.eq);
            out.extend(&v.ineq);
            out
        };
        let centre = flat(at);
        for j in 0..z.len() {
            let (lo, hi) = (self.p.lo[j], self.p.hi[j]);
            if lo == hi {
                continue;
            }
            let h = 1e-7 * z[j].abs().max(1.0);
            let (a, b) = ((z[j] - h).max(lo), (z[j] + h).min(hi));
            let mut point = z.to_vec();
            let low = if a < z[j] {
                point[j] = a;
                flat(&self.eval(&point)?)
            } else {
                centre.clone()
            };
            point[j] = b;
            let high = if b > z[j] {
                flat(&self.eval(&point)?)
            } else {
                centre.clone()
            };
            for r in 0..rows {
                jac[(r, j)] = (high[r] - low[r]) / (b - a);
            }
        }
        Ok(jac)
    }

    /// The merit function's gradient and Gauss-Newton Hessian at `v` from the Jacobian.
    fn model(&self, v: &Values, jac: &DMatrix<f64>) -> (DVector<f64>, DMatrix<f64>) {
        let n = jac.ncols();
        let mut g = jac.row(0).transpose();
        let mut h = DMatrix::zeros(n, n);
        let ne = v.eq.len();
        for (i, e) in v.eq.iter().enumerate() {
            let row = jac.row(1 + i).transpose();
            g += &row * (self.lam[i] + self.rho * e);
            h += &row * row.transpose() * self.rho;
        }
        for (i, c) in v.ineq.iter().enumerate() {
            let t = self.mu[i] + self.rho * c;
            if t > 0.0 {
                let row = jac.row(1 + ne + i).transpose();
                g += &row * t;
                h += &row * row.transpose() * self.rho;
            }
        }
        (g, h)
    }

    /// Minimizes the merit function over the bounds from `z` (projected Levenberg-Marquardt).
    /// Returns the last point and its values.
    fn inner(&mut self, mut z: Vec<f64>, mut v: Values) -> Result<(Vec<f64>, Values), String> {
        let mut damp = 1e-3;
        for _ in 0..200 {
            if self.evaluations >= self.max_evaluations {
                break;
            }
            let jac = self.jacobian(&z, &v)?;
            let (g, h) = self.model(&v, &jac);
            let free: Vec<usize> = (0..z.len()).filter(|&j| self.is_free(&z, &g, j)).collect();
            let stalled = free.iter().all(|&j| g[j].abs() <= 1e-12);
            if free.is_empty() || stalled {
                break;
            }
            let m0 = self.merit(&v);
            let mut moved = None;
            while damp < 1e12 && moved.is_none() {
                let Some(trial) = self.step(&z, &g, &h, &free, damp) else {
                    damp *= 10.0;
                    continue;
                };
                match self.eval(&trial) {
                    Ok(tv) if self.merit(&tv) < m0 => moved = Some((trial, tv)),
                    _ => damp *= 10.0,
                }
            }
            let Some((trial, tv)) = moved else { break };
            damp = (damp / 5.0).max(1e-12);
            let change = trial
                .iter()
                .zip(&z)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs() / b.abs().max(1.0)));
            z = trial;
            v = tv;
            if change < 1e-13 {
                break;
            }
        }
        Ok((z, v))
    }

    /// Whether variable `j` may move: not fixed, and not at a bound that the gradient pushes
    /// it against.
    fn is_free(&self, z: &[f64], g: &DVector<f64>, j: usize) -> bool {
        let (lo, hi) = (self.p.lo[j], self.p.hi[j]);
        let at_lo = z[j] <= lo + 1e-14 * lo.abs().max(1.0) && g[j] > 0.0;
        let at_hi = z[j] >= hi - 1e-14 * hi.abs().max(1.0) && g[j] < 0.0;
        lo < hi && !at_lo && !at_hi
    }

    /// The damped Gauss-Newton step on the free variables, projected onto the bounds
    /// (`None` when the system cannot be factored).
    fn step(
        &self,
        z: &[f64],
        g: &DVector<f64>,
        h: &DMatrix<f64>,
        free: &[usize],
        damp: f64,
    ) -> Option<Vec<f64>> {
        let k = free.len();
        let mut a = DMatrix::from_fn(k, k, |r, c| h[(free[r], free[c])]);
        for r in 0..k {
            a[(r, r)] += damp * (1.0 + h[(free[r], free[r])]);
        }
        let rhs = DVector::from_fn(k, |r, _| -g[free[r]]);
        let d = a.cholesky()?.solve(&rhs);
        let mut out = z.to_vec();
        for (r, &j) in free.iter().enumerate() {
            out[j] = (z[j] + d[r]).clamp(self.p.lo[j], self.p.hi[j]);
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }
}

/// Minimizes the problem from `z0` (moved onto the bounds first).
pub fn minimize(p: &Problem<'_>, z0: &[f64], opts: &Options) -> Result<Outcome, String> {
    let z: Vec<f64> = z0
        .iter()
        .zip(p.lo.iter().zip(&p.hi))
        .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
        .collect();
    let v = (p.eval)(&z)?;
    let mut s = Solver {
        p,
        lam: vec![0.0; v.eq.len()],
        mu: vec![0.0; v.ineq.len()],
        rho: 10.0,
        evaluations: 1,
        max_evaluations: opts.max_evaluations,
    };
    let (mut z, mut v) = (z, v);
    let mut last_violation = f64::INFINITY;
    let mut last_cost = f64::NAN;
    let mut iterations = 0;
    while iterations < 60 && s.evaluations < s.max_evaluations {
        iterations += 1;
        (z, v) = s.inner(z, v)?;
        let violation = v.violation();
        let settled = (v.cost - last_cost).abs() <= 1e-10 * v.cost.abs().max(1.0);
        if violation <= opts.feasibility && settled {
            break;
        }
        for (lam, e) in s.lam.iter_mut().zip(&v.eq) {
            *lam += s.rho * e;
        }
        for (mu, c) in s.mu.iter_mut().zip(&v.ineq) {
            *mu = (*mu + s.rho * c).max(0.0);
        }
        if violation > 0.25 * last_violation {
            s.rho = (s.rho * 10.0).min(1e10);
        }
        last_violation = violation;
        last_cost = v.cost;
    }
    Ok(Outcome {
        z,
        values: v,
        iterations,
        evaluations: s.evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minimize `z0 + z1` subject to `z0 * z1 = 4` and `z >= 0.5`: by symmetry and AM-GM the
    /// minimum is at (2, 2) with cost 4.
    #[test]
    fn an_equality_constrained_minimum_is_found() {
        let eval = |z: &[f64]| -> Result<Values, String> {
            Ok(Values {
                cost: z[0] + z[1],
                eq: vec![z[0] * z[1] - 4.0],
                ineq: vec![],
            })
        };
        let p = Problem {
            lo: vec![0.5, 0.5],
            hi: vec![100.0, 100.0],
            eval: &eval,
        };
        let opts = Options {
            feasibility: 1e-10,
            max_evaluations: 100_000,
        };
        let out = minimize(&p, &[5.0, 1.0], &opts).unwrap();
        assert!((out.values.cost - 4.0).abs() < 1e-7, "{out:?}");
        assert!((out.z[0] - 2.0).abs() < 1e-4, "{out:?}");
    }

    /// A linear objective over a box with one inequality: minimize `-z0 - 2 z1` subject to
    /// `z0 + z1 <= 1`, `0 <= z <= 1`: the vertex (0, 1), cost -2 (a bang-bang answer).
    #[test]
    fn a_linear_programme_ends_on_a_vertex() {
        let eval = |z: &[f64]| -> Result<Values, String> {
            Ok(Values {
                cost: -z[0] - 2.0 * z[1],
                eq: vec![],
                ineq: vec![z[0] + z[1] - 1.0],
            })
        };
        let p = Problem {
            lo: vec![0.0, 0.0],
            hi: vec![1.0, 1.0],
            eval: &eval,
        };
        let opts = Options {
            feasibility: 1e-10,
            max_evaluations: 100_000,
        };
        let out = minimize(&p, &[0.5, 0.2], &opts).unwrap();
        assert!((out.values.cost + 2.0).abs() < 1e-7, "{out:?}");
        assert!(
            out.z[0].abs() < 1e-6 && (out.z[1] - 1.0).abs() < 1e-6,
            "{out:?}"
        );
    }
}
