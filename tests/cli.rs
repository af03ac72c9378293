//! End-to-end tests of the `hybridc` binary: exit codes, bad input, solving, outputs.

use std::path::Path;
use std::process::{Command, Output};

fn hybridc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write");
    p.display().to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn every_example_checks_clean() {
    for e in [
        "peg_in_hole",
        "slip_grid",
        "thermostat",
        "bouncing_ball",
        "gearbox",
        "stairs",
    ] {
        let o = hybridc(&["check", &format!("examples/{e}.hyb")]);
        assert_eq!(o.status.code(), Some(0), "{e}: {}", stderr(&o));
    }
}

#[test]
fn hostile_inputs_get_diagnostics_not_crashes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let nested = format!(
        "system s\nconst a = {}1{}\n",
        "(".repeat(20_000),
        ")".repeat(20_000)
    );
    let long = format!("system s\nconst a = {}1\n", "1 + ".repeat(200_000));
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.hyb", Vec::new(), "H0001"),
        ("garbage.hyb", vec![0xff, 0xfe, 0x00, 0x13, 0x80, 0x99], "H0005"),
        ("nested.hyb", nested.into_bytes(), "H0003"),
        ("long.hyb", long.into_bytes(), "H0003"),
        ("comment.hyb", b"system s\n/* never closed\nstate x: int in 0..3\n".to_vec(), "H0002"),
        ("huge.hyb", b"system s\nconst a = 123456789012345678901234567890\n".to_vec(), "H0004"),
        ("huge_real.hyb", b"system s\nconst a = 1e999\n".to_vec(), "H0004"),
        ("big_range.hyb", b"system s\nstate x: int in 0..9223372036854775807\nstate y: int in 0..9223372036854775807\ntarget x == 0\n".to_vec(), "H0035"),
    ];
    for (name, bytes, code) in cases {
        let path = write(d, name, &bytes);
        let o = hybridc(&["check", &path]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(code), "{name}: expected {code} in\n{err}");
        assert!(!err.contains("panicked"), "{name} panicked: {err}");
    }
}

#[test]
fn usage_and_io_errors_exit_2() {
    assert_eq!(
        hybridc(&["check", "no/such/file.hyb"]).status.code(),
        Some(2)
    );
    assert_eq!(hybridc(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(
        hybridc(&["check", "examples/slip_grid.hyb", "--set", "oops"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn set_overrides_constants_and_rejects_unknown_ones() {
    let o = hybridc(&["check", "examples/slip_grid.hyb", "--set", "M=3"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("H0038"));
    let o = hybridc(&["check", "examples/slip_grid.hyb", "--set", "N=abc"]);
    assert!(stderr(&o).contains("H0038"));
    let o = hybridc(&["run", "examples/slip_grid.hyb", "--set", "N=3"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("states     9 "));
}

fn values_csv(args: &[&str]) -> String {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let mut all: Vec<&str> = args.to_vec();
    let o = out.display().to_string();
    all.extend(["--out", &o]);
    let r = hybridc(&all);
    assert_eq!(r.status.code(), Some(0), "{}", stderr(&r));
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    assert!(summary.contains("\"iterations\""));
    std::fs::read_to_string(out.join("values.csv")).expect("values.csv")
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let a = values_csv(&[
        "run",
        "examples/slip_grid.hyb",
        "--set",
        "N=40",
        "--threads",
        "1",
    ]);
    let b = values_csv(&[
        "run",
        "examples/slip_grid.hyb",
        "--set",
        "N=40",
        "--threads",
        "2",
    ]);
    let c = values_csv(&[
        "run",
        "examples/slip_grid.hyb",
        "--set",
        "N=40",
        "--threads",
        "3",
    ]);
    assert_eq!(a, b);
    assert_eq!(a, c);
}

#[test]
fn compiled_and_interpreted_runs_agree() {
    let a = values_csv(&["run", "examples/slip_grid.hyb", "--set", "N=12"]);
    let b = values_csv(&[
        "run",
        "examples/slip_grid.hyb",
        "--set",
        "N=12",
        "--interpret",
    ]);
    assert_eq!(a, b);
}

#[test]
fn nan_from_a_user_expression_is_an_error_naming_state_and_expression() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "nan.hyb", b"system s\nstate x: int in 0..20\ntarget x == 20\naction up { x := x + 1 } cost sqrt(x - 9)\n");
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("sqrt") && err.contains("(x="), "{err}");
}

#[test]
fn behaviors_plan_from_the_command_line_and_name_the_behavior_chosen() {
    let csv = values_csv(&["run", "examples/peg_in_hole.hyb", "--use", "behaviors"]);
    assert!(csv.contains("main,1,3,580.2389"), "{csv}");
    assert!(csv.contains(",down_to_contact"), "{csv}");
}

#[test]
fn a_model_with_no_allowed_choice_is_an_error_naming_a_state() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "none.hyb", b"system s\nstate x: int in 0..3\ntarget x == 3\naction up when x > 5 { x := x + 1 } cost 1\n");
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no choice is allowed") && err.contains("(x=0)"),
        "{err}"
    );
}

#[test]
fn a_negative_cost_loop_without_discount_is_reported_as_divergence() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "loop.hyb",
        b"system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\naction back { x := x - 1 } cost -2\nsolve { max_iterations 2000 }\n",
    );
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("diverges") && err.contains("negative cost"),
        "{err}"
    );
}

