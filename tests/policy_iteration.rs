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
