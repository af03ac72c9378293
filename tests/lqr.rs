//! Controller-derived and generalized `hold` laws: `lqr(Q, R) at (...)` gains against
//! independent Riccati solutions, a plan over an LQR behavior against doing nothing, laws
//! setting two controls and laws over `time` pinned by hand through `run` and `simulate`.

mod common;

use common::{assert_success, compiled, front, hybridc, lowered, solved};
use hybridc_compiler::behavior;
use hybridc_compiler::model::{BehaviorBody, Gains, Use};

/// The gains of the `lqr` behavior `name` of `source`.
fn gains(source: &str, name: &str) -> Gains {
    let f = front(source);
    let model = f
        .model
        .unwrap_or_else(|| panic!("checks: {:?}", f.diagnostics));
    let b = model
        .behaviors
        .iter()
        .find(|b| b.name == name)
        .expect("behavior");
    match &b.body {
        BehaviorBody::Hold { lqr: Some(l), .. } => l.gains.clone().expect("derived"),
        other => panic!("not an lqr law: {other:?}"),
    }
}

/// A double integrator `x' = v, v' = u` with the given weights.
fn double_integrator(q1: f64, q2: f64, r: f64) -> String {
    format!(
        "system di
state x: real in [-2, 2]
state v: real in [-2, 2]
control u: real in [-10, 10]
discount rate 0.1
flow {{ x' = v; v' = u }}
cost x^2 + v^2
behavior reg = hold u = lqr(Q = [{q1}, {q2}], R = [{r}]) at (x = 0, v = 0) until time >= 1
solve {{ grid x: 5; grid v: 5; use behaviors }}
"
    )
}

#[test]
fn the_double_integrators_gain_is_the_closed_form() {
    // With P = [[a, b], [b, c]], the Riccati equation A^T P + P A - P B R^-1 B^T P + Q = 0 of
    // A = [[0, 1], [0, 0]], B = [0; 1] reads, entry by entry: q1 = b^2 / r, a = b c / r,
    // q2 + 2 b = c^2 / r. So b = sqrt(q1 r), c = sqrt(r (q2 + 2 b)), and
    // K = R^-1 B^T P = [b, c] / r = [sqrt(q1 / r), sqrt(q2 / r + 2 sqrt(q1 / r))].
    for (q1, q2, r) in [(1.0, 1.0, 1.0), (10.0, 1.0, 0.5), (0.25, 3.0, 2.0)] {
        let g = gains(&double_integrator(q1, q2, r), "reg");
        let k1 = (q1 / r).sqrt();
        let k2 = (q2 / r + 2.0 * k1).sqrt();
        assert_eq!(g.a, vec![vec![0.0, 1.0], vec![0.0, 0.0]]);
        assert_eq!(g.b, vec![vec![0.0], vec![1.0]]);
        assert!((g.k[0][0] - k1).abs() < 1e-8, "{q1} {q2} {r}: {:?}", g.k);
        assert!((g.k[0][1] - k2).abs() < 1e-8, "{q1} {q2} {r}: {:?}", g.k);
        let b = (q1 * r).sqrt();
        let c = (r * (q2 + 2.0 * b)).sqrt();
        assert!((g.p[0][0] - b * c / r).abs() < 1e-8, "{:?}", g.p);
        assert!(g.residual < 1e-12, "{}", g.residual);
        assert_eq!(g.u0, vec![0.0]);
    }
}

/// A nonlinear three-state, two-input flow with couplings, linearized away from the origin.
const COUPLED: &str = "system coupled
state th: real in [-1, 1]
state w: real in [-3, 3]
state z: real in [-2, 2]
control u: real in [-5, 5]
control s: real in [-2, 2]
discount rate 0.1
flow {
  th' = w
  w' = 9.81 * sin(th) - 0.3 * w + 2 * cos(th) * u + 0.5 * s * z
  z' = -0.5 * z + s + 0.2 * u * u
}
cost th^2 + z^2
behavior hold_point = hold (u, s) = lqr(Q = [[10, 1, 0], [1, 2, 0], [0, 0, 1]], R = [[1, 0.2], [0.2, 0.5]]) at (th = 0.2, w = 0, z = 0.4) until time >= 1
solve { grid th: 5; grid w: 5; grid z: 5; use behaviors }
";