fn simulate(args: &[&str]) -> (f64, f64, String) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let o = out.display().to_string();
    let mut all = vec!["simulate"];
    all.extend_from_slice(args);
    all.extend(["--out", &o]);
    let r = hybridc(&all);
    let text = String::from_utf8_lossy(&r.stdout).into_owned();
    assert_eq!(r.status.code(), Some(0), "{}{}", text, stderr(&r));
    let field = |key: &str| -> f64 {
        text.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(if key == "total" { 2 } else { 1 }))
            .and_then(|v| v.parse().ok())
            .unwrap_or(f64::NAN)
    };
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    (field("total"), field("value"), csv)
}

/// The gearbox from rest: the policy rolled through the true dynamics takes about as long as
/// the value function says (both 14.9 s), shifting up where the plan does.
#[test]
fn simulating_the_gearbox_agrees_with_its_value_function() {
    let (total, value, csv) = simulate(&["examples/gearbox.hyb", "--from", "x=0,v=0,mode=gear1"]);
    assert!(
        (total - value).abs() / value < 0.01,
        "simulated {total}, value {value}"
    );
    assert!(csv.starts_with("t,mode,x,v,u,event,cost\n"), "{csv}");
    assert!(
        csv.contains(",switch:shift_up,") && csv.contains(",target,"),
        "{csv}"
    );
}

/// The bouncing ball from three heights: the simulated discounted cost of the continuous
/// dynamics is within the discretization error (here under 15%) of the value function.
#[test]
fn simulating_the_bouncing_ball_agrees_with_its_value_function() {
    for h in ["1", "2", "3"] {
        let (total, value, csv) = simulate(&[
            "examples/bouncing_ball.hyb",
            "--from",
            &format!("h={h},v=0"),
            "--steps",
            "2000",
        ]);
        assert!(
            (total - value).abs() / value < 0.15,
            "h={h}: simulated {total}, value {value}"
        );
        assert!(csv.contains(",jump:"), "the ball bounces");
    }
}

#[test]
fn simulate_reports_a_bad_start_point() {
    let o = hybridc(&["simulate", "examples/gearbox.hyb", "--from", "x=0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing: v"), "{}", stderr(&o));
}

#[test]
fn a_dt_that_moves_less_than_a_cell_is_warned_about_and_the_dt_is_printed() {
    let o = hybridc(&["run", "examples/gearbox.hyb"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("only 0.80 cells per step"),
        "{}",
        stderr(&o)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("dt         0.1"));
}

#[test]
fn a_flow_that_produces_nan_names_the_expression_and_the_point() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "nanflow.hyb",
        b"system s\nstate x: real in [0, 1]\ncontrol u in {0, 1}\ndiscount rate 1\nflow { x' = sqrt(x - 0.5) * u - 0.1 }\ncost x\nsolve { grid x: 11; dt 0.1 }\n",
    );
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("flow step") && err.contains("sqrt") && err.contains("(x=0)"),
        "{err}"
    );
}

