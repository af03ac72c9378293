//! Progress reports: `--progress` writes plain `progress:` lines to stderr (stderr is a pipe
//! here, not a terminal) naming the stages, the solver's phases and sweeps, and the learning
//! episodes; `--quiet` writes none; the two together are a usage error; stdout is the same
//! with or without them. The lines checked are the ones written whatever the clock says
//! (stage starts and ends, phase starts and ends, sweeps 10, 100, ...), so that no test
//! depends on the speed of the machine.

use std::process::{Command, Output};

fn hybridc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Stdout without its lines of measured times (which differ between any two runs).
fn untimed(o: &Output) -> String {
    text(&o.stdout)
        .lines()
        .filter(|l| !l.starts_with("seconds") && !l.starts_with("episodes"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn progress_lines(o: &Output) -> Vec<String> {
    text(&o.stderr)
        .lines()
        .filter(|l| l.starts_with("progress: "))
        .map(str::to_string)
        .collect()
}

fn assert_ok(o: &Output) {
    assert!(o.status.success(), "failed: {}", text(&o.stderr));
}

/// The thermostat takes thousands of value-iteration sweeps, after hundreds that decide its
/// feasible set.
#[test]
fn run_progress_names_the_stages_phases_and_sweeps_on_stderr_only() {
    let plain = hybridc(&["run", "examples/thermostat.hyb"]);
    let with = hybridc(&["run", "examples/thermostat.hyb", "--progress"]);
    assert_ok(&plain);
    assert_ok(&with);
    assert!(
        progress_lines(&plain).is_empty(),
        "no progress unless asked"
    );
    assert_eq!(untimed(&plain), untimed(&with), "stdout is unchanged");
    let lines = progress_lines(&with);
    let all = lines.join("\n");
    for want in [
        "progress: lowering started",
        "progress: compilation started",
        "progress: feasible set sweep 1, residual",
        "progress: value iteration sweep 1, residual",
        "progress: value iteration sweep 100, residual",
        "(phase done)",
    ] {
        assert!(all.contains(want), "no `{want}` in:\n{all}");
    }
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("progress: compilation done in ") && l.ends_with(" s")),
        "{all}"
    );
    assert!(all.contains("sweeps left"), "no estimate in:\n{all}");
}

#[test]
fn quiet_writes_no_progress() {
    for args in [
        &["run", "examples/thermostat.hyb", "--quiet"][..],
        &[
            "learn",
            "examples/peg_in_hole.hyb",
            "--algorithm",
            "q_learning",
            "--use",
            "actions",
            "--episodes",
            "20",
            "--quiet",
        ],
        &[
            "simulate",
            "examples/thermostat.hyb",
            "--from",
            "T=20,mode=off",
            "--steps",
            "5",
            "--quiet",
        ],
    ] {
        let o = hybridc(args);
        assert_ok(&o);
        assert!(
            progress_lines(&o).is_empty(),
            "{args:?}: {}",
            text(&o.stderr)
        );
    }
}

/// `table` solves too, and reports it when asked.
#[test]
fn table_progress_reports_the_solve() {
    let plain = hybridc(&["table", "examples/peg_in_hole.hyb"]);
    let with = hybridc(&["table", "examples/peg_in_hole.hyb", "--progress"]);
    assert_ok(&plain);
    assert_ok(&with);
    assert_eq!(plain.stdout, with.stdout);
    let all = progress_lines(&with).join("\n");
    assert!(all.contains("progress: compilation started"), "{all}");
    assert!(all.contains(" sweep 1, residual"), "{all}");
}

#[test]
fn learn_progress_reports_episodes_done_of_the_total() {
    let args = [
        "learn",
        "examples/peg_in_hole.hyb",
        "--algorithm",
        "q_learning",
        "--use",
        "actions",
        "--episodes",
        "120",
    ];
    let plain = hybridc(&args);
    let mut with_args = args.to_vec();
    with_args.push("--progress");
    let with = hybridc(&with_args);
    assert_ok(&plain);
    assert_ok(&with);
    assert_eq!(untimed(&plain), untimed(&with));
    let lines = progress_lines(&with);
    for want in [
        "progress: learning episode 1 of 120",
        "progress: learning episode 10 of 120",
        "progress: learning episode 100 of 120",
        "progress: learning episode 120 of 120",
    ] {
        assert!(lines.iter().any(|l| l == want), "no `{want}` in {lines:?}");
    }
}

#[test]
fn progress_and_quiet_together_are_a_usage_error() {
    for cmd in ["run", "learn", "simulate", "table", "plot"] {
        let o = hybridc(&[cmd, "examples/thermostat.hyb", "--progress", "--quiet"]);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", text(&o.stderr));
        assert!(text(&o.stderr).contains("cannot be used with"), "{cmd}");
    }
}
