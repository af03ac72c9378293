//! Feedback behaviors (`hold CONTROL = LAW until COND`): values and macro steps pinned by hand.
//!
//! The model: x on [0, 2] with 21 grid points (h = 0.1), x' = u, dt = 0.1. Under u = 1 a
//! step moves exactly one cell, so interpolation is exact and every value is a finite sum:
//! - mode `a` (running cost 1, invariant x <= 1.2): a step ending at x >= 1 jumps to `b` at
//!   x = 1; mode `b` (running cost 2): the target is x >= 1.5.
//! - `run_a` holds u = 1 until `jumped`. From (a, x_i), i <= 9, it takes 10 - i steps at 0.1
//!   each and ends at (b, 1); from (a, 1.0) and (a, 1.1) one step. In `b` it runs to the
//!   target, 15 - i steps at 0.2 each.
//! - `half` holds u = 0.5 until `time >= 0.4`: four steps of half a cell, each split 1/2, 1/2
//!   between two grid points by interpolation, so it ends on a binomial(4, 1/2) spread of
//!   shifts 0..4 cells, at cost 4 * 0.2 = 0.8 in `b`. Per cell it costs twice as much as
//!   `run_a`, so the planner never picks it.
//!
//! Planning with behaviors only: V(a, x_i) = 0.1 (10 - i) + V(b, 1.0) = 0.1 (10 - i) + 1.0,
//! V(a, 1.0) = V(a, 1.1) = 0.1 + 1.0, and V(b, x_i) = 0.2 (15 - i) below the target.

mod common;

use common::{METHODS, assert_success, chosen, compiled, lowered, solved_exactly};
use hybridc_compiler::{behavior, lower, model::Use};
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::Model;