/// A jump set 0.03 wide, crossed by steps of 0.1: the step from x = 0.5 at u = 1 passes
/// through it and leaves it (warned about, naming the point, the control and the jump); from
/// the grid points x = 0.4 and below no step can reach it, and at u = 0.5 the step ends
/// inside it. A half-space guard cannot be leapt over: no warning.
#[test]
fn a_flow_step_that_leaps_over_a_jump_set_is_warned_about() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = |guard: &str| {
        format!(
            "system leap\nstate x: real in [0, 2]\ncontrol u: real in [0, 1]\n\
             mode a {{\n  flow {{ x' = u }}\n  cost 1\n  jump gate when {guard} -> b {{ x := 1.5 }}\n}}\n\
             mode b {{\n  flow {{ x' = u }}\n  cost 1\n}}\n\
             target x >= 1.9\nsolve {{ grid x: 21; control u: 3; dt 0.1 }}\n"
        )
    };
    let thin = write(
        dir.path(),
        "thin.hyb",
        model("x >= 0.52 && x <= 0.55").as_bytes(),
    );
    let o = hybridc(&["run", &thin]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("leaves it before the step ends")
            && err.contains("(mode=a, x=0.5) at u=1")
            && err.contains("jump `gate`"),
        "{err}"
    );
    let half = write(dir.path(), "half.hyb", model("x >= 0.52").as_bytes());
    let o = hybridc(&["run", &half]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("leaves it"), "{}", stderr(&o));
}

