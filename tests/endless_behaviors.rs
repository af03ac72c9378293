//! Behaviors whose runs never end from some starts, as a newcomer writes them: `repeat right
//! until x == 3` started beyond 3 pushes against the wall for ever (blocked moves do not end
//! it). Planned by macro models, such a run was a hard run-time error, while planned step by
//! step it was worth `inf`, or its discounted cost for ever (`docs/language.md`, behaviors).
//! Now both give the same values: a discounted endless run is worth its discounted cost for
//! ever, and an undiscounted one makes the behavior no choice where it starts.

mod common;

use common::{compiled, lowered};
use hybridc_compiler::behavior;
use hybridc_compiler::model::Use;
use hybridc_runtime::{Method, Model};

fn walk(discount: &str, left: f64, right: f64) -> String {
    format!(
        "system walk
{discount}
state x: int in 0..6
target x == 0
start x == 5
action left  {{ x := x - 1 }} cost {left}
action right {{ x := x + 1 }} cost {right}
behavior right_to_3 = repeat right until x == 3
behavior left_run   = repeat left until blocked
solve {{ use behaviors }}
"
    )
}

/// The values over behaviors, by macro models and step by step, which must agree.
fn values(source: &str) -> Vec<f64> {
    let ir = lowered(source, Use::Behaviors);
    let jit = compiled(&ir);
    let n = jit.num_states();
    let macros = behavior::planning_model_with(&jit, &ir, 10_000, usize::MAX).expect("plans");
    let steps = behavior::planning_model_with(&jit, &ir, 10_000, 0).expect("plans");
    let a = common::solved_exactly(&macros, Method::PolicyIteration);
    let b = common::solved_exactly(&steps, Method::ValueIteration);
    for s in 0..n {
        let (x, y) = (a.values[s], b.values[s]);
        assert!(
            x == y || (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "V(x={s}) = {x} by macro models, {y} step by step"
        );
    }
    a.values[..n].to_vec()
}

#[test]
fn an_undiscounted_endless_run_is_no_choice() {
    // From x >= 3 `right_to_3` never ends; `left_run` walks to the target at 1 a step.
    let v = values(&walk("", 1.0, 1.0));
    for (x, value) in v.iter().enumerate() {
        assert_eq!(*value, x as f64, "V(x={x})");
    }
}

#[test]
fn a_discounted_endless_run_is_worth_its_cost_for_ever() {
    // `discount 0.9`, left costs 0.5 a step and right 0.1. From x = 3 to 6 `right_to_3`
    // runs for ever at 0.1 a step: 0.1 / (1 - 0.9) = 1, cheaper than walking left to the
    // target (0.5 (1 - 0.9^x) / 0.1: 1.355 from 3). From 1 and 2 the walk left is cheaper:
    // 0.5 and 0.95, against 1 for walking right to 3 (where that run ends) and on.
    let v = values(&walk("discount 0.9", 0.5, 0.1));
    let exact = [0.0, 0.5, 0.95, 1.0, 1.0, 1.0, 1.0];
    for (x, (value, e)) in v.iter().zip(exact).enumerate() {
        assert!((value - e).abs() <= 1e-12, "V(x={x}) = {value} against {e}");
    }
}
