//! One small model per construct of the language, its source inline: a snapshot of its
//! kernel IR print (reviewed by hand against the source: guards, costs, discounts, branches,
//! start/exists/target/terminal), and where the construct decides values, the solved values
//! and policy pinned, each verified independently in a comment (a hand computation or a
//! closed form). Values are solved by the compiled kernels and by the interpreter, which
//! must agree.

mod common;

use common::{chosen, compiled, lowered, solved_exactly};
use hybridc_compiler::behavior::{self, MacroStep};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::print::print_kernel;
use hybridc_jit::CompiledKernel;

use hybridc_runtime::{Method, Model, Solution};

/// The kernel IR of `source` (planning over `use_`), its print snapshotted as `name` with
/// the source as the snapshot's description.
fn kernel(name: &str, source: &str, use_: Use) -> KernelIr {
    let ir = lowered(source, use_);
    let mut settings = insta::Settings::clone_current();
    settings.set_description(source);
    settings.bind(|| insta::assert_snapshot!(name.to_string(), print_kernel(&ir)));
    ir
}

/// The compiled kernels and their solution of the primitive model, after checking that the
/// interpreter's solution has the same values and policy.
fn solve(ir: &KernelIr) -> (CompiledKernel, Solution) {
    let jit = compiled(ir);
    let interp = Interpreter::new(ir.clone());
    let a = solved_exactly(&jit, Method::ValueIteration);
    let b = solved_exactly(&interp, Method::ValueIteration);
    for s in 0..a.values.len() {
        let (x, y) = (a.values[s], b.values[s]);
        assert!(x == y || (x - y).abs() < 1e-12, "state {s}: {x} vs {y}");
    }
    assert_eq!(a.policy, b.policy);
    (jit, a)
}

/// The macro step of behavior 0 from the state at `at` (mode 0), by the compiled kernels, and
/// the planning model over the behaviors with its solution.
fn plan_behaviors(ir: &KernelIr, at: &[i64]) -> (MacroStep, behavior::PlanningModel, Solution) {
    let jit = compiled(ir);
    let m = behavior::macro_step(&jit, ir, 0, state(ir, 0, at), 10_000)
        .expect("runs")
        .expect("starts");
    let planning = behavior::planning_model(&jit, ir, 10_000).expect("behavior models");
    let sol = solved_exactly(&planning, Method::ValueIteration);
    (m, planning, sol)
}

/// The state of mode `mode` at coordinates `at` (grid indices on real axes).
fn state(ir: &KernelIr, mode: usize, at: &[i64]) -> usize {
    ir.layout.encode(mode, at).expect("in range") as usize
}

/// Asserts `V(state) = value` (to 1e-9) and the policy's choice there.
fn assert_value(
    ir: &KernelIr,
    sol: &Solution,
    m: &dyn Model,
    at: (usize, &[i64]),
    want: (f64, &str),
) {
    let s = state(ir, at.0, at.1);
    let name = ir.layout.state_name(s as u64);
    assert!(
        (sol.values[s] - want.0).abs() < 1e-9,
        "V{name} = {} (want {})",
        sol.values[s],
        want.0
    );
    assert_eq!(chosen(m, sol, s), want.1, "policy at {name}");
}

/// The start states of the IR, by the interpreter.
fn start_states(ir: &KernelIr) -> Vec<usize> {
    let interp = Interpreter::new(ir.clone());
    interp.start_states(&interp.existing_states())
}

