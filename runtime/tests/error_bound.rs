//! The honest stopping rule: value iteration's values are within the requested tolerance of
//! the exact solution, not only of their last sweep, on models built so that a small last
//! change hides a large error (slow chains, where each sweep moves the value by a fraction of
//! what is left). Every reference is a closed form, derived in the comment above its test.

use hybridc_runtime::explicit::ExplicitModel;
use hybridc_runtime::{Method, Objective, SolveOptions, solve};

fn options(method: Method, tolerance: f64) -> SolveOptions {
    SolveOptions {
        method,
        tolerance,
        ..SolveOptions::default()
    }
}

/// A chain of `n` states, each moving on with probability `q` and otherwise staying, at cost 1
/// per step, undiscounted; the last moves into the target. State `i` is `n - i` moves from the
/// target, each taking `1 / q` steps on average: `V(i) = (n - i) / q`.
fn slow_chain(n: usize, q: f64) -> ExplicitModel {
    let mut m = ExplicitModel::new(n + 1, 1, Objective::Minimize);
    for i in 0..n {
        m.add_choice(i, 0, 1.0, 1.0, &[(i + 1, q), (i, 1.0 - q)]);
    }
    m.set_target(n, 0.0);
    m
}

#[test]
fn a_slow_undiscounted_chain_is_solved_to_the_tolerance_of_its_exact_value() {
    let (n, q, tolerance) = (20, 0.01, 1e-6);
    let model = slow_chain(n, q);
    let sol = solve(&model, &options(Method::ValueIteration, tolerance)).unwrap();
    let bound = sol
        .error_bound
        .expect("costs are positive: a bound is provable");
    assert!(bound <= tolerance, "bound {bound}");
    for i in 0..n {
        let exact = (n - i) as f64 / q;
        let error = (sol.values[i] - exact).abs() / exact.max(1.0);
        assert!(
            error <= bound * 1.000001,
            "state {i}: {} vs {exact}",
            sol.values[i]
        );
    }
}

/// One state earning 1 per step, discounted by `b`: `V = 1 / (1 - b)`. From 0, sweep `k` has
/// `V_k = (1 - b^k) / (1 - b)` and moves it by `b^(k-1)`, a relative change of about
/// `b^k (1 - b)`: with `b = 0.999`, the change falls below 1e-6 while the error is still
/// about 1000 times larger. The contraction bound `b / (1 - b)` times the change must go on
/// to the true tolerance.
#[test]
fn a_slowly_discounted_loop_is_solved_to_the_tolerance_of_its_exact_value() {
    let (b, tolerance) = (0.999, 1e-6);
    let mut model = ExplicitModel::new(1, 1, Objective::Maximize);
    model.add_choice(0, 0, 1.0, b, &[(0, 1.0)]);
    let sol = solve(&model, &options(Method::ValueIteration, tolerance)).unwrap();
    let exact = 1.0 / (1.0 - b);
    let bound = sol
        .error_bound
        .expect("every step is discounted: the contraction bound");
    assert!(bound <= tolerance, "bound {bound}");
    let error = (sol.values[0] - exact).abs() / exact;
    assert!(
        error <= tolerance,
        "{} vs {exact}: error {error}",
        sol.values[0]
    );
    // The residual alone would have stopped far earlier: the last change is much smaller.
    assert!(sol.residual < tolerance * 1e-2, "residual {}", sol.residual);
}

/// A bound is a claim about the distance to the solution, so it must hold for the midpoint of
/// interval iteration and for policy iteration's values too, where they give one.
#[test]
fn every_method_that_reports_a_bound_is_within_it() {
    let (n, q, tolerance) = (10, 0.05, 1e-7);
    let model = slow_chain(n, q);
    for method in [
        Method::ValueIteration,
        Method::PolicyIteration,
        Method::IntervalIteration,
    ] {
        let sol = solve(&model, &options(method, tolerance)).unwrap();
        let Some(bound) = sol.error_bound else {
            continue;
        };
        assert!(bound <= tolerance, "{method}: bound {bound}");
        for i in 0..n {
            let exact = (n - i) as f64 / q;
            let error = (sol.values[i] - exact).abs() / exact.max(1.0);
            assert!(error <= bound * 1.000001 + 1e-15, "{method}: state {i}");
        }
    }
}

/// A loop that costs nothing gives the shifted candidates no margin: the values must not get
/// a false bound. The model maximizes the probability of reaching the target: state 0 may
/// wait (stay) or toss a fair coin that reaches the target or returns; the exact value is 1.
#[test]
fn a_free_loop_gets_no_false_bound() {
    let mut model = ExplicitModel::new(2, 2, Objective::Maximize);
    // V(0) = max(wait: V(0), toss: 0.5 * 1 + 0.5 * V(0)) = 1.
    model.add_choice(0, 0, 0.0, 1.0, &[(0, 1.0)]);
    model.add_choice(0, 1, 0.0, 1.0, &[(1, 0.5), (0, 0.5)]);
    model.set_target(1, 1.0);
    let sol = solve(&model, &options(Method::ValueIteration, 1e-6)).unwrap();
    if let Some(bound) = sol.error_bound {
        assert!((sol.values[0] - 1.0).abs() <= bound, "false bound {bound}");
    }
}
