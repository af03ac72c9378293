//! The continuous-time algebraic Riccati equation of a linear-quadratic regulator:
//! `A^T P + P A - P B R^-1 B^T P + Q = 0`, its stabilizing solution `P` and the gain
//! `K = R^-1 B^T P` (the law `u = -K x` minimizes `integral of x^T Q x + u^T R u`).
//!
//! Input: `A` (n x n), `B` (n x m), `Q` (n x n, symmetric positive semidefinite), `R` (m x m,
//! symmetric positive definite). Output: [`Care`] (`P`, `K`, the residual, the closed loop's
//! slowest decay), or a [`CareError`] saying why there is none.
//! How: the matrix sign function of the Hamiltonian `H = [[A, -B R^-1 B^T], [-Q, -A^T]]`
//! (Newton's iteration `Z <- (c Z + (c Z)^-1) / 2` with determinant scaling `c`) gives its
//! stable invariant subspace `[I; P]` as the null space of `sign(H) + I`, solved for `P` by
//! least squares; Newton-Kleinman steps (a Lyapunov equation each, solved through its
//! Kronecker form) then refine `P` to rounding.
//! Invariants: the weights are checked first (symmetry within 1e-12 relative, `Q`'s smallest
//! eigenvalue at least -1e-12 of its largest, `R` positive definite by Cholesky); `(A, B)` must
//! be stabilizable and `(Q, A)` detectable (the Popov-Belevitch-Hautus rank test at every
//! eigenvalue of `A` with real part at least `-1e-9` of its scale, a smallest singular value
//! under 1e-9 of the scale counting as rank loss; for `Q`, at the eigenvalues on the
//! imaginary axis only: without it the Hamiltonian has imaginary eigenvalues and there is no
//! stabilizing solution); a result is returned only when the closed
//! loop `A - B K` is stable and the residual is below [`MAX_RESIDUAL`].

use nalgebra::{Complex, DMatrix, SymmetricEigen};

/// The largest relative residual of an accepted solution.
pub const MAX_RESIDUAL: f64 = 1e-9;

/// The stabilizing solution.
#[derive(Clone, Debug, PartialEq)]
pub struct Care {
    /// The solution `P` (symmetric positive semidefinite).
    pub p: DMatrix<f64>,
    /// The gain `K = R^-1 B^T P` (m x n).
    pub k: DMatrix<f64>,
    /// `|A^T P + P A - P B R^-1 B^T P + Q|_F` over the largest of its terms' norms (and 1).
    pub residual: f64,
    /// The largest real part of the eigenvalues of `A - B K` (negative).
    pub decay: f64,
}

/// Why there is no stabilizing solution.
#[derive(Clone, Debug, PartialEq)]
pub enum CareError {
    /// `Q` is not symmetric, or has a negative eigenvalue (the eigenvalue).
    QNotSemidefinite(f64),
    /// `R` is not symmetric positive definite.
    RNotDefinite,
    /// An eigenvalue of `A` with non-negative real part that no control moves.
    NotStabilizable(Complex<f64>),
    /// An eigenvalue of `A` on the imaginary axis that `Q` does not weigh.
    NotDetectable(Complex<f64>),
    /// The iteration did not give a stabilizing solution (the residual reached).
    NoSolution(f64),
}

