//! The honest stopping rule on models where every step costs something: there the proof
//! takes the greedy policy's reaching the target from the check itself, without a graph
//! search (`runtime/src/error_bound.rs`, `every_step_pays`). Checked on flow models written
//! the way a newcomer writes them (a state box the flow leaves, a target box), against
//! interval iteration's certified bounds (a second method, swept from both sides) and
//! against the closed-form minimum time.

mod common;

use common::{compiled, lowered, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::Method;

/// Minimum time to `|x| <= 0.05` at speed 1; at the ends of the box the push outwards leaves
/// it (not allowed). Exact time: `|x| - 0.05` outside the target.
const LINE: &str = "system line
state x: real in [-1, 1]
control u in {-1, 1}
target abs(x) <= 0.05
flow { x' = u }
cost 1
solve { grid x: 201; dt 0.01 }
";

/// The minimum-time double integrator on a coarse grid: most pushes near the edges leave
/// the box, and some corners cannot reach the target at all (infeasible).
const DOUBLE_INTEGRATOR: &str = "system double_integrator
state x: real in [-1, 1]
state v: real in [-1, 1]
control u in {-1, 0, 1}
target abs(x) <= 0.1 && abs(v) <= 0.1
flow { x' = v; v' = u }
cost 1
solve { grid x: 41; grid v: 41; dt 0.05 }
";

/// Value iteration's proven bound holds against interval iteration's certified bounds, state
/// by state; returns value iteration's values.
fn proven_within_certified_bounds(source: &str) -> (hybridc_ir::kernel::KernelIr, Vec<f64>) {
    let ir = lowered(source, Use::Actions);
    let kernel = compiled(&ir);
    let vi = solved_to(&kernel, Method::ValueIteration, 1e-6);
    let e = vi.error_bound.expect("value iteration proves a bound");
    assert!(e <= 1e-6, "bound {e}");
    let ii = solved_to(&kernel, Method::IntervalIteration, 1e-9);
    let (lower, upper) = (ii.lower.expect("lower"), ii.upper.expect("upper"));
    let mut finite = 0;
    for s in 0..vi.values.len() {
        let v = vi.values[s];
        if !v.is_finite() {
            assert_eq!(lower[s], v, "state {s}: infeasible in one method only");
            continue;
        }
        finite += 1;
        let slack = e * v.abs().max(1.0);
        assert!(
            lower[s] - slack <= v && v <= upper[s] + slack,
            "state {s}: {v} outside [{}, {}] by more than {slack}",
            lower[s],
            upper[s]
        );
    }
    assert!(finite > vi.values.len() / 2, "{finite} finite values");
    (ir, vi.values)
}

#[test]
fn the_line_is_proven_and_has_its_closed_form_minimum_time() {
    let (ir, values) = proven_within_certified_bounds(LINE);
    for i in 0..201u64 {
        let x = -1.0 + 0.01 * i as f64;
        let s = ir.layout.encode(0, &[i as i64]).expect("a state") as usize;
        let exact = (x.abs() - 0.05).max(0.0);
        // One time step (0.01) of discretization error at most.
        assert!(
            (values[s] - exact).abs() <= 0.0101,
            "x = {x}: {} against {exact}",
            values[s]
        );
    }
}

#[test]
fn the_double_integrator_whose_box_the_flow_leaves_is_proven() {
    proven_within_certified_bounds(DOUBLE_INTEGRATOR);
}
