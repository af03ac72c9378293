//! How grid coordinates are written, and (re-exported from `hybridc_runtime::num`) how values
//! are.
//!
//! Input: a real axis and a grid index. Output: the coordinate's text.
//!
//! Invariant: a grid coordinate is the grid's own decimal: the shortest decimal within a
//! tolerance of the point `lo + step * i`, the tolerance being half a unit in the twelfth
//! significant digit of the axis's magnitude (`max(|lo|, |hi|)`) and at most a quarter of the
//! step. So `[0, 1]` on 11 points reads `0.3`, not `0.30000000000000004`, the middle of
//! `[-pi, pi]` reads `0`, and two neighbouring points never read the same (each text lies
//! within a quarter step of its own point). Coordinates do not depend on the precision.

pub use hybridc_runtime::num::{
    Precision, READABLE_DIGITS, round_significant, scientific, shortest,
};

use crate::kernel::{Boundary, RealAxis};

/// The grid point `i` of a real axis as text (see the module's invariants).
pub fn grid_point(axis: &RealAxis, i: i64) -> String {
    let hi = match axis.boundary {
        Boundary::Periodic => axis.lo + axis.step * axis.points as f64,
        _ => axis.lo + axis.step * axis.points.saturating_sub(1) as f64,
    };
    point_on(axis.lo + axis.step * i as f64, axis.lo, hi, axis.step)
}

/// The point `x` of an evenly spaced grid on `[lo, hi]` with spacing `step` as text (a grid
/// point, a level of a real control): the shortest decimal within half a unit in the twelfth
/// significant digit of `max(|lo|, |hi|)` and within a quarter of `step` of `x`.
pub fn point_on(x: f64, lo: f64, hi: f64, step: f64) -> String {
    if !x.is_finite() {
        return shortest(x);
    }
    let scale = lo.abs().max(hi.abs());
    let mut tol = if scale > 0.0 && scale.is_finite() {
        0.5 * 10f64.powi(scale.log10().floor() as i32 - (READABLE_DIGITS as i32 - 1))
    } else {
        0.0
    };
    if step > 0.0 && step.is_finite() {
        tol = tol.min(step / 4.0);
    }
    within(x, tol)
}

/// The decimal with the fewest digits after the point within `tol` of `x` (`0` for a zero,
/// never `-0`), or the shortest text of `x` when no decimal with at most 40 digits after the
/// point is that close.
fn within(x: f64, tol: f64) -> String {
    if tol > 0.0 {
        for decimals in 0..=40 {
            let text = format!("{x:.decimals$}");
            let Ok(y) = text.parse::<f64>() else {
                break;
            };
            if (y - x).abs() <= tol {
                return if y == 0.0 { "0".into() } else { shortest(y) };
            }
        }
    }
    if x == 0.0 { "0".into() } else { shortest(x) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(lo: f64, hi: f64, points: u64, boundary: Boundary) -> RealAxis {
        let cells = match boundary {
            Boundary::Periodic => points,
            _ => points - 1,
        };
        RealAxis {
            lo,
            step: (hi - lo) / cells as f64,
            points,
            boundary,
        }
    }

    #[test]
    fn grid_points_are_the_grids_decimals() {
        let unit = axis(0.0, 1.0, 11, Boundary::Constrained);
        let shown: Vec<String> = (0..11).map(|i| grid_point(&unit, i)).collect();
        assert_eq!(
            shown,
            [
                "0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1"
            ]
        );
        let sym = axis(-1.0, 1.0, 21, Boundary::Constrained);
        assert_eq!(grid_point(&sym, 5), "-0.5");
        assert_eq!(grid_point(&sym, 13), "0.3");
        let pi = std::f64::consts::PI;
        let heading = axis(-pi, pi, 72, Boundary::Periodic);
        assert_eq!(grid_point(&heading, 36), "0");
        assert_eq!(grid_point(&heading, 0), "-3.14159265359");
    }

    #[test]
    fn neighbouring_points_read_differently() {
        let pi = std::f64::consts::PI;
        let mut axes: Vec<RealAxis> = [3, 7, 11, 1001, 1_000_001]
            .iter()
            .map(|n| axis(0.0, 1.0, *n, Boundary::Constrained))
            .collect();
        axes.push(axis(-pi, pi, 72, Boundary::Periodic));
        axes.push(axis(1e6, 1e6 + 1e-3, 101, Boundary::Constrained));
        for a in &axes {
            let shown: Vec<String> = (0..a.points as i64).map(|i| grid_point(a, i)).collect();
            for (i, w) in shown.windows(2).enumerate() {
                assert_ne!(w[0], w[1], "{a:?} at {i}");
            }
            for (i, t) in shown.iter().enumerate() {
                let x = a.lo + a.step * i as f64;
                let y: f64 = t.parse().expect("a number");
                assert!((y - x).abs() <= a.step / 4.0, "{a:?} at {i}: {t}");
            }
        }
    }
}