/// Solves the Riccati equation; see the module docs.
///
/// # Errors
///
/// A [`CareError`] for weights that are not (semi)definite, a pair that is not stabilizable
/// or detectable, or an iteration that does not converge.
pub fn solve(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Care, CareError> {
    check_weights(q, r)?;
    let scale = a.norm().max(1.0);
    if let Some(l) = uncontrolled_mode(a, b, scale, false) {
        return Err(CareError::NotStabilizable(l));
    }
    if let Some(l) = uncontrolled_mode(a, q, scale, true) {
        return Err(CareError::NotDetectable(l));
    }
    let r_inv = r.clone().try_inverse().ok_or(CareError::RNotDefinite)?;
    let g = b * &r_inv * b.transpose();
    let mut p = sign_solution(a, &g, q).ok_or(CareError::NoSolution(f64::INFINITY))?;
    for _ in 0..4 {
        match kleinman_step(a, b, q, r, &r_inv, &p) {
            Some(next) => p = next,
            None => break,
        }
    }
    let k = &r_inv * b.transpose() * &p;
    let residual = residual(a, &g, q, &p);
    let decay = (a - b * &k)
        .complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if !(residual <= MAX_RESIDUAL && decay < 0.0) {
        return Err(CareError::NoSolution(residual));
    }
    Ok(Care {
        p,
        k,
        residual,
        decay,
    })
}

/// `Q` symmetric positive semidefinite, `R` symmetric positive definite.
fn check_weights(q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<(), CareError> {
    let asymmetric = |m: &DMatrix<f64>| (m - m.transpose()).amax() > 1e-12 * m.amax().max(1e-300);
    if asymmetric(r) || r.clone().cholesky().is_none() {
        return Err(CareError::RNotDefinite);
    }
    if asymmetric(q) {
        return Err(CareError::QNotSemidefinite(f64::NAN));
    }
    let eig = SymmetricEigen::new(q.clone()).eigenvalues;
    let lo = eig.min();
    if lo < -1e-12 * eig.amax().max(1e-300) {
        return Err(CareError::QNotSemidefinite(lo));
    }
    Ok(())
}

/// An eigenvalue `l` of `a` at which `[a - l I, m]` loses rank, with real part at least
/// `-1e-9 * scale` (a motion that does not decay and that the controls' `B` do not move); with
/// `by_rows`, one at which `[a - l I; m]` does, on the imaginary axis (within `1e-9 * scale`:
/// an undamped motion the weight `Q` does not see).
fn uncontrolled_mode(
    a: &DMatrix<f64>,
    m: &DMatrix<f64>,
    scale: f64,
    by_rows: bool,
) -> Option<Complex<f64>> {
    let n = a.nrows();
    let tol = 1e-9 * scale.max(m.amax());
    a.complex_eigenvalues()
        .iter()
        .copied()
        .filter(|l| {
            if by_rows {
                l.re.abs() <= 1e-9 * scale
            } else {
                l.re >= -1e-9 * scale
            }
        })
        .find(|l| {
            let shifted = DMatrix::from_fn(n, n, |i, j| {
                Complex::new(a[(i, j)], 0.0) - if i == j { *l } else { Complex::new(0.0, 0.0) }
            });
            let mc = m.map(|v| Complex::new(v, 0.0));
            let pencil = if by_rows {
                let mut s = DMatrix::zeros(n + mc.nrows(), n);
                s.rows_mut(0, n).copy_from(&shifted);
                s.rows_mut(n, mc.nrows()).copy_from(&mc);
                s
            } else {
                let mut s = DMatrix::zeros(n, n + mc.ncols());
                s.columns_mut(0, n).copy_from(&shifted);
                s.columns_mut(n, mc.ncols()).copy_from(&mc);
                s
            };
            let sv = pencil.svd(false, false).singular_values;
            // The n-th largest singular value: the rank is below n where it vanishes.
            let mut s: Vec<f64> = sv.iter().copied().collect();
            s.sort_by(|x, y| y.total_cmp(x));
            s.get(n - 1).is_none_or(|v| *v <= tol)
        })
}

/// `P` from the sign of the Hamiltonian: `[W12; W22 + I] P = -[W11 + I; W21]` by least squares,
/// symmetrized; `None` where the iteration meets a singular matrix or does not converge.
fn sign_solution(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let mut z = DMatrix::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let mut converged = false;
    for it in 0..100 {
        let inv = z.clone().try_inverse()?;
        // Determinant scaling speeds up the first steps; plain Newton near convergence.
        let c = if it < 10 {
            let det = z.determinant().abs();
            if det.is_finite() && det > 0.0 {
                det.powf(-1.0 / (2 * n) as f64)
            } else {
                1.0
            }
        } else {
            1.0
        };
        let next = (&z * c + inv / c) * 0.5;
        let change = (&next - &z).norm() / next.norm().max(1e-300);
        z = next;
        if !change.is_finite() {
            return None;
        }
        if change < 1e-13 {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.rows_mut(0, n).copy_from(&z.view((0, n), (n, n)));
    lhs.rows_mut(n, n)
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.rows_mut(0, n)
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.rows_mut(n, n).copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs.svd(true, true).solve(&rhs, 1e-14).ok()?;
    Some((&p + p.transpose()) * 0.5)
}

/// One Newton-Kleinman step from `p`: with `K = R^-1 B^T P` and `Ac = A - B K`, the solution
/// `X` of `Ac^T X + X Ac + Q + K^T R K = 0`; `None` where `Ac` is not stable or the solve
/// fails.
fn kleinman_step(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    r_inv: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let k = r_inv * b.transpose() * p;
    let ac = a - b * &k;
    if ac.complex_eigenvalues().iter().any(|l| l.re >= 0.0) {
        return None;
    }
    let c = q + k.transpose() * r * &k;
    let x = lyapunov(&ac, &c)?;
    Some((&x + x.transpose()) * 0.5)
}

/// The `X` of `F^T X + X F + C = 0`, by its Kronecker form
/// `(I (x) F^T + F^T (x) I) vec(X) = -vec(C)` (column-major `vec`).
fn lyapunov(f: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = f.nrows();
    let ft = f.transpose();
    let eye = DMatrix::<f64>::identity(n, n);
    let big = eye.kronecker(&ft) + ft.kronecker(&eye);
    let rhs = DMatrix::from_column_slice(n * n, 1, (-c).as_slice());
    let v = big.lu().solve(&rhs)?;
    Some(DMatrix::from_column_slice(n, n, v.as_slice()))
}

/// The relative residual of `p` (see [`Care::residual`]).
fn residual(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let atp = a.transpose() * p;
    let pgp = p * g * p;
    let res = &atp + atp.transpose() - &pgp + q;
    let size = atp.norm().max(pgp.norm()).max(q.norm()).max(1.0);
    res.norm() / size
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The double integrator `x' = v, v' = u` with `Q = diag(q1, q2)` and `R = r` has the
    /// closed-form gain `K = [sqrt(q1 / r), sqrt(q2 / r + 2 sqrt(q1 / r))]`: writing
    /// `P = [[a, b], [b, c]]`, the Riccati equation's entries read `q1 = b^2 / r`,
    /// `a = b c / r` and `q2 + 2 b = c^2 / r`, so `b = sqrt(q1 r)`, `c = sqrt(r (q2 + 2 b))`
    /// and `K = [b, c] / r`.
    #[test]
    fn double_integrator_closed_form() {
        for (q1, q2, r) in [(1.0, 1.0, 1.0), (10.0, 0.5, 0.2), (0.3, 4.0, 3.0)] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
            let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
            let q = DMatrix::from_row_slice(2, 2, &[q1, 0.0, 0.0, q2]);
            let rm = DMatrix::from_row_slice(1, 1, &[r]);
            let care = solve(&a, &b, &q, &rm).expect("solves");
            let k1 = (q1 / r).sqrt();
            let k2 = (q2 / r + 2.0 * k1).sqrt();
            assert!((care.k[(0, 0)] - k1).abs() < 1e-10, "{care:?}");
            assert!((care.k[(0, 1)] - k2).abs() < 1e-10, "{care:?}");
            assert!(care.residual < 1e-14, "{care:?}");
        }
    }

    #[test]
    fn refusals_name_the_reason() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::<f64>::identity(2, 2);
        let r = DMatrix::from_row_slice(1, 1, &[1.0]);
        assert!(
            matches!(solve(&a, &b, &q, &r), Err(CareError::NotStabilizable(l)) if (l.re - 1.0).abs() < 1e-12)
        );
        let di = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let q0 = DMatrix::<f64>::zeros(2, 2);
        assert!(matches!(
            solve(&di, &b, &q0, &r),
            Err(CareError::NotDetectable(_))
        ));
        let bad_q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(matches!(
            solve(&di, &b, &bad_q, &r),
            Err(CareError::QNotSemidefinite(_))
        ));
        let bad_r = DMatrix::from_row_slice(1, 1, &[0.0]);
        assert!(matches!(
            solve(&di, &b, &q, &bad_r),
            Err(CareError::RNotDefinite)
        ));
    }
}
