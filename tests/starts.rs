//! Start sets on real axes, end to end: `run`'s report and `summary.json`, and where `learn`
//! starts its episodes. A `start` condition is a condition on the *values* of the state
//! variables; on a real axis the grid point `lo + step * i` is tested, not the index `i`
//! (which an earlier version did: `start x == 15` on `[10, 20]` found no state and
//! `start x == 5` found x = 15).

use std::path::Path;
use std::process::{Command, Output};

fn hybridc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

/// A walker on `[lo, hi]` at speed 1 towards a target at `hi`: from a start `x0` the value is
/// `hi - x0` exactly (minimum time at unit speed; the grid holds every point the flow visits,
/// so interpolation is exact).
fn line(lo: f64, hi: f64, points: u32, start: &str, dt: f64) -> String {
    format!(
        "system line\nstate x: real in [{lo}, {hi}]\ncontrol u in {{1}}\ntarget x >= {hi}\n\
         start {start}\nflow {{ x' = u }}\ncost 1\nsolve {{\n  grid x: {points}\n  dt {dt}\n}}\n"
    )
}

/// Runs the model and reads its `summary.json`.
fn summary(dir: &Path, name: &str, source: &str) -> serde_json::Value {
    let file = dir.join(format!("{name}.hyb"));
    std::fs::write(&file, source).unwrap();
    let out = dir.join(name);
    let o = hybridc(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn a_start_point_inside_a_real_axis_is_one_state_with_its_value() {
    let dir = tempfile::tempdir().unwrap();
    let s = summary(dir.path(), "mid", &line(10.0, 20.0, 11, "x == 15", 1.0));
    assert_eq!(s["start_states"], 1);
    assert_eq!(s["start"][0]["state"], "(x=15)");
    // 20 - 15 at unit speed.
    assert_eq!(s["start_mean"].as_f64(), Some(5.0));
}

#[test]
fn a_start_point_outside_the_axis_is_no_state() {
    let dir = tempfile::tempdir().unwrap();
    let s = summary(dir.path(), "out", &line(10.0, 20.0, 11, "x == 5", 1.0));
    assert_eq!(s["start_states"], 0);
}

#[test]
fn a_start_point_whose_grid_coordinate_rounds_is_found() {
    // 0.1 * 3 is 0.30000000000000004: the comparison holds within a billionth of a cell.
    let dir = tempfile::tempdir().unwrap();
    let s = summary(dir.path(), "p3", &line(0.0, 1.0, 11, "x == 0.3", 0.1));
    assert_eq!(s["start_states"], 1);
    let v = s["start_mean"].as_f64().unwrap();
    assert!((v - 0.7).abs() < 1e-12, "{v}");
}

#[test]
fn a_start_interval_on_a_real_axis_counts_its_grid_points() {
    // [12, 14.5] holds the grid points 12, 13 and 14 of [10, 20] with 11 points; their values
    // are 8, 7 and 6, mean 7.
    let dir = tempfile::tempdir().unwrap();
    let s = summary(
        dir.path(),
        "band",
        &line(10.0, 20.0, 11, "x >= 12 && x <= 14.5", 1.0),
    );
    assert_eq!(s["start_states"], 3);
    assert_eq!(s["start_mean"].as_f64(), Some(7.0));
}

#[test]
fn learning_starts_its_episodes_at_the_start_point() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("mid.hyb");
    std::fs::write(&file, line(10.0, 20.0, 11, "x == 15", 1.0)).unwrap();
    let o = hybridc(&["learn", file.to_str().unwrap(), "--episodes", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let starts: Vec<&str> = text.lines().filter(|l| l.contains(" learned ")).collect();
    assert_eq!(starts.len(), 1, "{text}");
    assert!(
        starts[0].trim_start().starts_with("(x=15) learned"),
        "{text}"
    );
    // 20 episodes of 5 steps each: every episode runs from x = 15 to the target.
    assert!(text.contains("100 primitive steps"), "{text}");
}

#[test]
fn the_bouncing_ball_starts_at_rest() {
    // `start h >= 1 && abs(v) < 0.1` (examples/bouncing_ball.hyb) on h in [0, 4] with 101
    // points and v in [-12.5, 12.5] with 101: h = 1, 1.04, ..., 4 (76 points) at v = 0.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ball");
    let o = hybridc(&[
        "run",
        "examples/bouncing_ball.hyb",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["start_states"], 76);
    let listed = s["start"].as_array().unwrap();
    assert_eq!(listed.len(), 76);
    assert!(
        listed
            .iter()
            .all(|e| e["state"].as_str().unwrap().ends_with("v=0)"))
    );
}