#[test]
fn a_coupled_nonlinear_gain_matches_scipy() {
    // Reference: `scipy.optimize.fsolve` for the trim f(x0, u0) = 0 (to 1e-15), then A and B
    // written out by hand from the flow (A = [[0, 1, 0], [9.81 cos th0 - 2 sin th0 u0, -0.3,
    // 0.5 s0], [0, 0, -0.5]], B = [[0, 0], [2 cos th0, 0.5 z0], [0.4 u0, 1]]) and
    // `scipy.linalg.solve_continuous_are(A, B, Q, R)` (scipy 1.17.1, residual 5.7e-14),
    // K = R^-1 B^T P, printed with repr:
    let u0 = -0.9945159346336354;
    let s0 = 0.002187611151957276;
    let k_ref = [
        [11.482822320203935, 3.617745453547597, -0.026409843936847085],
        [-0.9715579312945405, -0.3299915165317513, 1.0353402389695552],
    ];
    let g = gains(COUPLED, "hold_point");
    assert_eq!(g.vars, vec![0, 1, 2]);
    assert!(
        (g.u0[0] - u0).abs() < 1e-10 && (g.u0[1] - s0).abs() < 1e-10,
        "{:?}",
        g.u0
    );
    let (th0, z0) = (0.2f64, 0.4);
    let a10 = 9.81 * th0.cos() - 2.0 * th0.sin() * g.u0[0];
    assert!((g.a[1][0] - a10).abs() < 1e-12 && (g.a[1][2] - 0.5 * g.u0[1]).abs() < 1e-12);
    assert!((g.b[1][0] - 2.0 * th0.cos()).abs() < 1e-12 && (g.b[1][1] - 0.5 * z0).abs() < 1e-12);
    assert!((g.b[2][0] - 0.4 * g.u0[0]).abs() < 1e-12 && g.b[2][1] == 1.0);
    for (row, want) in g.k.iter().zip(k_ref) {
        for (k, w) in row.iter().zip(want) {
            assert!((k - w).abs() < 1e-8, "K {:?} vs {k_ref:?}", g.k);
        }
    }
    // Scipy's closed-loop eigenvalues are -4.65, -2.53 and -1.69: the slowest decays at 1.69.
    assert!((g.decay + 1.6869452666778149).abs() < 1e-8, "{}", g.decay);
}

/// The double integrator on [-1.5, 1.5]^2 (31 x 31, the automatic dt 0.05), running cost
/// x^2 + v^2 + 0.1 u^2,
/// discount rate 0.1, planning over `coast` (u = 0 for one time unit) alone or with `reg`
/// (the LQR law for the same weights, Q = I, R = 0.1, for one time unit).
fn regulated(with_lqr: bool) -> String {
    let reg = if with_lqr {
        "behavior reg = hold u = lqr(Q = [1, 1], R = [0.1]) at (x = 0, v = 0) until time >= 1\n"
    } else {
        ""
    };
    format!(
        "system regulate
state x: real in [-1.5, 1.5]
state v: real in [-1.5, 1.5]
control u: real in [-4, 4]
discount rate 0.1
flow {{ x' = v; v' = u }}
cost x^2 + v^2 + 0.1 * u^2
behavior coast = hold u = 0 until time >= 1
{reg}solve {{ grid x: 31; grid v: 31; use behaviors }}
"
    )
}