/// A discrete action with three probabilistic branches, one of which stays put. Bellman
/// equation by hand, targets x = 3 and x = 4 worth 0:
/// V(2) = 1 + 0.1 V(2) (both moves reach a target) = 1 / 0.9 = 10/9;
/// V(1) = (1 + 0.6 V(2) + 0.3 V(3)) / 0.9 = (1 + 2/3) / 0.9 = 50/27;
/// V(0) = (1 + 0.6 V(1) + 0.3 V(2)) / 0.9 = (1 + 10/9 + 1/3) / 0.9 = 220/81.
#[test]
fn a_discrete_action_with_probabilistic_branches() {
    let ir = kernel(
        "probabilistic_action",
        "system dice
state x: int in 0..4
target x >= 3
action go { 0.6: x := x + 1 | 0.3: x := x + 2 | 0.1: } cost 1
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (0, &[2]), (10.0 / 9.0, "go"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (50.0 / 27.0, "go"));
    assert_value(&ir, &sol, &jit, (0, &[0]), (220.0 / 81.0, "go"));
    assert_value(&ir, &sol, &jit, (0, &[3]), (0.0, ""));
}

/// A move out of the variable's range is blocked: the state stays and the cost is paid.
/// With discount 0.5 and cost x: V(2) = 2 + 0.5 V(2) (blocked) = 4, V(1) = 1 + 0.5 V(2) = 3,
/// V(0) = 0 + 0.5 V(1) = 1.5.
#[test]
fn a_blocked_move_stays_and_pays() {
    let ir = kernel(
        "blocked_move",
        "system wall
state x: int in 0..2
discount 0.5
action push { x := x + 1 } cost x
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (0, &[2]), (4.0, "push"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (3.0, "push"));
    assert_value(&ir, &sol, &jit, (0, &[0]), (1.5, "push"));
    // The successor of `push` at x = 2 is x = 2 itself, marked blocked.
    let interp = Interpreter::new(ir.clone());
    let mut out = Vec::new();
    let s = state(&ir, 0, &[2]);
    let step = interp
        .successors_blocked(s, 0, &mut out)
        .expect("evaluates")
        .expect("allowed");
    assert_eq!(out, vec![(s, 1.0, true)]);
    assert_eq!((step.cost, step.discount), (2.0, 0.5));
}

/// A forbidden state does not exist, and a move into it is blocked. x = 2 is forbidden, so
/// from x = 1 `right` stays (cost 1 each time: never optimal) and `hop` (cost 3) lands on 3:
/// V(4) = 0, V(3) = 1 (`right`), V(1) = 3 + V(3) = 4 (`hop`), V(0) = 1 + V(1) = 5 (`right`;
/// `hop` from 0 lands on the forbidden 2 and stays).
#[test]
fn a_forbidden_state_does_not_exist_and_blocks_moves_into_it() {
    let ir = kernel(
        "forbid",
        "system holes
state x: int in 0..4
forbid x == 2
target x == 4
action right { x := x + 1 } cost 1
action hop { x := x + 2 } cost 3
",
        Use::All,
    );
    let interp = Interpreter::new(ir.clone());
    let existing: Vec<usize> = interp.existing_states();
    assert_eq!(
        existing,
        [0, 1, 3, 4].map(|x| state(&ir, 0, &[x])).to_vec(),
        "x = 2 does not exist"
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (0, &[3]), (1.0, "right"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (4.0, "hop"));
    assert_value(&ir, &sol, &jit, (0, &[0]), (5.0, "right"));
}

/// A mode's invariant is its domain: x <= 3 leaves x = 4, 5 out, and a move landing there is
/// blocked. `up` costs 1, `skip` (x + 2) costs 1.5: V(3) = 0, V(2) = 1 (`up`; `skip` lands
/// outside and stays), V(1) = 1.5 (`skip` to 3, against 1 + V(2) = 2), V(0) = 2.5 (both
/// `up` then `skip` and `skip` then `up` cost 2.5: the policy there is not pinned).
#[test]
fn an_invariant_is_the_modes_domain() {
    let ir = kernel(
        "invariant",
        "system box
state x: int in 0..5
invariant x <= 3
target x == 3
action up { x := x + 1 } cost 1
action skip { x := x + 2 } cost 1.5
",
        Use::All,
    );
    let interp = Interpreter::new(ir.clone());
    assert_eq!(
        interp.existing_states(),
        (0..=3).map(|x| state(&ir, 0, &[x])).collect::<Vec<_>>()
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (0, &[2]), (1.0, "up"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (1.5, "skip"));
    let s0 = state(&ir, 0, &[0]);
    assert!(
        (sol.values[s0] - 2.5).abs() < 1e-9,
        "V(0) = {}",
        sol.values[s0]
    );
}

/// Two targets with terminal rewards, one depending on the state (10 + x at x = 3: 13).
/// Under `maximize reward`, discount 0.9, steps worth -1: V(3) = 13, V(0) = 2;
/// V(2) = max(-1 + 0.9 * 13, -1 + 0.9 V(1)) = 10.7 (`right`);
/// V(1) = max(-1 + 0.9 * 2, -1 + 0.9 * 10.7) = max(0.8, 8.63) = 8.63 (`right`).
#[test]
fn a_target_with_a_terminal_value() {
    let ir = kernel(
        "target_terminal",
        "system exits
objective maximize reward
state x: int in 0..3
discount 0.9
target x == 3 reward 10 + x
target x == 0 reward 2
action right { x := x + 1 } reward -1
action left { x := x - 1 } reward -1
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (0, &[3]), (13.0, ""));
    assert_value(&ir, &sol, &jit, (0, &[0]), (2.0, ""));
    assert_value(&ir, &sol, &jit, (0, &[2]), (10.7, "right"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (8.63, "right"));
}

/// `start` on an int axis: exactly the values where it holds (two `start` lines add up).
#[test]
fn a_start_on_an_int_axis() {
    let ir = kernel(
        "start_int",
        "system starts
state x: int in 0..5
state k: int in 1..2
start x == 2 && k == 1
start x == 4 && k == 2
discount 0.9
action stay { x := x } cost 1
",
        Use::All,
    );
    assert_eq!(
        start_states(&ir),
        vec![state(&ir, 0, &[2, 1]), state(&ir, 0, &[4, 2])]
    );
}

/// `start` on a real axis names grid points: [10, 20] on 11 points has 15 at index 5, and
/// exactly that one point is a start state; on [0, 1] with 11 points the point of index 3 is
/// 3 * 0.1 = 0.30000000000000004, which `x == 0.3` must still find (the comparison allows
/// a billionth of a cell).
#[test]
fn a_start_on_a_real_axis() {
    let source = "system line
state x: real in [10, 20]
start x == 15
discount 0.9
action wait { } cost 1
solve { grid x: 11 }
";
    let ir = kernel("start_real", source, Use::All);
    assert_eq!(start_states(&ir), vec![state(&ir, 0, &[5])]);
    let axis = ir.layout.axes[0].real.expect("real axis");
    assert_eq!(axis.lo + axis.step * 5.0, 15.0);

    let source = "system unit
state x: real in [0, 1]
start x == 0.3
discount 0.9
action wait { } cost 1
solve { grid x: 11 }
";
    let ir = kernel("start_real_inexact", source, Use::All);
    assert_eq!(start_states(&ir), vec![state(&ir, 0, &[3])]);
    let axis = ir.layout.axes[0].real.expect("real axis");
    assert_ne!(
        axis.lo + axis.step * 3.0,
        0.3,
        "the point is not 0.3 exactly"
    );
}

/// A flow with one control on three levels (0, 0.5, 1): minimum time to x = 1 with x' = u,
/// dt 0.1 on a grid of step 0.1. At u = 1 a step moves exactly one cell, so interpolation is
/// exact and V(x_i) = 0.1 (10 - i); u = 0.5 costs the same per step for half the way
/// (0.1 + (V(i) + V(i+1)) / 2 = V(i) + 0.05), u = 0 stays: both worse.
#[test]
fn a_flow_with_one_control() {
    let ir = kernel(
        "flow_one_control",
        "system cart
state x: real in [0, 1]
control u: real in [0, 1]
target x >= 1
flow { x' = u }
cost 1
solve { grid x: 11; control u: 3; dt 0.1; scheme euler }
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    for i in 0..10 {
        assert_value(&ir, &sol, &jit, (0, &[i]), (0.1 * (10 - i) as f64, "u=1"));
    }
    assert_value(&ir, &sol, &jit, (0, &[10]), (0.0, ""));
}

/// An autonomous jump at the end of a flow step: falling one cell per step (h' = -1, dt 0.1,
/// cells of 0.1), the jump `land` (cost 2) fires where a step ends at h <= 0.35, into
/// `ground`, whose only state h = 0 is the target. From h = 0.3 and 0.4 the step ends at 0.2
/// or 0.3 and jumps: V = 0.1 + 2 = 2.1; above, V(h_i) = 0.1 + V(h_{i-1}) = 2.1 + 0.1 (i - 4).
#[test]
fn an_autonomous_jump_at_the_end_of_a_flow_step() {
    let ir = kernel(
        "autonomous_jump",
        "system drop
state h: real in [0, 1]
mode air {
  invariant h >= 0.25
  flow { h' = -1 }
  cost 1
  jump land when h <= 0.35 -> ground { h := 0 } cost 2
}
mode ground {
  invariant h <= 0.05
}
target h <= 0.05
solve { grid h: 11; dt 0.1; scheme euler }
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    assert_value(&ir, &sol, &jit, (1, &[0]), (0.0, ""));
    for i in [3, 4] {
        assert_value(&ir, &sol, &jit, (0, &[i]), (2.1, "flow:jump:land"));
    }
    for i in 5..=10 {
        let want = 2.1 + 0.1 * (i - 4) as f64;
        assert_value(&ir, &sol, &jit, (0, &[i]), (want, "flow"));
    }
}

/// A switch with a destination set: from `a` at x >= 1, `warp` (cost 0.25) may land in `b` at
/// any x' in [x + 1, x + 2] (one choice per value of x's range, allowed where the value lies
/// in the interval: from x = 3 only x' = 4), where `right` costs 2, so V(b, x) = 2 (4 - x).
/// In `a`, `right` costs 1:
/// V(a, 3) = min(1, 0.25 + V(b, 4)) = 0.25 (warp to 4); V(a, 2) = min(1 + 0.25, 0.25 + 0) =
/// 0.25 (warp to 4); V(a, 1) = min(1 + 0.25, 0.25 + min(V(b, 2), V(b, 3))) = 1.25 (`right`);
/// V(a, 0) = 1 + 1.25 = 2.25 (`warp` is not allowed there).
#[test]
fn a_switch_with_a_destination_set() {
    let ir = kernel(
        "switch_destination_set",
        "system warp
state x: int in 0..4
target x == 4
mode a {
  action right { x := x + 1 } cost 1
  switch warp when x >= 1 -> b { x := any in [x + 1, x + 2] } cost 0.25
}
mode b {
  action right { x := x + 1 } cost 2
}
",
        Use::All,
    );
    let (jit, sol) = solve(&ir);
    for x in 0..4 {
        assert_value(&ir, &sol, &jit, (1, &[x]), (2.0 * (4 - x) as f64, "right"));
    }
    assert_value(&ir, &sol, &jit, (0, &[3]), (0.25, "switch:warp[x=4]"));
    assert_value(&ir, &sol, &jit, (0, &[2]), (0.25, "switch:warp[x=4]"));
    assert_value(&ir, &sol, &jit, (0, &[1]), (1.25, "right"));
    assert_value(&ir, &sol, &jit, (0, &[0]), (2.25, "right"));
}

/// A `repeat` behavior, planned over behaviors only: `run` repeats `right` (cost 1, discount
/// 0.9) until x == 3 or a target. Its macro-step from x = 0 is three steps: cost
/// 1 + 0.9 + 0.81 = 2.71, discount 0.9^3 = 0.729, ending at x = 3. Every plan is a sequence of
/// `right` steps, so V(x) = (1 - 0.9^(5 - x)) / 0.1 (V(0) = 4.0951).
#[test]
fn a_repeat_behavior() {
    let ir = kernel(
        "repeat_behavior",
        "system walk
state x: int in 0..5
target x == 5
discount 0.9
action right { x := x + 1 } cost 1
behavior run = repeat right until x == 3
solve { use behaviors }
",
        Use::Behaviors,
    );
    let (m, planning, sol) = plan_behaviors(&ir, &[0]);
    assert!((m.cost - 2.71).abs() < 1e-12, "cost {}", m.cost);
    assert!(
        (m.discount - 0.729).abs() < 1e-12,
        "discount {}",
        m.discount
    );
    assert_eq!(m.ends, vec![(state(&ir, 0, &[3]), 1.0)]);
    for x in 0..5 {
        let want = (1.0 - 0.9f64.powi(5 - x as i32)) / 0.1;
        assert_value(&ir, &sol, &planning, (0, &[x]), (want, "run"));
    }
}

/// A `hold` behavior: the flow x' = u under the law u = 1 until x >= 0.5, on cells of 0.1
/// with dt 0.1, so each step moves one cell exactly. From x = 0 it runs 5 steps (cost 0.5)
/// to x = 0.5; from x >= 0.5 one step. Planned over behaviors only, V(x_i) = 0.1 (10 - i).
#[test]
fn a_hold_behavior() {
    let ir = kernel(
        "hold_behavior",
        "system glide
state x: real in [0, 1]
control u: real in [0, 1]
target x >= 1
flow { x' = u }
cost 1
behavior go = hold u = 1 until x >= 0.5
solve { grid x: 11; control u: 2; dt 0.1; scheme euler; use behaviors }
",
        Use::Behaviors,
    );
    let (m, planning, sol) = plan_behaviors(&ir, &[0]);
    assert!((m.cost - 0.5).abs() < 1e-12, "cost {}", m.cost);
    assert!((m.steps - 5.0).abs() < 1e-12, "steps {}", m.steps);
    assert_eq!(m.ends.len(), 1, "{:?}", m.ends);
    assert_eq!(m.ends[0].0, state(&ir, 0, &[5]));
    for i in 0..10 {
        assert_value(
            &ir,
            &sol,
            &planning,
            (0, &[i]),
            (0.1 * (10 - i) as f64, "go"),
        );
    }
}

/// `discount rate 2` discounts a flow step of dt 0.1 by exp(-0.2). Moving one cell per step
/// at cost 0.1 to the target x = 1, V(x_i) is the geometric sum over the n = 10 - i steps:
/// 0.1 (1 - exp(-0.2 n)) / (1 - exp(-0.2)).
#[test]
fn a_discount_rate() {
    let ir = kernel(
        "discount_rate",
        "system cool
state x: real in [0, 1]
discount rate 2
target x >= 1
flow { x' = 1 }
cost 1
solve { grid x: 11; dt 0.1; scheme euler }
",
        Use::All,
    );
    assert_eq!(ir.choices[0].discount, (-0.2f64).exp());
    let (jit, sol) = solve(&ir);
    let q = (-0.2f64).exp();
    for i in 0..=10 {
        let n = 10 - i;
        let want = 0.1 * (1.0 - q.powi(n as i32)) / (1.0 - q);
        let action = if n == 0 { "" } else { "flow" };
        assert_value(&ir, &sol, &jit, (0, &[i]), (want, action));
    }
}
