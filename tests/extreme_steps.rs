//! Steps whose discount is within 1e-7 of 1, as a newcomer gets them from a fine time step or
//! a fast flow: value iteration then shrinks its error by only that factor a sweep, and the
//! state constraint's stay probabilities rise by `1 - discount` a sweep from 0. A run must
//! neither report an unproven iterate as converged nor call every state infeasible
//! (`docs/language.md`, "The honest stopping rule" and "State constraints").

mod common;

use common::{compiled, lowered};
use hybridc_compiler::model::Use;
use hybridc_runtime::{self as runtime, Method, SolveError, SolveOptions};

/// Two states that swap at a cost of 1e-8 a step, discounted by 0.9999999: by hand `V =
/// 1e-8 / (1 - 0.9999999) = 0.1` at both. Value iteration from 0 needs some 10^8 sweeps;
/// after the 100,000 of the limit its values are 0.002 and its residual 2e-8, below the
/// tolerance, which the old build reported as converged (exit 0, wrong by 50 times).
const SLOW_DISCOUNT: &str = "system slow_discount
state x: int in 0..1
discount 0.9999999
start x == 0
action flip { x := 1 - x } cost 1e-8
";

#[test]
fn value_iteration_at_its_limit_without_a_proof_is_not_converged() {
    let m = compiled(&lowered(SLOW_DISCOUNT, Use::Actions));
    let options = SolveOptions {
        tolerance: 1e-6,
        ..SolveOptions::default()
    };
    match runtime::solve(&m, &options) {
        Err(SolveError::NotConverged {
            residual, partial, ..
        }) => {
            assert!(residual <= options.tolerance, "the residual is small");
            assert!(!partial.converged);
            assert!(partial.error_bound.is_none());
            assert!(partial.values[0] < 0.01, "{}", partial.values[0]);
        }
        other => panic!(
            "not reported as stopped short: {:?}",
            other.map(|s| s.values)
        ),
    }
    let pi = runtime::solve(
        &m,
        &SolveOptions {
            method: Method::PolicyIteration,
            ..options
        },
    )
    .expect("policy iteration solves it");
    for v in &pi.values {
        assert!((v - 0.1).abs() <= 1e-6 * 0.1, "{v}");
    }
}

/// A flow fast against its grid: `x' = 1e6 u` on 11 points of [0, 1], so the automatic time
/// step is 2e-7 (two cells a step, exactly) and the discount `exp(-0.5 dt)` is 1 - 1e-7 a
/// step. Every state can bounce for ever, so every state is feasible; the old build's stay
/// probabilities, rising from 0 by 1e-7 a sweep, stood near 0.01 after the sweep limit, below
/// 1/2, and every value came out `inf`. By hand, the best policy bounces between 0 and 0.2
/// (the running cost `x^2 dt` taken at the start of each step): `V(0.2) = 0.04 dt / (1 -
/// b^2)`, `V(0) = b V(0.2)`, and from above it steps down: `V(x) = x^2 dt + b V(x - 0.2)`.
const FAST_FLOW: &str = "system fast_flow
state x: real in [0, 1]
control u in {-1, 1}
discount rate 0.5
flow { x' = 1e6 * u }
cost x^2
start x == 1
solve { grid x: 11 }
";

#[test]
fn a_fast_flow_bouncing_in_its_box_is_feasible_everywhere() {
    let m = compiled(&lowered(FAST_FLOW, Use::Actions));
    let sol = runtime::solve(
        &m,
        &SolveOptions {
            method: Method::PolicyIteration,
            tolerance: 1e-6,
            ..SolveOptions::default()
        },
    )
    .expect("solves");
    assert_eq!(sol.infeasible_states, 0);
    let dt = 2e-7f64;
    let b = (-0.5 * dt).exp();
    let mut exact = [0.0; 11];
    exact[2] = 0.04 * dt / (1.0 - b * b);
    exact[0] = b * exact[2];
    for i in 3..11 {
        let x = i as f64 / 10.0;
        exact[i] = x * x * dt + b * exact[i - 2];
    }
    for i in [0, 2, 4, 10] {
        let error = (sol.values[i] - exact[i]).abs() / exact[i];
        assert!(
            error <= 1e-6,
            "x = {}: {} against {}",
            i as f64 / 10.0,
            sol.values[i],
            exact[i]
        );
    }
}
