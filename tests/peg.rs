//! The peg-in-hole problem with primitive actions: every optimal value pinned.
//!
//! The values were computed by hand from the Bellman equation V(s) = max_a [r(s,a) + 0.9 V(s')]
//! with V(goal) = 1000, working outward from the hole (and agree with Storm on the PRISM
//! export; see tests/storm_check.py):
//! - (3,2): `down` reaches the goal: -1 + 0.9 * 1000 = 899.
//! - (3,3): `down` to (3,2): -1 + 0.9 * 899 = 808.1.
//! - (2,2): `right` slides along the surface to (3,2): -5 + 0.9 * 899 = 804.1 (the alternative
//!   `up` to (2,3) then over is worth less: -1 + 0.9 * 726.29 = 652.661).
//! - (1,2): `right` to (2,2): -5 + 0.9 * 804.1 = 718.69.
//! - (2,3): `right` to (3,3): -1 + 0.9 * 808.1 = 726.29, better than `down` to (2,2):
//!   -1 + 0.9 * 804.1 = 722.69.
//! - (1,3): `right` to (2,3): -1 + 0.9 * 726.29 = 652.661, better than `down` to (1,2):
//!   -1 + 0.9 * 718.69 = 645.821.
//! - x = 4, 5 mirror x = 2, 1 with `left`.

mod common;

use common::{METHODS, chosen, compiled, example, lowered, solved_exactly};
use hybridc_compiler::{behavior, lower, model::Use};
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::{Method, Model};

const TABLE: [((i64, i64), f64, &str); 11] = [
    ((1, 2), 718.69, "right"),
    ((1, 3), 652.661, "right"),
    ((2, 2), 804.1, "right"),
    ((2, 3), 726.29, "right"),
    ((3, 1), 1000.0, ""),
    ((3, 2), 899.0, "down"),
    ((3, 3), 808.1, "down"),
    ((4, 2), 804.1, "left"),
    ((4, 3), 726.29, "left"),
    ((5, 2), 718.69, "left"),
    ((5, 3), 652.661, "left"),
];

fn peg() -> lower::KernelIr {
    peg_with(Use::Actions)
}

fn peg_with(use_: Use) -> lower::KernelIr {
    lowered(&example("peg_in_hole"), use_)
}

fn check_table(name: &str, ir: &lower::KernelIr, model: &dyn Model, method: Method) {
    let sol = solved_exactly(model, method);
    let interp = Interpreter::new(ir.clone());
    let existing = (0..model.num_states())
        .filter(|s| interp.state_exists(*s).expect("evaluates"))
        .count();
    assert_eq!(existing, 11, "the peg can occupy 11 cells");
    for ((x, z), value, action) in TABLE {
        let s = ir.layout.encode(0, &[x, z]).expect("in range") as usize;
        assert!(
            (sol.values[s] - value).abs() < 1e-9,
            "{name} {method}: V(x={x}, z={z}) = {} (want {value})",
            sol.values[s]
        );
        assert_eq!(
            chosen(model, &sol, s),
            action,
            "{name} {method}: policy at (x={x}, z={z})"
        );
    }
}

#[test]
fn every_peg_value_is_pinned_for_every_method_and_both_evaluators() {
    let ir = peg();
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for method in METHODS {
        check_table("compiled", &ir, &jit, method);
        check_table("interpreted", &ir, &interp, method);
    }
}

/// The same peg planned over the four behaviors alone (problem 2). Computed by hand from the
/// semi-MDP equation V(s) = max_b [R(s,b) + 0.9^k V(end)], k the behavior's steps:
/// - (3,2): `down_to_contact` reaches the goal: -1 + 0.9 * 1000 = 899 (as with actions).
/// - (2,2): `right_to_contact` slides to (3,2) and feels the hole there: -5 + 0.9 * 899 = 804.1.
/// - (1,2): `right_to_contact` slides two cells: -5 - 0.9 * 5 + 0.81 * 899 = 718.69.
/// - (3,3): `down_to_contact` stops over the hole at (3,2): -1 + 0.9 * 899 = 808.1.
/// - (2,3): `down_to_contact` moves to (2,2), then pushes into the part (blocked, paid):
///   -1 - 0.9 + 0.81 * 804.1 = 649.421, where `right` would have given 726.29: a horizontal
///   behavior at height 3 runs to the wall, never feeling the hole below.
/// - (1,3): the same way down: -1.9 + 0.81 * 718.69 = 580.2389 (optimal: 652.661).
///
/// Values differ from the optimal ones exactly in the four off-centre cells of height 3.
const BEHAVIOR_TABLE: [((i64, i64), f64, &str); 11] = [
    ((1, 2), 718.69, "right_to_contact"),
    ((1, 3), 580.2389, "down_to_contact"),
    ((2, 2), 804.1, "right_to_contact"),
    ((2, 3), 649.421, "down_to_contact"),
    ((3, 1), 1000.0, ""),
    ((3, 2), 899.0, "down_to_contact"),
    ((3, 3), 808.1, "down_to_contact"),
    ((4, 2), 804.1, "left_to_contact"),
    ((4, 3), 649.421, "down_to_contact"),
    ((5, 2), 718.69, "left_to_contact"),
    ((5, 3), 580.2389, "down_to_contact"),
];

