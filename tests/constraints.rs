//! State constraints on flow models, against answers derived without hybridc: the
//! minimum-time double integrator on a box that the flow leaves, whose true viable set is
//! known in closed form (`x + v|v|/2 <= 2` for `v > 0`, `x - v|v|/2 >= -2` for `v < 0`: a
//! state outside must hit the wall whatever it does), and a car that shifts gears with
//! hysteresis, whose minimum time is a closed form.
//!
//! The pinned numbers come from an independent numpy implementation of the same scheme
//! (feasible where the interpolation chain reaches the target with probability at least 1/2;
//! interpolated steps read their feasible corners, renormalized), written from
//! `docs/language.md`: it gives 1,180 `inf` states and `V(-2, 0)` = 2.88555336 at 81^2, as
//! `hybridc` did while targets were tested exactly at the grid points. The grid point
//! `-2 + 0.05 * 42` is 0.10000000000000009, so `(0.1, 0)` and `(0, 0.1)` fell outside
//! `x*x + v*v <= 0.01` while `(-0.1, 0)` and `(0, -0.1)` were in; a target now holds within a
//! billionth of a cell, all four are in, and `V(-2, 0)` = 2.84978853: what the build that
//! tested exactly (090a9a4) gives for `x*x + v*v <= 0.0101`, which holds at the same grid
//! points (the next squared radius on this grid is 0.0125), and the numpy scheme agreed with
//! that build.

mod common;

use common::{METHODS, compiled, lowered_as_declared, solved_to};
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::Model;

const DOUBLE_INTEGRATOR: &str = "system double_integrator\n\
    state x: real in [-2, 2]\nstate v: real in [-2, 2]\ncontrol u: real in [-1, 1]\n\
    objective minimize cost\nflow { x' = v; v' = u }\ncost 1\n\
    target x*x + v*v <= 0.01\nsolve { grid x: 81; grid v: 81; control u: 3 }\n";

/// Whether `(x, v)` can stay in `[-2, 2]^2` under `|u| <= 1` (full braking stops in
/// `v^2 / 2`).
fn viable(x: f64, v: f64) -> bool {
    if v >= 0.0 {
        x + v * v / 2.0 <= 2.0 + 1e-12
    } else {
        x - v * v / 2.0 >= -2.0 - 1e-12
    }
}

fn point(s: usize) -> (f64, f64) {
    let (i, j) = (s / 81, s % 81);
    (-2.0 + 0.05 * i as f64, -2.0 + 0.05 * j as f64)
}

#[test]
fn the_feasible_set_of_the_double_integrator_does_not_erode() {
    let ir = lowered_as_declared(DOUBLE_INTEGRATOR);
    let kernel = compiled(&ir);
    for method in METHODS {
        let sol = solved_to(&kernel, method, 1e-9);
        let n = sol.values.len();
        let inf = sol.values.iter().filter(|v| v.is_infinite()).count();
        assert_eq!(inf, 1180, "{method:?}");
        let (mut inf_where_viable, mut finite_where_not) = (0, 0);
        for (s, v) in sol.values.iter().enumerate() {
            let (x, vel) = point(s);
            match (v.is_finite(), viable(x, vel)) {
                (false, true) => inf_where_viable += 1,
                (true, false) => finite_where_not += 1,
                _ => {}
            }
        }
        // Measured 24 of 6561 (0.37%): a band of about a cell along the braking curves, which
        // halves with the cell. The first rule (any infeasible corner makes a step
        // infeasible) left 75% of the states `inf` here.
        assert!(inf_where_viable * 200 <= n, "{inf_where_viable}");
        assert_eq!(finite_where_not, 0);
        // (x, v) = (-2, 0): i = 0, j = 40.
        let v0 = sol.values[40];
        assert!((v0 - 2.8497885301951094).abs() < 1e-6, "{method:?}: {v0}");
    }
}

#[test]
fn the_interpreter_reads_infeasible_corners_as_the_kernel_does() {
    let small = DOUBLE_INTEGRATOR
        .replace("grid x: 81", "grid x: 21")
        .replace("grid v: 81", "grid v: 21")
        .replace("target x*x + v*v <= 0.01", "target x*x + v*v <= 0.1");
    let ir = lowered_as_declared(&small);
    let kernel = compiled(&ir);
    let interp = Interpreter::new(ir);
    let a = solved_to(&kernel, hybridc_runtime::Method::ValueIteration, 1e-12);
    let b = solved_to(&interp, hybridc_runtime::Method::ValueIteration, 1e-12);
    let inf = a.values.iter().filter(|v| v.is_infinite()).count();
    assert!(inf > 0 && inf < a.values.len() / 2, "{inf}");
    for s in 0..a.values.len() {
        let (x, y) = (a.values[s], b.values[s]);
        assert!(
            x == y || (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "{}: {x} vs {y}",
            kernel.state_name(s)
        );
    }
}

/// Low gear accelerates at 3, high gear at 1.5 (|u| <= 1); low shifts up at v >= 20, high
/// down at v <= 10; reach x >= 150 from rest. Closed form: full throttle, 20/3 s in low
/// gear to v = 20 at x = 200/3, then `20 t + 0.75 t^2 = 150 - 200/3` in high gear: t =
/// (-20 + sqrt(650)) / 1.5, in all 10.3301 s. The speed box [0, 30] is left by full
/// throttle at v = 30, which the first rule turned into a feasible set of v <= 1.25 only.
#[test]
fn a_car_with_hysteresis_gears_reaches_its_closed_form_time() {
    let src = "system car_gears\nstate x: real in [0, 160]\nstate v: real in [0, 30]\n\
        control u: real in [-1, 1]\nobjective minimize cost\n\
        start in low where x == 0 && v == 0\ntarget x >= 150\n\
        mode low {\n  flow { x' = v; v' = 3 * u }\n  cost 1\n  jump when v >= 20 -> high\n}\n\
        mode high {\n  flow { x' = v; v' = 1.5 * u }\n  cost 1\n  jump when v <= 10 -> low\n}\n\
        solve { grid x: 161; grid v: 61; control u: 3 }\n";
    let exact = 20.0 / 3.0 + (-20.0 + 650f64.sqrt()) / 1.5;
    let ir = lowered_as_declared(src);
    let kernel = compiled(&ir);
    let sol = solved_to(&kernel, hybridc_runtime::Method::ValueIteration, 1e-9);
    let inf = sol.values.iter().filter(|v| v.is_infinite()).count();
    // Every state of `low` and `high` can brake or reach x = 150 inside the box: none is
    // infeasible.
    assert_eq!(inf, 0);
    let start = ir.layout.encode(0, &[0, 0]).unwrap() as usize;
    let v = sol.values[start];
    // Measured 10.3716 (+0.40%): the first-order grid error of 1-cell steps.
    assert!(v > exact && v < exact * 1.006, "{v} vs {exact}");
}