#[test]
fn a_plan_over_an_lqr_behavior_beats_doing_nothing() {
    let values = |with_lqr: bool| {
        let ir = lowered(&regulated(with_lqr), Use::Behaviors);
        let jit = compiled(&ir);
        let planning = behavior::planning_model(&jit, &ir, 10_000).expect("macro models");
        let sol = solved(&planning);
        let at =
            |x: i64, v: i64| sol.values[ir.layout.encode(0, &[x, v]).expect("in range") as usize];
        (
            sol.values[..ir.layout.num_states as usize].to_vec(),
            at(25, 15),
        )
    };
    let (coast, coast_at) = values(false);
    let (with, with_at) = values(true);
    // Adding a choice never raises the optimal value of a minimization.
    for (s, (w, c)) in with.iter().zip(&coast).enumerate() {
        assert!(
            w <= &(c + 1e-9),
            "state {s}: {w} with the LQR behavior, {c} without"
        );
    }
    // From (x, v) = (1, 0), coasting stays at x = 1 forever: the integral of e^(-0.1 t) is
    // 10. The LQR law u = -K x (unclamped, in continuous time) costs x0^T X x0 with X the
    // solution of (Ac - 0.05 I)^T X + X (Ac - 0.05 I) + Q + K^T R K = 0, Ac = A - B K
    // (scipy.linalg.solve_continuous_lyapunov, K = [sqrt(10), sqrt(10 + 2 sqrt(10))]):
    // X11 = 1.2004212393803901. The plan uses that law on the grid (31 x 31, dt 0.05, values
    // interpolated between grid points), so its value carries the discretization's first-order
    // error: measured 1.3520 here (12.6% above X11) and 1.2725 on 61 x 61 (6.0%, dt 0.025),
    // halving with the cell towards X11. Asserted: within 15% of X11, far below 10.
    assert!(
        (coast_at - 10.0).abs() < 0.05,
        "coasting from (1, 0): {coast_at}"
    );
    let x11 = 1.2004212393803901;
    assert!(
        (with_at - x11).abs() < 0.15 * x11,
        "regulated from (1, 0): {with_at} vs {x11}"
    );
}

