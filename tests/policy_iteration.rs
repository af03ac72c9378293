//! Policy iteration above `exact_threshold` states evaluates each policy by Gauss-Seidel to a
//! small residual, which on a slowly mixing chain leaves an error far above it (5e-5 here,
//! before the values were swept on to a proof); the values it reports must still be within
//! the tolerance (`docs/language.md`, "Solvers"). The reference values come from policy
//! iteration with sparse LU evaluations in scipy (`tests/policy_iteration/reference.py`).

mod common;

use common::{compiled, lowered};
use hybridc_compiler::model::Use;
use hybridc_runtime::{self as runtime, Method, SolveOptions};

/// A random walk with resets, as a newcomer wrote it: `walk` on or back, `run` three on that
/// resets to 0 one time in a hundred and otherwise may do nothing, and a `lucky` gamble that
/// jumps to the end with probability x / N and resets otherwise. 3001 states.
const RESET_WALK: &str = "system reset_walk
const N = 3000
const R = 0.01
state x: int in 0..N
target x == N
start x == 0
action walk { 0.6: x := x + 1 | 0.4: x := max(x - 1, 0) } cost 1
action run  { 0.7: x := x + 3 | 0.3 - R: | R: x := 0 } cost 1
action lucky { x / N: x := N | 1 - x / N: x := 0 } cost 5
";

/// The exact values at x = 0, 1500 and 2999 (`tests/policy_iteration/reference.py`).
const EXACT: [(usize, f64); 3] = [
    (0, 1890.1238290863002),
    (1500, 950.0619145431501),
    (2999, 3.2926576482286953),
];

#[test]
fn iterative_evaluations_end_within_the_tolerance() {
    let m = compiled(&lowered(RESET_WALK, Use::Actions));
    let options = SolveOptions {
        method: Method::PolicyIteration,
        ..SolveOptions::default()
    };
    assert!(
        options.exact_threshold < 3001,
        "the default evaluates iteratively here"
    );
    let got = runtime::solve(&m, &options).expect("solves");
    assert_eq!(
        got.error_bound,
        Some(options.tolerance),
        "the values are proven"
    );
    for (s, exact) in EXACT {
        let error = (got.values[s] - exact).abs() / exact;
        assert!(
            error <= options.tolerance,
            "x = {s}: {} against {exact}, {error:.1e} off",
            got.values[s]
        );
    }
}

/// A newcomer's model where every move costs 0.001 beside a free `wait`, and a band of
/// failure (terminal cost 100) can only be crossed by a slow `creep` up the corridor x = 7:
/// every state below the band is worth about 53.8, and neighbours differ by about 0.001.
/// The warm start's residual (1e-4 relative, 5e-3 here) is wider than those differences, so
/// where the warm policy waited, every move is tied; the repair took the first tie it found,
/// and took `right` along y = 3, away from the corridor, into the wall: a proper policy
/// whose expected steps are astronomical (0.8 against the way out over 50 cells). The old
/// build's first evaluation did not converge in 100,000 sweeps. The repair now takes the
/// ready ties best value first.
const FAIL_COST: &str = "system fail_cost
const N = 60
state x: int in 0..N-1
state y: int in 0..N-1
target x == N-1 && y == N-1
target y >= 5 && y <= 9 && x != 7 cost 100
start x == 0 && y == 0
action up { 0.8: y := y + 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 0.001
action down { 0.8: y := y - 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 0.001
action left { 0.8: x := x - 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 0.001
action right { 0.8: x := x + 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 0.001
action wait { } cost 0
action creep when x == 7 { 0.3: y := y + 1 | 0.65: | 0.05: x := x - 1 } cost 0.001
";

/// V(0, 0) from the new-user check's independent solver: policy iteration over proper
/// policies with sparse LU evaluations in scipy, written from the model's description.
const FAIL_COST_EXACT: f64 = 53.818863722948315;

#[test]
fn ties_in_a_flat_region_are_repaired_towards_the_way_out() {
    let m = compiled(&lowered(FAIL_COST, Use::Actions));
    let options = SolveOptions {
        method: Method::PolicyIteration,
        ..SolveOptions::default()
    };
    let got = runtime::solve(&m, &options).expect("solves");
    assert_eq!(got.error_bound, Some(options.tolerance), "proven");
    assert!(got.iterations <= 3, "{} improvements", got.iterations);
    let error = (got.values[0] - FAIL_COST_EXACT).abs() / FAIL_COST_EXACT;
    assert!(
        error <= options.tolerance,
        "{} against {FAIL_COST_EXACT}",
        got.values[0]
    );
}
