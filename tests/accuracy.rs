//! Accuracy of the flow discretization against an analytic value function: the discounted
//! linear-quadratic regulator x' = a x + b u, running cost q x^2 + r u^2, discount rate
//! lambda, whose value is V(x) = p x^2 with p the positive root of the scalar Riccati equation
//! (b^2 / r) p^2 + (lambda - 2a) p - q = 0 (from the HJB equation
//! lambda V = min_u [q x^2 + r u^2 + V'(x)(a x + b u)] with u* = -b p x / r).
//!
//! With a = 0.5, b = q = r = lambda = 1, p = 1. The error on |x| <= 1 (away from the domain's
//! edges, where steps that leave the grid are infeasible) halves each time the grid is
//! refined: first order, as a semi-Lagrangian scheme with linear interpolation and a time
//! step proportional to the cell is expected to be.

mod common;

use common::{compiled, lowered, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::Method;

fn riccati(a: f64, b: f64, q: f64, r: f64, lambda: f64) -> f64 {
    let k = b * b / r;
    (-(lambda - 2.0 * a) + ((lambda - 2.0 * a).powi(2) + 4.0 * k * q).sqrt()) / (2.0 * k)
}

/// The largest error |V(x) - p x^2| over the grid points with |x| <= 1.
fn max_error(points: u64, p: f64) -> f64 {
    let source = format!(
        "system lq\nconst A = 0.5\nconst B = 1.0\nconst Q = 1.0\nconst R = 1.0\nconst LAMBDA = 1.0\n\
         state x: real in [-2, 2]\ncontrol u: real in [-4, 4]\ndiscount rate LAMBDA\n\
         flow {{ x' = A * x + B * u }}\ncost Q * x^2 + R * u^2\n\
         solve {{ grid x: {points}; control u: 81; scheme rk2 }}\n"
    );
    let ir = lowered(&source, Use::Actions);
    let axis = ir.layout.axes[0].real.expect("real axis");
    let sol = solved_to(&compiled(&ir), Method::ValueIteration, 1e-10);
    (0..points as usize)
        .map(|i| (axis.lo + axis.step * i as f64, sol.values[i]))
        .filter(|(x, _)| x.abs() <= 1.0 + 1e-12)
        .map(|(x, v)| (v - p * x * x).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_lq_value_converges_at_first_order_as_the_grid_refines() {
    let p = riccati(0.5, 1.0, 1.0, 1.0, 1.0);
    assert!((p - 1.0).abs() < 1e-12, "p = {p}");
    let errors: Vec<f64> = [21, 41, 81, 161].iter().map(|&n| max_error(n, p)).collect();
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            (0.8..1.3).contains(&order),
            "observed order {order} from errors {errors:?}"
        );
    }
    assert!(errors[3] < 0.02, "finest error {}", errors[3]);
}