/// Runs `simulate FILE --from FROM ARGS` and returns the events of `trajectory.csv`, the
/// simulated total and the value printed.
fn simulated(file: &str, from: &str, args: &[&str]) -> (Vec<String>, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let mut all = vec!["simulate", file, "--from", from, "--out", out];
    all.extend(args);
    let o = hybridc(&all);
    assert_success(&o, "simulate");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let value = text
        .lines()
        .find(|l| l.starts_with("value"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let total = rows
        .last()
        .and_then(|r| r.last())
        .and_then(|c| c.parse().ok())
        .unwrap_or(f64::NAN);
    let events = rows.into_iter().map(|r| r[r.len() - 2].clone()).collect();
    (events, total, value)
}

/// The values column of `values.csv` written by `run FILE --out DIR ARGS`, by row.
fn run_values(file: &str, args: &[&str]) -> Vec<(Vec<String>, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let mut all = vec!["run", file, "--out", out];
    all.extend(args);
    let o = hybridc(&all);
    assert_success(&o, "run");
    let csv = std::fs::read_to_string(dir.path().join("values.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| {
            let cols: Vec<String> = l.split(',').map(str::to_string).collect();
            let v = cols[cols.len() - 2].parse().unwrap_or(f64::INFINITY);
            (cols, v)
        })
        .collect()
}

/// x' = u, y' = w on [0, 2]^2 (21 x 21, h = 0.1), dt 0.1, running cost 2 - w, target x >= 1.
/// `go` holds (u, w) = (1, 1): one cell right and up per step at rate 1, cost 0.1 a cell;
/// `slow` holds (1, 0): one cell right at rate 2, 0.2 a cell. Both laws move exactly a cell,
/// so no interpolation. `go` has no step where y would leave the box (y = 2, j = 20), so
/// from (i, j) the plan goes `g = min(10 - i, 20 - j)` cells with `go`, the rest with `slow`:
/// V(i, j) = 0.1 g + 0.2 (10 - i - g).
const TWO_INPUTS: &str = "system two_inputs
state x: real in [0, 2]
state y: real in [0, 2]
control u: real in [0, 1]
control w: real in [0, 1]
flow { x' = u; y' = w }
cost 2 - w
target x >= 1
behavior go = hold (u, w) = (1, 1) until time >= 0.1
behavior slow = hold (u, w) = (1, 0) until time >= 0.1
solve { grid x: 21; grid y: 21; control u: 2; control w: 2; dt 0.1; use behaviors }
";

#[test]
fn a_law_setting_two_controls_runs_and_simulates_to_the_hand_computed_values() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("two.hyb");
    std::fs::write(&file, TWO_INPUTS).unwrap();
    let file = file.to_str().unwrap();
    let rows = run_values(file, &[]);
    let mut checked = 0;
    for (cols, v) in &rows {
        let (x, y): (f64, f64) = (cols[1].parse().unwrap(), cols[2].parse().unwrap());
        let (i, j) = ((x * 10.0).round() as i64, (y * 10.0).round() as i64);
        if i >= 10 {
            continue;
        }
        let g = (10 - i).min(20 - j);
        let want = 0.1 * g as f64 + 0.2 * (10 - i - g) as f64;
        assert!((v - want).abs() < 1e-9, "V({x}, {y}) = {v}, want {want}");
        checked += 1;
    }
    assert_eq!(checked, 10 * 21);
    // From (0, 1.5): five `go` steps to y = 2 (0.5), then five `slow` ones (1.0): 1.5, and
    // the true dynamics under these constant laws are the grid's exactly.
    let (ev, total, value) = simulated(file, "x=0,y=1.5", &[]);
    assert!(
        (total - 1.5).abs() < 1e-9 && (value - 1.5).abs() < 1e-9,
        "{total} {value}"
    );
    let gos = ev.iter().filter(|e| *e == "behavior:go").count();
    let slows = ev.iter().filter(|e| *e == "behavior:slow").count();
    assert_eq!((gos, slows), (5, 5), "{ev:?}");
}

/// x' = u on [0, 2] (21 points, h = 0.1), dt 0.1, running cost 1 + u, target x >= 1.5.
/// `pulse` holds the open-loop law u = 1 while `time < 0.25`, then 0, until `time >= 0.5`:
/// five steps, the first three (time 0, 0.1, 0.2) moving a cell each at 0.2, the last two
/// (time 0.3, 0.4) standing at 0.1. A run that reaches the target ends there. With d = 15 - i
/// cells to go, the plan pulses fully while more than 3 remain (0.8 each), then takes the
/// last d' = d - 3 floor((d - 1) / 3) cells (0.2 each): V(i) = 0.8 floor((d - 1) / 3) + 0.2 d'.
/// A law evaluated at time 0 throughout would move five cells per pulse for 1.0 instead.
const PULSE: &str = "system pulse
state x: real in [0, 2]
control u: real in [0, 1]
flow { x' = u }
cost 1 + u
target x >= 1.5
behavior pulse = hold u = if time < 0.25 then 1 else 0 until time >= 0.5
solve { grid x: 21; control u: 2; dt 0.1; use behaviors }
";

#[test]
fn a_law_over_time_runs_and_simulates_to_the_hand_computed_values() {
    let expected = |i: i64| {
        let d = 15 - i;
        let full = (d - 1) / 3;
        0.8 * full as f64 + 0.2 * (d - 3 * full) as f64
    };
    // The planning model over the compiled kernel and over the interpreter.
    let ir = lowered(PULSE, Use::Behaviors);
    assert_eq!(
        ir.behaviors[0].schedule.len(),
        5,
        "one set of steps per step of the run"
    );
    let jit = compiled(&ir);
    let interp = hybridc_ir::interp::Interpreter::new(ir.clone());
    for sim in [&jit as &dyn behavior::Stepper, &interp] {
        let planning = behavior::planning_model(sim, &ir, 10_000).expect("macro models");
        let sol = solved(&planning);
        for i in 0..15 {
            let s = ir.layout.encode(0, &[i]).expect("in range") as usize;
            assert!(
                (sol.values[s] - expected(i)).abs() < 1e-9,
                "V({i}) = {}",
                sol.values[s]
            );
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pulse.hyb");
    std::fs::write(&file, PULSE).unwrap();
    let file = file.to_str().unwrap();
    for (cols, v) in run_values(file, &[]) {
        let i = (cols[1].parse::<f64>().unwrap() * 10.0).round() as i64;
        if i < 15 {
            assert!((v - expected(i)).abs() < 1e-9, "run: V({i}) = {v}");
        }
    }
    // From x = 0: four full pulses (12 cells, 3.2) and three steps of the fifth (0.6): 3.8,
    // 4 x 5 + 3 = 23 behavior rows.
    let (ev, total, value) = simulated(file, "x=0", &[]);
    assert!(
        (total - 3.8).abs() < 1e-9 && (value - 3.8).abs() < 1e-9,
        "{total} {value}"
    );
    assert_eq!(
        ev.iter().filter(|e| *e == "behavior:pulse").count(),
        23,
        "{ev:?}"
    );
}

#[test]
fn emit_model_shows_the_gains() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("di.hyb");
    std::fs::write(&file, double_integrator(10.0, 1.0, 0.5)).unwrap();
    let o = hybridc(&["emit", "model", file.to_str().unwrap()]);
    assert_success(&o, "emit model");
    let text = String::from_utf8_lossy(&o.stdout);
    // K = [sqrt(20), sqrt(2 + 2 sqrt(20))] = [4.472135955, 3.308...] (the closed form above).
    let k2 = (2.0f64 + 2.0 * 20f64.sqrt()).sqrt();
    assert!(text.contains("K [[4.472135955, "), "{text}");
    assert!(text.contains(&format!("{:.6}", k2)[..7]), "{text}");
    assert!(
        text.contains("at (x = 0.0, v = 0.0) trim (u = 0.0) in mode main"),
        "{text}"
    );
    assert!(text.contains("riccati residual"), "{text}");
}

/// The rows of `trajectory.csv` of `simulate FILE --from FROM ARGS`, as strings.
fn trajectory(file: &str, from: &str, args: &[&str]) -> Vec<Vec<String>> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let mut all = vec!["simulate", file, "--from", from, "--out", out];
    all.extend(args);
    let o = hybridc(&all);
    assert_success(&o, "simulate");
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The time of the last row.
fn t_end(rows: &[Vec<String>]) -> f64 {
    rows.last().map_or(0.0, |r| r[0].parse().unwrap_or(0.0))
}

fn example_path(name: &str) -> String {
    format!("{}/examples/{name}.hyb", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn abs_holds_the_slip_at_the_friction_peak() {
    // The Burckhardt curve mu = C1 (1 - exp(-C2 lam)) - C3 lam has mu' = C1 C2 exp(-C2 lam)
    // - C3, zero at LAM_STAR = ln(C1 C2 / C3) / C2.
    let (c1, c2, c3) = (1.2801f64, 23.99f64, 0.52f64);
    let lam_star = (c1 * c2 / c3).ln() / c2;
    let mu_star = c1 * (1.0 - (-c2 * lam_star).exp()) - c3 * lam_star;
    // The linearization at the peak, by hand: d lam'/d lam = G mu* / V (mu' = 0 there),
    // d lam'/d p = BT / V = 90 / 20, p' = 5 u.
    let g = gains(&common::example("abs"), "regulate");
    assert!((g.x0[0] - lam_star).abs() < 1e-12, "{:?}", g.x0);
    assert!(
        (g.a[0][0] - 9.81 * mu_star / 20.0).abs() < 1e-9,
        "{:?}",
        g.a
    );
    assert!(
        (g.a[0][1] - 4.5).abs() < 1e-12 && g.b[1][0] == 5.0,
        "{:?} {:?}",
        g.a,
        g.b
    );
    assert!(g.decay < 0.0 && g.residual < 1e-12, "{g:?}");
    // From a free-rolling wheel (no slip, no pressure), the plan brakes up to the peak and
    // holds it: no cost-free state other than the peak exists (MU_STAR - mu > 0 elsewhere),
    // and past it the wheel locks up unless the pressure is released. Even full pressure
    // from the start reaches the peak only at 0.4 s (a Python script of ours, Euler steps of 1e-4 s:
    // slip 0.173 at 0.4 s, then 0.268 at 0.6 s and locked, 1.0, at 1.2 s). From 0.6 s to the
    // end of a 3.8 s run (600 decisions of the automatic dt, 0.0063 s) the plan's slip stays
    // within 0.03 of LAM_STAR (a cell and a half of the 0.02 grid).
    let rows = trajectory(&example_path("abs"), "lam=0,p=0", &["--steps", "600"]);
    assert!(rows.len() > 500, "{} rows", rows.len());
    assert!(t_end(&rows) > 3.0, "{}", t_end(&rows));
    let t_of = |r: &Vec<String>| r[0].parse::<f64>().unwrap();
    for r in rows.iter().filter(|r| t_of(r) >= 0.6) {
        let lam: f64 = r[2].parse().unwrap();
        assert!(
            (lam - lam_star).abs() < 0.03,
            "t {}: slip {lam} vs {lam_star}",
            r[0]
        );
    }
    // It brakes first (`apply`), and the LQR law corrects the slow drift off the unstable
    // peak (the linearization's open-loop growth rate is G MU_STAR / V = 0.57 /s).
    let event = |r: &Vec<String>| r[r.len() - 2].clone();
    assert_eq!(event(&rows[1]), "behavior:apply", "{:?}", rows[1]);
    assert!(rows.iter().any(|r| event(r) == "behavior:regulate"));
}

#[test]
fn flight_reaches_the_waypoint_in_the_time_of_the_best_primitive_schedule() {
    // Reference: a depth-first search over every sequence of `climb`, `turn` and `cruise`
    // (hover makes no progress) from (0, 0, 0), each primitive integrated by RK4 (20 substeps
    // of each 0.25 s zero-order-hold step, the law read at the step's start as the planner
    // does), pruned by the bound t + (10 - x) / 2, sequences leaving the box dropped, the time
    // taken when x >= 10 and h >= 2 first hold: 6.375 s by climb, cruise, climb, cruise, turn,
    // cruise, cruise, climb, cruise, cruise, turn (several orders tie). The planner solves the
    // same problem on the 25 x 13 x 13 grid with interpolated values: within 10%.
    let t_ref = 6.375;
    let f = front(&common::example("flight"));
    assert!(f.model.is_some(), "{:?}", f.diagnostics);
    let file = example_path("flight");
    let (ev, total, value) = simulated(&file, "x=0,h=0,g=0", &[]);
    assert!(
        (value - t_ref).abs() < 0.1 * t_ref,
        "value {value} vs {t_ref}"
    );
    assert!(
        (total - t_ref).abs() < 0.1 * t_ref,
        "simulated {total} vs {t_ref}"
    );
    assert_eq!(ev.last().map(String::as_str), Some("target"), "{ev:?}");
    // Hovering never helps a minimum-time plan; climbing (or turning) is needed for the 2 m,
    // cruising is the fastest way across.
    assert!(!ev.iter().any(|e| e == "behavior:hover"), "{ev:?}");
    assert!(ev.iter().any(|e| e == "behavior:cruise"), "{ev:?}");
    assert!(
        ev.iter()
            .any(|e| e == "behavior:climb" || e == "behavior:turn"),
        "{ev:?}"
    );
}
