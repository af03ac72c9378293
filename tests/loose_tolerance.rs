//! Interval iteration at loose tolerances on a model whose values are small (a newcomer's
//! 30 x 30 slip grid with step costs of 1e-5, found by a new-user check): its first policy,
//! from the constant bound swept to the tolerance itself, was a tie-broken crawl whose
//! expected steps could not be evaluated, and `--tolerance 1e-3` (or 1e-2, 1e-1) stopped with
//! "could not certify a bound"; 1e-4 and below worked. Each tolerance must now give bounds
//! that hold the value computed at 1e-9.

mod common;

use common::{compiled, lowered, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::Method;

const TINY_COSTS: &str = "system tiny_costs
const N = 30
state x: int in 0..N-1
state y: int in 0..N-1
target x == N-1 && y == 0
start x == 0 && y == N-1
action up { 0.8: y := y + 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 1e-5 * (1 + y)
action down { 0.8: y := y - 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 1e-5 * (1 + y)
action left { 0.8: x := x - 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 1e-5 * (1 + y)
action right { 0.8: x := x + 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 1e-5 * (1 + y)
";

#[test]
fn loose_tolerances_certify_bounds_that_hold_the_value() {
    let m = compiled(&lowered(TINY_COSTS, Use::Actions));
    let reference = solved_to(&m, Method::LinearProgram, 1e-12);
    for tolerance in [1e-1, 1e-2, 1e-3, 1e-4] {
        let sol = solved_to(&m, Method::IntervalIteration, tolerance);
        let gap = sol.error_bound.expect("a certified gap");
        assert!(gap <= tolerance, "tolerance {tolerance}: gap {gap}");
        let (lower, upper) = (sol.lower.unwrap(), sol.upper.unwrap());
        for (s, &v) in reference.values.iter().enumerate() {
            let slack = 1e-12 * v.abs().max(1.0);
            assert!(
                lower[s] <= v + slack && v <= upper[s] + slack,
                "tolerance {tolerance}, state {s}: {v} outside [{}, {}]",
                lower[s],
                upper[s]
            );
        }
    }
}
