//! Flow models as a newcomer writes them, each with an answer by hand, where the discretized
//! model used to come out wrong: a target that misses the grid point on its own edge, a target
//! on the edge of the box that no step could reach, interpolation weights of 1e-15 read as
//! real chances (`docs/language.md`, "Interpolation" and "Targets"). Every model solves by
//! value iteration and policy iteration, and the two must give the pinned values.

mod common;

use common::{compiled, lowered, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::{Method, Solution};

/// The values of both methods at `tolerance` (they must agree to it).
fn solve_both(source: &str) -> Solution {
    let m = compiled(&lowered(source, Use::Actions));
    let vi = solved_to(&m, Method::ValueIteration, 1e-10);
    let pi = solved_to(&m, Method::PolicyIteration, 1e-10);
    for (s, (a, b)) in vi.values.iter().zip(&pi.values).enumerate() {
        assert!(
            a == b || (a - b).abs() <= 1e-8 * a.abs().max(1.0),
            "state {s}: value iteration {a}, policy iteration {b}"
        );
    }
    vi
}

/// `[-1, 1]` on 41 points: the grid point 21 is 0.05 up to rounding (`-1 + 0.05 * 21` is
/// 0.050000000000000044). The target `|x| <= 0.05` holds there, as it does at -0.05, and the
/// minimum time to it is `|x| - 0.05` exactly at every grid point (a step of dt = 0.1 moves
/// two cells, and both ends of the target are grid points).
const EDGE_OF_TARGET: &str = "system edge_of_target
state x: real in [-1, 1]
control u: real in [-1, 1]
flow { x' = u }
cost 1
target x >= -0.05 && x <= 0.05
start x == 0.05
solve { grid x: 41; control u: 3 }
";

#[test]
fn a_target_holds_at_the_grid_point_on_its_edge() {
    let sol = solve_both(EDGE_OF_TARGET);
    for i in 0..41 {
        let x = -1.0 + 0.05 * i as f64;
        // Grid points 19..=21 are the target; elsewhere each step of 0.1 takes two cells, and
        // the last step from 0.1 (or 0.15) ends on 0 (or 0.05).
        let cells_out = (i as i64 - 20).abs() - 1;
        let exact = if cells_out <= 0 {
            0.0
        } else {
            0.1 * ((cells_out + 1) / 2) as f64
        };
        assert!(
            (sol.values[i] - exact).abs() <= 1e-9,
            "x = {x}: {} against {exact}",
            sol.values[i]
        );
    }
    // Symmetric: the old build left 0.05 out of the target and gave V(0.5) > V(-0.5).
    assert!((sol.values[30] - sol.values[10]).abs() <= 1e-12);
}

/// `x' = 1` on `[0, 1]` with the target `x >= 1`: the step from 0.95 ends at 1.05, outside the
/// box. It leaves the box through the target, half way through (at 1), and ends there, at
/// half the step's cost. The old build refused that step, and every state whose steps of two
/// cells skip the grid point 1 (0.95, 0.85, ...: half of them) was `inf`. By hand `V(x) =
/// 1 - x`, the continuous answer, at every grid point: the steps of 0.1 from the even points
/// end on 1, those from the odd ones end with the half step.
const TARGET_ON_THE_BOX_EDGE: &str = "system target_on_the_box_edge
state x: real in [0, 1]
flow { x' = 1 }
cost 1
target x >= 1
start x >= 0 && x <= 1
solve { grid x: 21 }
";

#[test]
fn a_step_leaving_the_box_through_the_target_reaches_it() {
    let sol = solve_both(TARGET_ON_THE_BOX_EDGE);
    for i in 0..21u32 {
        let exact = 1.0 - f64::from(i) / 20.0;
        assert!(
            (sol.values[i as usize] - exact).abs() <= 1e-9,
            "x = {}: {} against {exact}",
            f64::from(i) / 20.0,
            sol.values[i as usize]
        );
    }
}

/// In two dimensions the step must reach the target before it leaves the box on another
/// axis: on `[0, 1] x [0, 2]` with `x' = 1, y' = 1` (dt 0.1; cells of 0.05 and 0.1) and the
/// target `x >= 1` on the box's edge, the step from `(0.9, 2)` would end at `(1, 2.1)`: it
/// leaves through `y = 2` at once, before `x` reaches 1, so it is not allowed, and `(0.9, 2)`
/// can reach nothing. From `(0.95, 1.5)` the step ends at `(1.05, 1.6)`, leaving through the
/// target half way (at `(1, 1.55)`), and lands at its end clamped onto the box, `(1, 1.6)`, a
/// target state: `V = 0.05`; from `(0.9, 1.5)` it ends on the edge: `V = 0.1`.
const TWO_AXES: &str = "system two_axes
state x: real in [0, 1]
state y: real in [0, 2]
flow { x' = 1; y' = 1 }
cost 1
target x >= 1
solve { grid x: 21; grid y: 21; dt 0.1 }
";

#[test]
fn a_step_must_reach_the_target_before_it_leaves_on_another_axis() {
    let sol = solve_both(TWO_AXES);
    let at = |i: usize, j: usize| sol.values[i * 21 + j];
    assert_eq!(at(18, 20), f64::INFINITY, "(0.9, 2)");
    assert!(
        (at(19, 15) - 0.05).abs() <= 1e-9,
        "(0.95, 1.5): {}",
        at(19, 15)
    );
    assert!(
        (at(18, 15) - 0.1).abs() <= 1e-9,
        "(0.9, 1.5): {}",
        at(18, 15)
    );
}

/// A step that leaves the box away from the target is still not allowed: `x' = 1` on `[0, 1]`
/// with the target `x <= 0.1` reaches nothing from anywhere but the target itself.
const TARGET_BEHIND: &str = "system target_behind
state x: real in [0, 1]
flow { x' = 1 }
cost 1
target x <= 0.1
solve { grid x: 21 }
";

#[test]
fn a_step_leaving_the_box_elsewhere_stays_infeasible() {
    let m = compiled(&lowered(TARGET_BEHIND, Use::Actions));
    let sol = solved_to(&m, Method::PolicyIteration, 1e-10);
    for i in 0..21 {
        let expected = if i <= 2 { 0.0 } else { f64::INFINITY };
        assert_eq!(sol.values[i], expected, "x = {}", i as f64 / 20.0);
    }
}

/// `[-1, 1]` on 41 points with a target of one grid point, `|x| <= 0.01` (x = 0), and steps of
/// two cells (0.1): the states an odd number of cells from 0 can never land on it, so their
/// value is `inf`, and the others' is `|x|`. A step from 0.95 ends at 0.85 up to rounding,
/// and the old build kept a weight of 1e-15 on the neighbouring even state: value iteration
/// crept for 100,000 sweeps, fast marching gave 2.8e13, the LP 1.3 for V(0.5) = 0.5.
const SMALL_TARGET: &str = "system small_target
state x: real in [-1, 1]
control u: real in [-1, 1]
flow { x' = u }
cost 1
target abs(x) <= 0.01
start x >= 0.5 && x <= 1
solve { grid x: 41; control u: 3 }
";

#[test]
fn a_step_landing_on_a_grid_point_up_to_rounding_lands_on_it() {
    let m = compiled(&lowered(SMALL_TARGET, Use::Actions));
    for method in [
        Method::ValueIteration,
        Method::PolicyIteration,
        Method::FastMarching,
        Method::LinearProgram,
    ] {
        let sol = solved_to(&m, method, 1e-10);
        for i in 0..41usize {
            let x = -1.0 + 0.05 * i as f64;
            let exact = if i.abs_diff(20) % 2 == 1 {
                f64::INFINITY
            } else {
                0.05 * i.abs_diff(20) as f64
            };
            let v = sol.values[i];
            assert!(
                v == exact || (v - exact).abs() <= 1e-9,
                "{method:?}, x = {x}: {v} against {exact}"
            );
        }
    }
}
