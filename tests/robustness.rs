//! Robustness of the command line and the checker against hostile or careless input: every
//! case below ends with a clear message and a documented exit code (README, "Commands": 1 the
//! model is wrong, 2 a usage error), without a long computation first and without a
//! non-finite number in an output that exits 0. The inputs are small, so each case returns
//! quickly; no case asserts a time.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn hybridc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

/// A small 1-D model with a flow, a control and an invariant below the box's top.
const SMALL: &str = "system small\nstate x: real in [0, 1]\ncontrol u: real in [-1, 1]\n\
discount rate 0.5\ncost x^2 + u^2\nflow { x' = u }\ninvariant x <= 0.9\n\
solve { grid x: 11; control u: 3 }\n";

/// Asserts exit code 2 with clap's `invalid value` for `flag` and the bound in the message.
fn usage_error(args: &[&str], flag: &str, bound: &str) {
    let o = hybridc(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains("invalid value") && err.contains(flag) && err.contains(bound),
        "{args:?}: {err}"
    );
    assert!(stdout(&o).is_empty(), "{args:?}: nothing ran");
}

#[test]
fn out_of_range_options_are_usage_errors_at_parse_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let small = write(dir.path(), "small.hyb", SMALL);
    let f = small.to_str().unwrap();
    let cases: [(&[&str], &str, &str); 22] = [
        (
            &["run", f, "--threads", "18446744073709551615"],
            "--threads",
            "0..=1024",
        ),
        (&["run", f, "--threads", "100000"], "--threads", "0..=1024"),
        (&["run", f, "--threads", "1025"], "--threads", "0..=1024"),
        (&["run", f, "--threads", "-1"], "--threads", "0..=1024"),
        (&["run", f, "--tolerance", "2"], "--tolerance", "(0, 1]"),
        (&["run", f, "--tolerance", "0"], "--tolerance", "(0, 1]"),
        (&["run", f, "--tolerance", "nan"], "--tolerance", "finite"),
        (
            &["run", f, "--max-iterations", "0"],
            "--max-iterations",
            "1..",
        ),
        (&["learn", f, "--alpha", "nan"], "--alpha", "finite"),
        (&["learn", f, "--alpha", "inf"], "--alpha", "finite"),
        (&["learn", f, "--alpha", "0"], "--alpha", "above 0"),
        (&["learn", f, "--alpha", "-0.5"], "--alpha", "above 0"),
        (&["learn", f, "--epsilon", "1.5"], "--epsilon", "[0, 1]"),
        (&["learn", f, "--epsilon", "-0.1"], "--epsilon", "[0, 1]"),
        (
            &["learn", f, "--alpha-decay", "-1"],
            "--alpha-decay",
            "[0, 1e12]",
        ),
        (
            &["learn", f, "--epsilon-decay", "nan"],
            "--epsilon-decay",
            "finite",
        ),
        (
            &["learn", f, "--episodes", "0"],
            "--episodes",
            "1..=10000000",
        ),
        (
            &["learn", f, "--episodes", "10000001"],
            "--episodes",
            "1..=10000000",
        ),
        (
            &["simulate", f, "--from", "x=0.5", "--dt", "1e308"],
            "--dt",
            "(0, 1e6]",
        ),
        (
            &["simulate", f, "--from", "x=0.5", "--dt", "0"],
            "--dt",
            "(0, 1e6]",
        ),
        (
            &["simulate", f, "--from", "x=0.5", "--steps", "0"],
            "--steps",
            "1..=1000000",
        ),
        (
            &["simulate", f, "--from", "x=0.5", "--fine", "100000"],
            "--fine",
            "1..=10000",
        ),
    ];
    for (args, flag, bound) in cases {
        usage_error(args, flag, bound);
    }
}