/// A flow model with a real and an int state variable, a real control and a finite control
/// set, and a `solve` block: the subject of the command-line overrides below.
const OVERRIDDEN: &[u8] = b"system s\nstate x: real in [0, 1]\nstate n: int in 0..3\n\
control u: real in [0, 1]\ncontrol k in {0, 1}\ndiscount rate 1\nflow { x' = u - 0.5 }\n\
cost x\nsolve { grid x: 11; dt 0.1 }\n";

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn grid_and_control_overrides_change_the_discretization() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "overridden.hyb", OVERRIDDEN);
    // The file's 11 points of x times the 4 values of n; 5 levels of u (the default).
    let o = hybridc(&["run", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("states     44 "), "{}", stdout(&o));
    assert!(stdout(&o).contains("choices    204 "), "{}", stdout(&o));
    // `--grid` replaces the file's `grid x: 11`.
    let o = hybridc(&["run", &p, "--grid", "x=21"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("states     84 "), "{}", stdout(&o));
    assert!(stdout(&o).contains("choices    404 "), "{}", stdout(&o));
    // `--control` supplies the levels the file leaves at their default.
    let o = hybridc(&["run", &p, "--grid", "x=21", "--control", "u=3"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("states     84 "), "{}", stdout(&o));
    assert!(stdout(&o).contains("choices    244 "), "{}", stdout(&o));
    let model = stdout(&hybridc(&["emit", "model", &p, "--control", "u=3"]));
    assert!(model.contains("levels 3"), "{model}");
}

#[test]
fn solve_dt_scheme_and_max_steps_overrides_replace_the_files_values() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "overridden.hyb", OVERRIDDEN);
    let o = hybridc(&["run", &p]);
    assert!(stdout(&o).contains("dt         0.1\n"), "{}", stdout(&o));
    let o = hybridc(&["run", &p, "--solve-dt", "0.05"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("dt         0.05\n"), "{}", stdout(&o));
    assert!(stderr(&o).contains("dt 0.05 moves"), "{}", stderr(&o));
    let solve_line = |args: &[&str]| {
        let mut all = vec!["emit", "model", &p];
        all.extend_from_slice(args);
        let o = hybridc(&all);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let text = stdout(&o);
        let line = text.lines().find(|l| l.starts_with("solve "));
        line.expect("a solve line").to_string()
    };
    let file = solve_line(&[]);
    assert!(file.contains("dt 0.1 scheme rk2 max_steps 10000"), "{file}");
    let set = solve_line(&["--scheme", "rk4", "--solve-max-steps", "7"]);
    assert!(set.contains("dt 0.1 scheme rk4 max_steps 7"), "{set}");
}

#[test]
fn a_model_without_a_solve_block_accepts_grid_and_dt_overrides() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "bare.hyb",
        b"system s\nstate x: real in [0, 1]\ncontrol u: real in [0, 1]\ndiscount rate 1\nflow { x' = u - 0.5 }\ncost x\n",
    );
    let o = hybridc(&["run", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("states     51 "), "{}", stdout(&o));
    assert!(stdout(&o).contains("(chosen:"), "{}", stdout(&o));
    let o = hybridc(&["run", &p, "--grid", "x=7", "--solve-dt", "0.25"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("states     7 "), "{}", stdout(&o));
    assert!(stdout(&o).contains("dt         0.25\n"), "{}", stdout(&o));
}

#[test]
fn a_bad_override_gets_the_diagnostic_of_the_setting_it_stands_for() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "overridden.hyb", OVERRIDDEN);
    let cases: [(&[&str], &str, &str); 9] = [
        (
            &["--grid", "xs=21"],
            "H0032",
            "`--grid xs=21`: there is no real state variable `xs`",
        ),
        (&["--grid", "xs=21"], "H0032", "did you mean `x`?"),
        (
            &["--grid", "n=21"],
            "H0032",
            "`--grid n=21`: `n` is an int state variable",
        ),
        (
            &["--grid", "x=1"],
            "H0021",
            "`--grid x=1`: at least 2 points are needed",
        ),
        (
            &["--grid", "x=abc"],
            "H0038",
            "`--grid x=abc`: `abc` is not a number",
        ),
        (
            &["--control", "k=3"],
            "H0032",
            "`--control k=3`: `k` is a finite control set",
        ),
        (
            &["--solve-dt", "-1"],
            "H0028",
            "`--solve-dt -1`: `dt` must be positive, not -1",
        ),
        (
            &["--scheme", "rk9"],
            "H0032",
            "`--scheme rk9`: unknown scheme `rk9`",
        ),
        (
            &["--solve-max-steps", "0"],
            "H0028",
            "`--solve-max-steps 0`: `max_steps` must be at least 1, not 0",
        ),
    ];
    for (args, code, text) in cases {
        let mut all = vec!["check", &p];
        all.extend_from_slice(args);
        let o = hybridc(&all);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(&format!("[{code}]")), "{args:?}: {err}");
        assert!(err.contains(text), "{args:?}: expected `{text}` in\n{err}");
        // No span of its own: it points at the system name, as `--set` does.
        assert!(
            err.contains("system s") && err.contains("in this model"),
            "{err}"
        );
    }
    let o = hybridc(&["check", &p, "--grid", "x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--grid expects VAR=N, got `x`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_solve_overrides_leave_simulate_dt_and_learn_max_steps_alone() {
    // `simulate --dt` (the decision interval) and `learn --max-steps` (the episode length)
    // already exist, so the `solve` block's `dt` and `max_steps` are `--solve-dt` and
    // `--solve-max-steps`; a second `--dt` would make clap refuse the command.
    let o = hybridc(&["simulate", "--help"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("--dt <DT>") && stdout(&o).contains("--solve-dt <H>"));
    let o = hybridc(&["learn", "--help"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("--max-steps <MAX_STEPS>"));
    assert!(stdout(&o).contains("--solve-max-steps <N>"));
}

#[test]
fn every_method_of_the_language_is_checked_and_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    // `fast_marching` (x = 0..3, one move up at cost 1: every state starts, (3 + 2 + 1 + 0) / 4
    // = 1.5), through the `solve` block.
    let p = write(
        dir.path(),
        "method.hyb",
        b"system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\nsolve { method fast_marching }\n",
    );
    let o = hybridc(&["check", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = hybridc(&["run", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("method     fast marching")
            && stdout(&o).contains("expected value 1.5"),
        "{}",
        stdout(&o)
    );
    let p = write(
        dir.path(),
        "method.hyb",
        b"system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\nsolve { method interval_iteration }\n",
    );
    let o = hybridc(&["run", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("method     interval iteration"),
        "{}",
        stdout(&o)
    );
    // `method linear_program` in the file is checked and run (no `start`: every state
    // starts, (3 + 2 + 1 + 0) / 4 = 1.5).
    let p = write(
        dir.path(),
        "method.hyb",
        b"system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\nsolve { method linear_program }\n",
    );
    let o = hybridc(&["check", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = hybridc(&["run", &p]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("method     linear program")
            && stdout(&o).contains("expected value 1.5"),
        "{}",
        stdout(&o)
    );
}

/// `/dev/full` opened for writing (every write fails with "no space left"), where the
/// platform has it.
fn dev_full() -> Option<std::fs::File> {
    std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .ok()
}

fn hybridc_to(args: &[&str], stdout: std::fs::File) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(stdout)
        .output()
        .expect("runs")
}

/// `hybridc emit kernel examples/gearbox.hyb | head -1`: the reader takes one line and closes
/// the pipe while hybridc still has most of its 250 kB to write (more than a pipe holds); the
/// command ends quietly with exit 0.
#[test]
fn a_reader_that_closes_stdout_early_ends_the_command_quietly() {
    use std::io::{BufRead, BufReader};
    let mut child = Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(["emit", "kernel", "examples/bouncing_ball.hyb"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    let mut first = String::new();
    {
        let mut reader = BufReader::new(child.stdout.take().expect("stdout"));
        reader.read_line(&mut first).expect("reads a line");
    } // The reader, and with it the read end of the pipe, is closed here.
    let o = child.wait_with_output().expect("ends");
    assert!(!first.is_empty());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
}

#[test]
fn a_full_stdout_is_an_io_error_with_exit_2_not_a_panic() {
    if dev_full().is_none() {
        return;
    }
    let cases: [&[&str]; 4] = [
        &["run", "examples/peg_in_hole.hyb"],
        &["emit", "ast", "examples/peg_in_hole.hyb"],
        &["check", "examples/peg_in_hole.hyb"],
        &["export", "prism", "examples/peg_in_hole.hyb"],
    ];
    for args in cases {
        let o = hybridc_to(args, dev_full().expect("/dev/full"));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("error: cannot write to standard output"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// With stderr full, diagnostics and warnings are lost but the exit code still says what
/// happened, and stdout is still written.
#[test]
fn a_full_stderr_does_not_panic() {
    if dev_full().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = write(
        dir.path(),
        "bad.hyb",
        b"system s\nstate x: int in 0..3\ntarget y == 3\n",
    );
    let warns = write(dir.path(), "warns.hyb", b"system s\nstate x: int in 0..3\n");
    let cases: [(&[&str], i32); 4] = [
        (&["check", &bad], 1),
        (&["check", &warns], 0),
        (&["run", "examples/slip_grid.hyb", "--tolerance", "2"], 2),
        (&["check", "no/such/file.hyb"], 2),
    ];
    for (args, code) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_hybridc"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stderr(dev_full().expect("/dev/full"))
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(code), "{args:?}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(["check", &warns])
        .stderr(dev_full().expect("/dev/full"))
        .output()
        .expect("runs");
    assert!(
        String::from_utf8_lossy(&o.stdout).ends_with(": ok, 2 warnings\n"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// `export prism --out DIR` writes DIR/SYSTEM.prism and DIR/SYSTEM.props, the same text as
/// `-o FILE` (which still names the model file) and as the export on stdout.
#[test]
fn export_out_dir_writes_the_model_and_its_properties() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("prism");
    let out_s = out.display().to_string();
    let o = hybridc(&[
        "export",
        "prism",
        "examples/peg_in_hole.hyb",
        "--out",
        &out_s,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("wrote "));
    let model = std::fs::read_to_string(out.join("peg_in_hole.prism")).expect("the model");
    let props = std::fs::read_to_string(out.join("peg_in_hole.props")).expect("the properties");
    assert!(model.contains("mdp"), "{model}");
    assert!(!props.is_empty());

    let file = dir.path().join("x.prism");
    let file_s = file.display().to_string();
    let o = hybridc(&["export", "prism", "examples/peg_in_hole.hyb", "-o", &file_s]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&file).expect("-o FILE"), model);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("x.props")).expect("x.props"),
        props
    );

    let o = hybridc(&["export", "prism", "examples/peg_in_hole.hyb"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        format!("{model}// properties\n// {props}")
    );

    let o = hybridc(&[
        "export",
        "prism",
        "examples/peg_in_hole.hyb",
        "-o",
        &file_s,
        "--out",
        &out_s,
    ]);
    assert_eq!(o.status.code(), Some(2), "-o and --out together");
}

/// Every command that writes files takes `--out DIR` and says so in its help.
#[test]
fn every_command_that_writes_files_takes_out_dir() {
    for command in ["run", "learn", "simulate", "export"] {
        let o = hybridc(&[command, "--help"]);
        assert_eq!(o.status.code(), Some(0), "{command}: {}", stderr(&o));
        let help = String::from_utf8_lossy(&o.stdout);
        assert!(help.contains("--out <"), "{command}: {help}");
    }
    let o = hybridc(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: hybridc"));
}

/// A construct this version cannot lower is the same H0039 diagnostic, once, from every
/// command, `check` included (the front end lowers the model for its own `use` setting).
#[test]
fn a_model_that_cannot_be_lowered_is_h0039_from_every_command() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "nobehaviors.hyb",
        b"system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\nsolve { use behaviors }\n",
    );
    let cases: [&[&str]; 6] = [
        &["check", &p],
        &["run", &p],
        &["learn", &p],
        &["emit", "kernel", &p],
        &["emit", "clif", &p],
        &["export", "prism", &p],
    ];
    for args in cases {
        let o = hybridc(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(err.matches("[H0039]").count(), 1, "{args:?}: {err}");
        assert!(
            err.contains("in this model") && err.contains("nobehaviors.hyb"),
            "{args:?}: {err}"
        );
    }
}

/// A model where most states cannot reach the target: `run` says how many, the first, and
/// the box they span. Here a walker on [0, 10] moves left at unit speed and the target is
/// x >= 9.5: only the target's grid points (9.5 and 10) are finite, 19 of 21 states are not.
#[test]
fn many_infinite_values_are_counted_and_located() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "away.hyb",
        b"system away\nstate x: real in [0, 10]\ncontrol u in {1}\ntarget x >= 9.5\nflow { x' = -u }\ncost 1\nsolve {\n  grid x: 21\n  dt 0.5\n}\n",
    );
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("19 of 21 states (90.5%) have no finite value")
            && err.contains("the first (x=0)")
            && err.contains("they span x in [0, 9]"),
        "{err}"
    );
}

/// A run-time NaN is a diagnostic at the user's expression (H0040), with the state in its
/// real coordinates, not the lowered expression over grid indices.
#[test]
fn a_run_time_nan_points_at_the_source_expression() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(
        dir.path(),
        "sq.hyb",
        b"system sq\nstate x: real in [0, 4]\ncontrol u in {1}\ntarget x >= 4\nflow { x' = u }\ncost sqrt(x - 2)\nsolve {\n  grid x: 41\n  dt 0.1\n}\n",
    );
    let o = hybridc(&["run", &p]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("[H0040]"), "{err}");
    assert!(err.contains("sq.hyb:6:6"), "{err}");
    assert!(err.contains("cost sqrt(x - 2)"), "{err}");
    assert!(err.contains("at (x=0)"), "{err}");
    assert!(!err.contains("real(x)"), "{err}");
}

/// An int of NaN (`floor` of a square root of a negative number in an update), a guard that
/// rounds `ln(0)`, and a remainder whose divisor is 0 at some state: each has no value there,
/// and `run` stops with H0040 at the expression, compiled or interpreted. The old build took
/// the saturated conversion (NaN as 0, an infinity as the largest int) and went on: the
/// update jumped to the target, and `mod(1.5, 0 * x)` cost 1.5.
#[test]
fn ints_of_nan_and_remainders_by_zero_stop_the_run_at_the_expression() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases: [(&str, &str, &str, &str); 3] = [
        (
            "update.hyb",
            "action go { x := min(floor(sqrt(x - 5)) + 3, 9) } cost 1\naction step { x := x + 1 } cost 1\n",
            "an update of `go` is not a finite number at (x=0)",
            "update.hyb:5:28",
        ),
        (
            "guard.hyb",
            "action go when floor(ln(x)) >= 0 { x := x + 1 } cost 1\naction step { x := x + 1 } cost 2\n",
            "the guard of `go` is not a finite number at (x=0)",
            "guard.hyb:5:22",
        ),
        (
            "remainder.hyb",
            "action go { x := x + 1 } cost mod(1.5, 0.0 * x)\n",
            "the cost of `go` is not a finite number at (x=0)",
            "remainder.hyb:5:31",
        ),
    ];
    for (name, actions, message, at) in cases {
        let text =
            format!("system m\nstate x: int in 0..9\ntarget x == 9\nstart x == 0\n{actions}");
        let p = write(dir.path(), name, text.as_bytes());
        for extra in [None, Some("--interpret")] {
            let mut args = vec!["run", p.as_str()];
            args.extend(extra);
            let o = hybridc(&args);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(1), "{name} {extra:?}: {err}");
            assert!(err.contains("[H0040]"), "{name} {extra:?}: {err}");
            assert!(err.contains(message), "{name} {extra:?}: {err}");
            assert!(err.contains(at), "{name} {extra:?}: {err}");
        }
    }
}

/// Command-line and model edge cases a robustness check found, each with its message: a
/// constant set twice (the second `--set` was reported as naming no constant), a bool
/// constant set to `false` (read as a real because it holds an `e`), an `--out` that cannot
/// be written (found only after the solve, which was lost), a model where nothing can move
/// (`forbid true`: reported as having neither target nor discount, though it is discounted),
/// and a flow that never moves (H0039 said the speed could not be bounded).
#[test]
fn command_line_and_model_edge_cases_get_their_own_messages() {
    let dir = tempfile::tempdir().expect("tempdir");
    let walk = write(
        dir.path(),
        "walk.hyb",
        b"system walk\nconst N = 5\nconst FAST = true\nstate x: int in 0..N\ntarget x == N\nstart x == 0\naction go { x := x + (if FAST then 2 else 1) } cost 1\n",
    );
    let o = hybridc(&["run", &walk, "--set", "N=5", "--set", "N=6"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("`--set N=6` sets `N` a second time (`--set N=5` sets it first)"),
        "{err}"
    );
    let o = hybridc(&["run", &walk, "--set", "FAST=false"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(x=0) = 5"));
    let blocker = write(dir.path(), "file", b"");
    let out = format!("{blocker}/out");
    let o = hybridc(&["run", &walk, "--out", &out]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("checked before the work starts"), "{err}");
    assert!(o.stdout.is_empty(), "nothing solved first");
    let nothing = write(
        dir.path(),
        "nothing.hyb",
        b"system nothing\nstate x: int in 0..3\ndiscount 0.9\nforbid true\naction up { x := x + 1 } cost 1\n",
    );
    let err = stderr(&hybridc(&["run", &nothing]));
    assert!(err.contains("no state has an allowed choice"), "{err}");
    let still = write(
        dir.path(),
        "still.hyb",
        b"system still\nstate x: real in [0, 1]\ncontrol u in {0}\ndiscount 0.9\nflow { x' = u }\ncost x\nsolve { grid x: 11 }\n",
    );
    let err = stderr(&hybridc(&["run", &still]));
    assert!(
        err.contains("[H0039]") && err.contains("the flows never move"),
        "{err}"
    );
}

/// `run --dt` and `run --max-steps` are the short forms of `--solve-dt` and
/// `--solve-max-steps` (run has no other option of those names); giving both forms is a
/// usage error.
#[test]
fn run_takes_dt_and_max_steps_directly() {
    let o = hybridc(&[
        "run",
        "examples/gearbox.hyb",
        "--dt",
        "0.2",
        "--max-steps",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("dt         0.2"), "{}", stdout(&o));
    let o = hybridc(&[
        "run",
        "examples/gearbox.hyb",
        "--dt",
        "0.2",
        "--solve-dt",
        "0.3",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// A run stopped by `--max-iterations` loses nothing: the summary is printed and
/// `values.csv` and `summary.json` (with `"converged": false`) are written, then it exits 3.
#[test]
fn a_run_stopped_by_the_iteration_limit_writes_its_last_iterate() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let o = hybridc(&[
        "run",
        "examples/slip_grid.hyb",
        "--max-iterations",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("did not converge"), "{err}");
    assert!(stdout(&o).contains("iterations 3"), "{}", stdout(&o));
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    assert!(summary.contains("\"converged\": false"), "{summary}");
    let values = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    assert!(values.lines().count() > 100, "{values}");
}

/// Ctrl-C (SIGINT) during a long solve loses nothing: the solve stops after its sweep, the
/// summary is printed, `values.csv` and `summary.json` (`"converged": false`) are written,
/// and the exit code is 3, as for the iteration limit.
#[test]
fn ctrl_c_stops_the_solve_and_writes_its_last_iterate() {
    // SIGTERM (what `timeout` and schedulers send) as Ctrl-C.
    for signal in ["-INT", "-TERM"] {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("out");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_hybridc"))
            .args(["run", "examples/slip_grid.hyb", "--set", "N=1000"])
            .args(["--tolerance", "1e-14", "--out", out.to_str().unwrap()])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("hybridc starts");
        // Long enough for the model to compile and the sweeps to start; the solve to 1e-14 of
        // 10^6 states takes far longer.
        std::thread::sleep(std::time::Duration::from_secs(4));
        let kill = std::process::Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(kill.success());
        let o = child.wait_with_output().expect("hybridc ends");
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{err}");
        assert!(
            err.contains("interrupted (Ctrl-C or a termination signal)"),
            "{err}"
        );
        let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
        assert!(summary.contains("\"converged\": false"), "{summary}");
        let values = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
        assert_eq!(values.lines().count(), 1_000_001);
    }
}

/// What two newcomers' checks found (2026-12-25): each case failed on 090a9a4.
#[test]
fn newcomers_outputs_and_warnings() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A flow over two controls names its choices `u=1,w=-1`: values.csv quotes that cell, so
    // every row has the header's columns.
    let two = write(
        dir.path(),
        "two.hyb",
        b"system two\nstate x: real in [-1, 1]\nstate y: real in [-1, 1]\ncontrol u: real in [-1, 1]\ncontrol w: real in [-1, 1]\nflow { x' = u; y' = w }\ncost 1\ntarget abs(x) <= 0.1 && abs(y) <= 0.1\nsolve { grid x: 11; grid y: 11; control u: 3; control w: 3 }\n",
    );
    let out = dir.path().join("two_out");
    let o = hybridc(&["run", &two, "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    let columns = |line: &str| {
        let mut quoted = false;
        1 + line
            .chars()
            .filter(|c| {
                quoted ^= *c == '"';
                *c == ',' && !quoted
            })
            .count()
    };
    let header = columns(csv.lines().next().expect("header"));
    assert!(csv.lines().all(|l| columns(l) == header), "{csv}");
    assert!(
        csv.contains("\"u=1,w=1\"") || csv.contains("\"u=-1,w=-1\""),
        "{csv}"
    );
    // `discount 0.9` on a flow whose step the grid chooses: W0007 names the rate.
    let factor = write(
        dir.path(),
        "factor.hyb",
        b"system factor\nstate x: real in [-1, 1]\ncontrol u: real in [-1, 1]\ndiscount 0.9\nflow { x' = u }\ncost x^2\nsolve { grid x: 41 }\n",
    );
    let err = stderr(&hybridc(&["check", &factor]));
    assert!(
        err.contains("[W0007]") && err.contains("discount rate 1.05360515658"),
        "{err}"
    );
    // A start whose only state is forbidden is left out, with a warning.
    let forbidden = write(
        dir.path(),
        "forbidden.hyb",
        b"system forbidden\nstate x: int in 0..4\ntarget x == 4\nstart x == 1\nforbid x == 1\naction go { x := x + 1 } cost 1\n",
    );
    let err = stderr(&hybridc(&["run", &forbidden]));
    assert!(
        err.contains("1 state where a `start` holds does not exist (first (x=1))"),
        "{err}"
    );
    // `export prism` of a model that plans over behaviors only is refused, not exported as
    // the primitive problem; `--use actions` exports that.
    let walk = write(
        dir.path(),
        "walk.hyb",
        b"system walk\nstate x: int in 0..6\ntarget x == 0\naction left { x := x - 1 } cost 1\nbehavior run = repeat left until blocked\nsolve { use behaviors }\n",
    );
    let o = hybridc(&["export", "prism", &walk]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("plans over behaviors only"),
        "{}",
        stderr(&o)
    );
    let o = hybridc(&["export", "prism", &walk, "--use", "actions"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // A simulation started where the flow leaves the box whatever the control: its value is
    // `inf`, not NaN.
    let unstable = write(
        dir.path(),
        "unstable.hyb",
        b"system unstable\nstate x: real in [-2, 2]\ncontrol u: real in [-1, 1]\nflow { x' = x + u }\ncost 1\ntarget abs(x) <= 0.05\nsolve { grid x: 81 }\n",
    );
    let o = hybridc(&["simulate", &unstable, "--from", "x=1.5"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("value        inf"), "{text}");
    // Fast marching at its iteration limit without a proof is not converged (exit 3), as
    // value iteration is: a reflected walk whose exact value at 0 is N (N + 1) = 10100.
    let rw = write(
        dir.path(),
        "rw.hyb",
        b"system rw\nconst N = 100\nstate x: int in 0..N\ntarget x == N\nstart x == 0\naction step { 0.5: x := x + 1 | 0.5: x := max(x - 1, 0) } cost 1\n",
    );
    let o = hybridc(&[
        "run",
        &rw,
        "--method",
        "fast_marching",
        "--max-iterations",
        "3000",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
}
