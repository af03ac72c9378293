//! `hybridc shoot`: bang-bang optimal costs over a mode sequence against their closed forms,
//! and every bad input a clear error with its exit code, never a panic.

mod common;

use common::hybridc;

/// Runs `hybridc shoot FILE --modes MODES --from FROM [extra]`: (exit code, stdout, stderr).
fn shoot(file: &str, modes: &str, from: &str, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec!["shoot", file, "--modes", modes, "--from", from];
    args.extend(extra);
    let o = hybridc(&args);
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The number after `label` on its line of the summary.
fn number(text: &str, label: &str) -> f64 {
    text.lines()
        .find(|l| l.starts_with(label))
        .and_then(|l| l[label.len()..].split_whitespace().next())
        .and_then(|v| v.trim_end_matches(',').parse().ok())
        .unwrap_or_else(|| panic!("no `{label}` in\n{text}"))
}

/// Problem (a), `tests/shoot/push_brake.hyb`: `push` accelerates towards the origin at
/// A1 u = u, `brake` decelerates at A2 u = 2 u (u in [0, 1]), the switch costs 0.25, cost 1
/// per unit time, target the box |x| <= a, |v| <= b (a = b = 0.1), from (x0, v) = (2, 0).
///
/// Derivation. x falls monotonically, so the box is entered through its edge x = a, at some
/// speed w <= b towards the origin. For a given (a, w) the least time accelerates fully and
/// then brakes fully (the speed profile is then the upper envelope of every admissible one:
/// before the switch no control can accelerate faster, after it none can brake faster), so
/// u = 1 in both modes. With V the speed at the switch: V^2 / (2 A1) + (V^2 - w^2) / (2 A2)
/// = x0 - a, so V^2 = 2 A1 A2 (x0 - a + w^2 / (2 A2)) / (A1 + A2), and T(w) = V / A1 +
/// (V - w) / A2, whose derivative (w - V) / (A2 V) is negative: w = b. Then V = 1.592692...,
/// the switch at t1 = V / A1 = 1.592692, T = 2.339037 and the cost T + 0.25 = 2.589037.
/// scipy's SLSQP on 20 free piecewise-constant controls per mode and free durations (a
/// different method, run by hand: `tests/shoot/check.py`) finds 2.589037 too.
#[test]
fn push_then_brake_reaches_the_closed_form_cost() {
    let (a, b, x0, a1, a2) = (0.1f64, 0.1f64, 2.0f64, 1.0f64, 2.0f64);
    let v = (2.0 * a1 * a2 * (x0 - a + b * b / (2.0 * a2)) / (a1 + a2)).sqrt();
    let exact = v / a1 + (v - b) / a2 + 0.25;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (code, text, err) = shoot(
        "tests/shoot/push_brake.hyb",
        "push,brake",
        "x=2,v=0",
        &["--out", out],
    );
    assert_eq!(code, 0, "{text}{err}");
    let cost = number(&text, "cost");
    assert!(
        (cost - exact).abs() <= 0.005 * exact,
        "{cost} vs {exact}\n{text}"
    );
    let t1 = number(&text, "switch times");
    assert!(
        (t1 - v / a1).abs() <= 0.005 * v,
        "{t1} vs {}\n{text}",
        v / a1
    );
    // Bang-bang: u = 1 on the whole of each segment, one arc each.
    let arcs: Vec<&str> = text.lines().filter(|l| l.starts_with("  u=")).collect();
    assert_eq!(arcs.len(), 2, "{text}");
    assert!(arcs.iter().all(|l| l.starts_with("  u=1 on")), "{text}");
    assert!(
        text.contains("guess        the grid policy's trajectory"),
        "{text}"
    );
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,mode,x,v,u,event,cost"));
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!(last[5], "target", "{csv}");
    let end_cost: f64 = last[6].parse().unwrap();
    assert!(
        (end_cost - cost).abs() <= 1e-6 * cost,
        "{end_cost} vs {cost}"
    );
    assert!(csv.contains(",switch:brake,"), "{csv}");
}

/// Problem (b), `tests/shoot/car_gears.hyb` (the closed form of `tests/constraints.rs`): low
/// gear accelerates at 3 u, high at 1.5 u, an autonomous jump up at v >= 20; reach x >= 150
/// from rest. Full throttle is best in both gears (each accelerates most at u = 1, and the
/// jump is forced at v = 20): 20/3 s in low gear to v = 20 at x = 200/3, then
/// 20 t + 0.75 t^2 = 150 - 200/3 in high gear, t = (-20 + sqrt(650)) / 1.5; in all 10.3301 s.
/// The jump happens where its guard is hit: at t = 20/3.
#[test]
fn a_car_with_an_autonomous_gear_jump_reaches_the_closed_form_time() {
    let exact = 20.0 / 3.0 + (-20.0 + 650f64.sqrt()) / 1.5;
    let (code, text, err) = shoot("tests/shoot/car_gears.hyb", "low,high", "x=0,v=0", &[]);
    assert_eq!(code, 0, "{text}{err}");
    let cost = number(&text, "cost");
    assert!(
        (cost - exact).abs() <= 0.005 * exact,
        "{cost} vs {exact}\n{text}"
    );
    let t1 = number(&text, "switch times");
    assert!(
        (t1 - 20.0 / 3.0).abs() <= 0.005 * 20.0 / 3.0,
        "{t1}\n{text}"
    );
    assert!(text.contains("then jump `to_high`"), "{text}");
}

#[test]
fn an_unknown_mode_is_refused_with_a_suggestion() {
    let (code, text, err) = shoot("tests/shoot/car_gears.hyb", "low,hig", "x=0,v=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(err.contains("no mode `hig`"), "{err}");
    assert!(err.contains("did you mean `high`?"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_sequence_the_mode_graph_does_not_join_is_refused() {
    let (code, text, err) = shoot("tests/shoot/push_brake.hyb", "brake,push", "x=2,v=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(
        err.contains("mode `brake` has no jump or switch to `push`"),
        "{err}"
    );
}

/// `brake` alone only pushes towards +x, away from the target box around the origin: the
/// optimizer cannot reach it, and says so with its residual.
#[test]
fn a_sequence_the_dynamics_cannot_follow_reports_the_residual() {
    let (code, text, err) = shoot("tests/shoot/push_brake.hyb", "brake", "x=2,v=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(
        err.contains("the optimizer did not reach the target"),
        "{err}"
    );
    assert!(err.contains("largest residual is"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// In low gear alone, the car cannot reach x >= 150 without v reaching 20, where the jump to
/// high gear must happen: the trajectory leaves the sequence.
#[test]
fn a_forced_jump_off_the_sequence_is_an_error() {
    let (code, text, err) = shoot("tests/shoot/car_gears.hyb", "low", "x=0,v=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(err.contains("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_discrete_model_is_refused_and_pointed_to_run() {
    let (code, text, err) = shoot("examples/slip_grid.hyb", "main", "x=0,y=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(err.contains("has no flow"), "{err}");
    assert!(err.contains("hybridc run"), "{err}");
}

/// A control over a set of values has no interval to optimize over; `--intervals 0` is out of
/// its bounds.
#[test]
fn a_set_valued_control_and_zero_intervals_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("set.hyb");
    let source = std::fs::read_to_string("tests/shoot/car_gears.hyb")
        .unwrap()
        .replace("control u: real in [-1, 1]", "control u in {-1, 0, 1}")
        .replace("; control u: 3", "");
    std::fs::write(&file, source).unwrap();
    let (code, text, err) = shoot(file.to_str().unwrap(), "low,high", "x=0,v=0", &[]);
    assert_eq!(code, 1, "{text}{err}");
    assert!(err.contains("control `u` takes values in a set"), "{err}");
    let (code, _, err) = shoot(
        "tests/shoot/car_gears.hyb",
        "low,high",
        "x=0,v=0",
        &["--intervals", "0"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--intervals"), "{err}");
}

#[test]
fn a_start_outside_the_box_or_missing_a_variable_is_refused() {
    let (code, _, err) = shoot("tests/shoot/car_gears.hyb", "low,high", "x=500,v=0", &[]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("x = 500 is outside the state space"), "{err}");
    let (code, _, err) = shoot("tests/shoot/car_gears.hyb", "low,high", "x=0", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing: v"), "{err}");
    let (code, _, err) = shoot("tests/shoot/car_gears.hyb", "low,", "x=0,v=0", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--modes expects mode names"), "{err}");
    let (code, _, err) = shoot(
        "tests/shoot/car_gears.hyb",
        "low,high",
        "x=0,v=0,mode=high",
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--modes starts with `low`"), "{err}");
}