const LINE: &str = "system hold_line
state x: real in [0, 2]
control u: real in [0, 1]
mode a {
  invariant x <= 1.2
  flow { x' = u }
  cost 1
  jump when x >= 1 -> b { x := 1 }
}
mode b {
  flow { x' = u }
  cost 2
}
target x >= 1.5
behavior run_a = hold u = 1 until jumped
behavior half = hold u = 0.5 until time >= 0.4
solve { grid x: 21; control u: 3; dt 0.1; use behaviors }
";

fn state(ir: &lower::KernelIr, mode: usize, i: i64) -> usize {
    ir.layout.encode(mode, &[i]).expect("in range") as usize
}

#[test]
fn hold_behaviors_plan_to_the_hand_computed_values_for_every_method_and_both_evaluators() {
    let ir = lowered(LINE, Use::Behaviors);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    let mut expected: Vec<(usize, f64, &str)> = Vec::new();
    for i in 0..=9 {
        expected.push((state(&ir, 0, i), 0.1 * (10 - i) as f64 + 1.0, "run_a"));
    }
    for i in [10, 11] {
        expected.push((state(&ir, 0, i), 1.1, "run_a"));
    }
    for i in 0..=14 {
        expected.push((state(&ir, 1, i), 0.2 * (15 - i) as f64, "run_a"));
    }
    for i in 15..=20 {
        expected.push((state(&ir, 1, i), 0.0, ""));
    }
    for (name, sim) in [
        ("compiled", &jit as &dyn behavior::Stepper),
        ("interpreted", &interp),
    ] {
        let planning = behavior::planning_model(sim, &ir, 10_000).expect("behavior models");
        for method in METHODS {
            let sol = solved_exactly(&planning, method);
            for &(s, value, action) in &expected {
                assert!(
                    (sol.values[s] - value).abs() < 1e-9,
                    "{name} {method}: V{} = {} (want {value})",
                    ir.layout.state_name(s as u64),
                    sol.values[s]
                );
                assert_eq!(
                    chosen(&planning, &sol, s),
                    action,
                    "{name} {method}: policy at {s}"
                );
            }
        }
    }
}

#[test]
fn a_held_law_steps_through_interpolation_and_ends_on_time_or_on_a_jump() {
    let ir = lowered(LINE, Use::Behaviors);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    let half = ir.behaviors.iter().position(|b| b.name == "half").unwrap();
    let run_a = ir.behaviors.iter().position(|b| b.name == "run_a").unwrap();
    for sim in [&jit as &dyn behavior::Stepper, &interp] {
        // `half` from (b, 0.5): four half-cell steps, a binomial(4, 1/2) spread.
        let m = behavior::macro_step(sim, &ir, half, state(&ir, 1, 5), 10_000)
            .expect("runs")
            .expect("starts");
        assert!((m.cost - 0.8).abs() < 1e-12, "cost {}", m.cost);
        assert!((m.discount - 1.0).abs() < 1e-12);
        assert!((m.steps - 4.0).abs() < 1e-12);
        let binomial = [1.0, 4.0, 6.0, 4.0, 1.0].map(|c| c / 16.0);
        assert_eq!(m.ends.len(), 5, "{:?}", m.ends);
        for (k, p) in binomial.iter().enumerate() {
            let s = state(&ir, 1, 5 + k as i64);
            let got = m.ends.iter().find(|(t, _)| *t == s).map_or(0.0, |e| e.1);
            assert!((got - p).abs() < 1e-12, "shift {k}: {got} (want {p})");
        }
        // `run_a` from (a, 0.5): five steps of one cell, the last one jumps to (b, 1).
        let m = behavior::macro_step(sim, &ir, run_a, state(&ir, 0, 5), 10_000)
            .expect("runs")
            .expect("starts");
        assert!((m.cost - 0.5).abs() < 1e-12, "cost {}", m.cost);
        assert_eq!(m.ends.len(), 1);
        assert_eq!(m.ends[0].0, state(&ir, 1, 10));
        assert!((m.ends[0].1 - 1.0).abs() < 1e-12);
        assert!((m.steps - 5.0).abs() < 1e-12);
    }
}

#[test]
fn compiled_termination_conditions_with_time_and_jumped_equal_the_interpreted_ones() {
    let ir = lowered(
        &LINE.replace(
            "until time >= 0.4",
            "until (time >= 0.25 && !jumped) || (in b && x > 0.75 && steps > 2)",
        ),
        Use::Behaviors,
    );
    let lasts = [(false, false), (false, true), (true, false)]
        .map(|(blocked, jumped)| behavior::LastStep { blocked, jumped });
    let ends = common::until_agrees(&ir, &lasts, &[1, 2, 3, 7]);
    assert!(ends > 0, "the condition holds somewhere");
}

#[test]
fn a_law_outside_its_control_range_gives_no_step_and_a_warning() {
    let source = LINE.replace("hold u = 0.5", "hold u = 2 * x");
    let model = common::checked(&source);
    let ir = lower::lower(&model, Use::Behaviors).expect("lowers");
    let warnings = lower::warnings(&model, &ir);
    assert!(
        warnings.iter().any(|w| w.code == "W0005"
            && w.message.contains("`half`")
            && w.message.contains("outside [0, 1]")),
        "{warnings:?}"
    );
    let jit = compiled(&ir);
    let half = ir.behaviors.iter().position(|b| b.name == "half").unwrap();
    // u = 2 x is in [0, 1] for x <= 0.5 only: the behavior starts there and nowhere above.
    for i in 0..=20 {
        let starts = behavior::macro_step(&jit, &ir, half, state(&ir, 1, i), 10_000)
            .expect("runs")
            .is_some();
        assert_eq!(starts, i <= 5, "start at x index {i}");
    }
}

#[test]
fn hold_behaviors_that_cannot_run_are_refused_with_the_reason() {
    let cases = [
        (
            "system s\nstate x: int in 0..3\ncontrol u: real in [0, 1]\ntarget x == 3\n\
             action go { x := x + 1 } cost 1\nbehavior b = hold u = 1 until x == 3\n",
            "no flow",
        ),
        (
            LINE.replace("flow { x' = u }\n  cost 2", "flow { x' = u * w }\n  cost 2")
                .replace(
                    "control u: real in [0, 1]",
                    "control u: real in [0, 1]\ncontrol w: real in [0, 1]",
                )
                .leak(),
            "also reads the control `w`",
        ),
        (
            LINE.replace(
                "mode b {\n  flow { x' = u }\n  cost 2\n}",
                "mode b {\n  cost 2\n}",
            )
            .replace("hold u = 1 until", "hold u = 1 in b until")
            .leak(),
            "which has no flow",
        ),
    ];
    for (source, reason) in cases {
        // `check` already refuses them (H0039), as `run` would.
        let front = common::front(source);
        assert!(front.model.is_none(), "{reason}");
        assert!(
            front
                .diagnostics
                .iter()
                .any(|d| d.code == "H0039" && d.message.contains(reason)),
            "{:?}",
            front.diagnostics
        );
    }
}

/// The kernel IR of the hold model: the behaviors' own flow steps (after the choices, with
/// the law in place of the control and mutually exclusive jump guards) and which steps each
/// behavior takes in each mode.
#[test]
fn the_kernel_of_hold_behaviors_is_reviewed() {
    let ir = lowered(LINE, Use::Behaviors);
    insta::assert_snapshot!("hold_line_kernel", hybridc_ir::print::print_kernel(&ir));
    // Two jumps that can hold at once: the primitive flow steps offer each, a behavior's step
    // takes the first declared (its second jump's guard excludes the first's).
    let two = LINE.replace(
        "jump when x >= 1 -> b { x := 1 }",
        "jump when x >= 1 -> b { x := 1 }\n  jump far when x >= 1.05 -> b { x := 1.4 }",
    );
    let ir = lowered(&two, Use::Behaviors);
    let text = hybridc_ir::print::print_kernel(&ir);
    // Each choice block: its header line and the lines under it (bindings, guard, branches).
    let run_a_steps: Vec<String> = text
        .split("\n  choice #")
        .filter(|b| {
            let header = b.lines().next().unwrap_or("");
            header.contains("run_a:step") && header.contains("in mode a")
        })
        .map(|b| {
            b.lines()
                .enumerate()
                .take_while(|(i, l)| *i == 0 || l.starts_with("    "))
                .map(|(_, l)| l)
                .collect::<Vec<_>>()
                .join("\n")
        })
        .collect();
    assert_eq!(run_a_steps.len(), 3, "{run_a_steps:#?}");
    assert!(
        run_a_steps[2].contains("run_a:step:jump:far") && run_a_steps[2].contains("(!("),
        "{}",
        run_a_steps[2]
    );
    insta::assert_snapshot!("hold_two_jumps_kernel", text);
}

/// Learning over hold behaviors: intra-option Q-learning with alpha 1 on this deterministic
/// model reaches the planned values.
#[test]
fn learning_over_hold_behaviors_reaches_the_planned_values() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("line.hyb");
    std::fs::write(&file, LINE).expect("write");
    let out = dir.path().join("out");
    let (file, out) = (file.display().to_string(), out.display().to_string());
    let r = common::hybridc(&[
        "learn",
        &file,
        "--algorithm",
        "intra_option",
        "--episodes",
        "2000",
        "--epsilon",
        "0.3",
        "--alpha",
        "1",
        "--seed",
        "3",
        "--out",
        &out,
    ]);
    assert_success(&r, "learn");
    let curve =
        std::fs::read_to_string(std::path::Path::new(&out).join("curve.csv")).expect("curve.csv");
    let rms = common::final_rms_error(&curve);
    assert!(rms < 1e-9, "final rms error {rms}");
}

/// A ring whose `hold` behavior ends on interpolation corners whose weights sum to
/// 1.0000000000000002: without a discount every macro step's discount is 1 (to rounding, and
/// never above), and the
/// planning model used to be refused with "the discount 1.0000000000000002 is outside [0, 1]"
/// at (mode=a, th=-pi, v=0.5).
const RING: &str = "system ring
const PI = 3.141592653589793
state th: real in [-PI, PI]
state v: real in [0, 2]
control u in {-1, 0, 1}
mode a {
  flow { th' = v; v' = u }
  cost 1
  jump stop when v >= 2 -> b { v := v - 3; th := th + PI }
  switch turn -> a { th := any in [th - 1, th + 1] } cost 0.5
}
mode b {
  flow { th' = -1 }
  cost 1
}
target abs(th) <= 0.2
behavior spin = hold u = 1 until jumped || time >= 1
solve { grid th: 12; grid v: 5; dt 0.3 }
";

#[test]
fn an_undiscounted_macro_step_has_discount_one_despite_rounded_weights() {
    let ir = lowered(RING, Use::All);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for sim in [&jit as &dyn behavior::Stepper, &interp] {
        for s in 0..sim.num_states() {
            if let Some(m) = behavior::macro_step(sim, &ir, 0, s, 10_000).expect("runs") {
                let at = ir.layout.state_name(s as u64);
                assert!(m.discount <= 1.0, "{} at {at}", m.discount);
                assert!(1.0 - m.discount < 1e-12, "{} at {at}", m.discount);
            }
        }
        behavior::planning_model(sim, &ir, 10_000).expect("a valid planning model");
    }
    // No grid point of th (2 pi / 11 apart, the nearest to 0 at +-0.286) lies in the target
    // |th| <= 0.2, and nothing discounts: planning needs a target on the grid (with the
    // macro discounts exactly 1 the solver says so; the ends' mass lacking a few ulps used to
    // pass for a discount). With |th| <= 0.3 the two nearest points are targets.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("ring.hyb");
    std::fs::write(&file, RING.replace("abs(th) <= 0.2", "abs(th) <= 0.3")).unwrap();
    let o = common::hybridc(&["run", file.to_str().unwrap()]);
    assert_success(&o, "run ring.hyb");
}

/// A minimum-time double integrator: no discount, cost 1 per unit of time, a target box, a
/// PD law (ending on `time`, so enumerated) and two bang laws (by the dynamic programme),
/// every step interpolated. Issue 14 found such models refused ("the discount
/// 1.0000000000000002 is outside [0, 1]").
const MIN_TIME: &str = "system min_time
state x: real in [-2, 2]
state v: real in [-2, 2]
control u: real in [-1, 1]
flow { x' = v; v' = u }
cost 1
target abs(x) <= 0.25 && abs(v) <= 0.25
start x == 1 && v == 0
behavior pd = hold u = clamp(-x - 1.5 * v, -1, 1) until abs(v) <= 0.1 || time >= 2
behavior push = hold u = 1 until v >= 1
behavior pull = hold u = -1 until v <= -1
solve { grid x: 21; grid v: 21; control u: 3; dt 0.2; use behaviors }
";

/// Without a discount every macro step's discount is exactly 1 and its end probabilities sum
/// to 1 within 1e-12 (the documented epsilon: rounding of the interpolation weights); the
/// model plans, and planning over actions and behaviors together is at least as good as over
/// either alone (a minimum over more choices) at every state where both are finite.
#[test]
fn a_minimum_time_model_with_hold_laws_plans_with_unit_discounts() {
    let ir = lowered(MIN_TIME, Use::All);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for sim in [&jit as &dyn behavior::Stepper, &interp] {
        let mut started = 0;
        for b in 0..ir.behaviors.len() {
            for s in 0..sim.num_states() {
                let Some(m) = behavior::macro_step(sim, &ir, b, s, 10_000).expect("runs") else {
                    continue;
                };
                started += 1;
                let at = ir.layout.state_name(s as u64);
                assert_eq!(m.discount, 1.0, "`{}` at {at}", ir.behaviors[b].name);
                let total: f64 = m.ends.iter().map(|e| e.1).sum();
                assert!((total - 1.0).abs() <= 1e-12, "{total} at {at}");
                assert!(m.ends.iter().all(|e| e.1 >= 0.0), "at {at}");
            }
        }
        assert!(started > 300, "{started} starts");
    }
    let all = behavior::planning_model(&jit, &ir, 10_000).expect("plans");
    let only = lowered(MIN_TIME, Use::Behaviors);
    let only_jit = compiled(&only);
    let behaviors = behavior::planning_model(&only_jit, &only, 10_000).expect("plans");
    let actions_ir = lowered(MIN_TIME, Use::Actions);
    let actions = compiled(&actions_ir);
    let method = hybridc_runtime::Method::ValueIteration;
    let v_all = common::solved_to(&all, method, 1e-10).values;
    let v_beh = common::solved_to(&behaviors, method, 1e-10).values;
    let v_act = common::solved_to(&actions, method, 1e-10).values;
    let start = state2(&ir, 15, 10);
    assert!(
        v_beh[start].is_finite() && v_beh[start] > 0.0,
        "{}",
        v_beh[start]
    );
    let mut compared = 0;
    for s in 0..jit.num_states() {
        for (other, name) in [(&v_beh, "behaviors"), (&v_act, "actions")] {
            if v_all[s].is_finite() && other[s].is_finite() {
                compared += 1;
                assert!(
                    v_all[s] <= other[s] + 1e-7 * other[s].abs().max(1.0),
                    "{}: all {} > {name} {}",
                    ir.layout.state_name(s as u64),
                    v_all[s],
                    other[s]
                );
            }
        }
    }
    assert!(compared > 400, "{compared}");
}

/// The same model learns: SMDP Q-learning over the behaviors runs to its end and reports a
/// finite error against the planned values.
#[test]
fn a_minimum_time_model_with_hold_laws_learns() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("min_time.hyb");
    std::fs::write(&file, MIN_TIME).expect("write");
    let out = dir.path().join("out");
    let (file, out) = (file.display().to_string(), out.display().to_string());
    for algorithm in ["smdp_q", "q_learning"] {
        let r = common::hybridc(&[
            "learn",
            &file,
            "--algorithm",
            algorithm,
            "--episodes",
            "500",
            "--seed",
            "5",
            "--out",
            &out,
        ]);
        assert_success(&r, algorithm);
        let curve = std::fs::read_to_string(std::path::Path::new(&out).join("curve.csv"))
            .expect("curve.csv");
        assert!(common::final_rms_error(&curve).is_finite(), "{algorithm}");
    }
}

fn state2(ir: &lower::KernelIr, i: i64, j: i64) -> usize {
    ir.layout.encode(0, &[i, j]).expect("in range") as usize
}