#[test]
fn options_at_their_bounds_are_accepted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let small = write(dir.path(), "small.hyb", SMALL);
    let f = small.to_str().unwrap();
    let o = hybridc(&["run", f, "--threads", "1024", "--tolerance", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = hybridc(&[
        "simulate", f, "--from", "x=0.5", "--steps", "3", "--dt", "0.1", "--fine", "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stdout(&o).contains("NaN"), "{}", stdout(&o));
}

#[test]
fn simulate_from_outside_the_state_box_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let small = write(dir.path(), "small.hyb", SMALL);
    let o = hybridc(&["simulate", small.to_str().unwrap(), "--from", "x=5"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("x = 5 is outside") && err.contains("[0, 1]"),
        "{err}"
    );
    assert!(!stdout(&o).contains("NaN"), "{}", stdout(&o));
}

#[test]
fn simulate_from_an_int_state_off_its_range_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write(
        dir.path(),
        "walk.hyb",
        "system walk\nstate k: int in 0..3\ntarget k == 3\naction up { k := k + 1 } cost 1\n",
    );
    for from in ["k=7", "k=1.5"] {
        let o = hybridc(&["simulate", model.to_str().unwrap(), "--from", from]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{from}: {err}");
        assert!(err.contains("is outside") && err.contains("0..3"), "{err}");
    }
}

#[test]
fn simulate_from_outside_the_invariant_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let small = write(dir.path(), "small.hyb", SMALL);
    let o = hybridc(&["simulate", small.to_str().unwrap(), "--from", "x=0.95"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("outside the invariant of mode `main`") && err.contains("x <= 0.9"),
        "{err}"
    );
}

#[test]
fn a_real_interval_whose_width_overflows_is_h0020() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write(
        dir.path(),
        "wide.hyb",
        "system s\nstate x: real in [-1e308, 1e308]\ncost 1\nflow { x' = 1 }\ndiscount 0.9\n",
    );
    let o = hybridc(&["check", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("[H0020]") && err.contains("too wide"), "{err}");
    assert!(
        err.contains("wide.hyb:2:19"),
        "points at the interval: {err}"
    );
}

#[test]
fn a_real_interval_whose_step_underflows_is_h0020() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, interval) in [("tiny", "[0, 1e-308]"), ("close", "[1, 1.000000000000001]")] {
        let model = write(
            dir.path(),
            &format!("{name}.hyb"),
            &format!(
                "system s\nstate x: real in {interval}\ncost 1\nflow {{ x' = 1 }}\ndiscount 0.9\n"
            ),
        );
        let o = hybridc(&["run", model.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains("[H0020]") && err.contains("too narrow"),
            "{err}"
        );
        assert!(stdout(&o).is_empty(), "{name}: nothing is solved");
    }
    // A control interval is held to the same rule, with its levels.
    let model = write(
        dir.path(),
        "control.hyb",
        "system s\nstate x: real in [0, 1]\ncontrol u: real in [0, 1e-310]\ncost 1\nflow { x' = u }\ndiscount 0.9\n",
    );
    let o = hybridc(&["check", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("[H0020]") && err.contains("levels"), "{err}");
}

#[test]
fn a_start_that_selects_no_state_reports_no_mean() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write(
        dir.path(),
        "nostart.hyb",
        "system s\nstate x: real in [0, 1]\ncost 1\nflow { x' = 1 }\ndiscount 0.9\nstart x > 5\n",
    );
    let out = dir.path().join("out");
    let o = hybridc(&[
        "run",
        model.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (err, text) = (stderr(&o), stdout(&o));
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("warning: the `start` condition selects no state"),
        "{err}"
    );
    assert!(text.contains("start      0 states"), "{text}");
    assert!(!text.contains("NaN"), "{text}");
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    assert!(!summary.contains("NaN"), "{summary}");
    let json: serde_json::Value = serde_json::from_str(&summary).expect("json");
    assert!(json["start_mean"].is_null(), "{summary}");
    assert_eq!(json["start_states"], 0);
    // `learn` has no state to begin an episode from: refused before the planning pass.
    let o = hybridc(&["learn", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("selects no state"), "{err}");
}

#[test]
fn a_state_variable_used_many_times_in_a_constant_is_one_h0027() {
    let dir = tempfile::tempdir().expect("tempdir");
    let uses = vec!["x"; 2000].join(" + ");
    let model = write(
        dir.path(),
        "many.hyb",
        &format!("system s\nstate x: real in [0, 1]\nconst C = {uses}\ncost 1\ndiscount 0.9\n"),
    );
    let o = hybridc(&["check", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("[H0027]").count(), 1, "{err}");
    assert_eq!(
        err.matches("not a constant").count(),
        10,
        "10 labels: {err}"
    );
    assert!(err.contains("and 1990 more places"), "{err}");
    // The long line is drawn once, not once per use.
    assert!(err.len() < 20 * (uses.len() + 200), "{} bytes", err.len());
}

#[test]
fn an_unknown_name_used_twice_is_one_h0010() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write(
        dir.path(),
        "unknown.hyb",
        "system s\nstate x: real in [0, 1]\ncost y + y\nflow { x' = y }\ndiscount 0.9\n",
    );
    let o = hybridc(&["check", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("[H0010]").count(), 1, "{err}");
    assert_eq!(err.matches("not declared").count(), 3, "{err}");
}

#[test]
fn a_learn_block_with_too_many_episodes_is_h0028() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write(
        dir.path(),
        "episodes.hyb",
        "system walk\nstate k: int in 0..3\ntarget k == 3\naction up { k := k + 1 } cost 1\n\
         learn { episodes 10000001 }\n",
    );
    let o = hybridc(&["check", model.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("[H0028]") && err.contains("at most 10000000"),
        "{err}"
    );
}