#[test]
fn every_peg_value_planned_with_behaviors_is_pinned_and_differs_where_expected() {
    let ir = peg_with(Use::Behaviors);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    let compiled_model = behavior::planning_model(&jit, &ir, 10_000).expect("behavior models");
    let interpreted_model =
        behavior::planning_model(&interp, &ir, 10_000).expect("behavior models");
    for (name, model) in [
        ("compiled", &compiled_model),
        ("interpreted", &interpreted_model),
    ] {
        for method in METHODS {
            let sol = solved_exactly(model, method);
            for (((x, z), value, action), (_, optimal, _)) in
                BEHAVIOR_TABLE.iter().zip(TABLE.iter())
            {
                let s = ir.layout.encode(0, &[*x, *z]).expect("in range") as usize;
                assert!(
                    (sol.values[s] - value).abs() < 1e-9,
                    "{name} {method}: V(x={x}, z={z}) = {}",
                    sol.values[s]
                );
                assert_eq!(
                    chosen(model, &sol, s),
                    *action,
                    "{name} {method}: behavior at (x={x}, z={z})"
                );
                let differs = (value - optimal).abs() > 1e-9;
                assert_eq!(
                    differs,
                    *z == 3 && *x != 3,
                    "the price of behaviors shows at (x={x}, z={z}) only off-centre at height 3"
                );
            }
        }
    }
}

#[test]
fn a_behavior_that_never_ends_is_no_choice_and_one_past_its_step_limit_is_an_error() {
    // `loiter` repeats a step that stays put until x == 2: from x = 0 and 1 its run never
    // ends, undiscounted, so it is no choice there (a run worth `inf`); from x = 2 it ends
    // after one step. The values are those of `go` alone: 3 - x.
    let source = "system s\nstate x: int in 0..3\ntarget x == 3\naction stay { x := x } cost 1\n\
                  action go { x := x + 1 } cost 1\nbehavior loiter = repeat stay until x == 2\n\
                  solve { use all; max_steps 50 }\n";
    let model = common::checked(source);
    let ir = lower::lower(&model, Use::All).expect("lowers");
    let jit = compiled(&ir);
    let plan = behavior::planning_model(&jit, &ir, model.solve.max_steps).expect("plans");
    let sol = solved_exactly(&plan, Method::ValueIteration);
    assert_eq!(sol.values, [3.0, 2.0, 1.0, 0.0]);
    let loiter = (0..plan.num_choices() as u32)
        .find(|&c| plan.choice_name(c) == "loiter")
        .expect("loiter");
    let mut buf = Vec::new();
    let offered: Vec<bool> = (0..3)
        .map(|s| {
            plan.successors(s, loiter, &mut buf)
                .expect("steps")
                .is_some()
        })
        .collect();
    assert_eq!(offered, [false, false, true]);
    // A run that reads `steps` is enumerated step by step, and one still going at the limit
    // is the error that names the behavior and its start.
    let counted = source.replace("until x == 2", "until steps >= 100");
    let model = common::checked(&counted);
    let ir = lower::lower(&model, Use::All).expect("lowers");
    let jit = compiled(&ir);
    let err = behavior::planning_model(&jit, &ir, model.solve.max_steps).expect_err("limit");
    assert!(
        err.message.contains("`loiter`")
            && err.message.contains("(x=0)")
            && err.message.contains("50 steps"),
        "{}",
        err.message
    );
}

#[test]
fn compiled_termination_conditions_equal_the_interpreted_ones() {
    let lasts = [false, true].map(|blocked| behavior::LastStep {
        blocked,
        jumped: false,
    });
    common::until_agrees(&peg_with(Use::Behaviors), &lasts, &[1, 2, 7]);
}
