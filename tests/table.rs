//! `hybridc table`: the seed's layout of a two-variable discrete model's values (rows from the
//! highest value of the second variable down, `*` forbidden, `G` target), as text and
//! Markdown, and its refusals.
//!
//! The peg-in-hole values are those `tests/peg.rs` pins, computed by hand there from the
//! Bellman equation (optimal values) and the semi-MDP equation over behaviors; this file
//! checks that each lands in its cell. The two-mode model's values are derived below in
//! closed form.

mod common;

use common::{assert_success, hybridc};

/// Table 2 of the seed (primitive actions), rows z = 3, 2, 1; from tests/peg.rs's `TABLE`.
const TABLE_2: [[&str; 5]; 3] = [
    ["652.661", "726.29", "808.1", "726.29", "652.661"],
    ["718.69", "804.1", "899", "804.1", "718.69"],
    ["*", "*", "G", "*", "*"],
];

/// Table 3 of the seed (behaviors), rows z = 3, 2, 1; from tests/peg.rs's `BEHAVIOR_TABLE`.
const TABLE_3: [[&str; 5]; 3] = [
    ["580.2389", "649.421", "808.1", "649.421", "580.2389"],
    ["718.69", "804.1", "899", "804.1", "718.69"],
    ["*", "*", "G", "*", "*"],
];

/// The rows of a text table after its heading line: the header's words, then each row's
/// head and cells (split on whitespace; no entry of these tables has a space).
fn rows(stdout: &[u8]) -> (Vec<String>, Vec<(String, Vec<String>)>) {
    let text = String::from_utf8_lossy(stdout);
    let mut lines = text.lines().skip(1);
    let header: Vec<String> = lines
        .next()
        .expect("a header line")
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let body = lines
        .map(|l| {
            let mut words = l.split_whitespace().map(str::to_string);
            let head = words.next().expect("a row head");
            (head, words.collect())
        })
        .collect();
    (header, body)
}

fn assert_table(args: &[&str], corner: &str, want: &[(&str, Vec<&str>)], columns: &[&str]) {
    let o = hybridc(args);
    assert_success(&o, &args.join(" "));
    let (header, body) = rows(&o.stdout);
    let mut expected_header: Vec<&str> = corner.split_whitespace().collect();
    expected_header.extend(columns);
    assert_eq!(header, expected_header, "{args:?}: header");
    let got: Vec<(&str, Vec<&str>)> = body
        .iter()
        .map(|(h, c)| (h.as_str(), c.iter().map(String::as_str).collect()))
        .collect();
    assert_eq!(got, want, "{args:?}: rows");
}

fn peg_rows(table: &[[&'static str; 5]; 3]) -> Vec<(&'static str, Vec<&'static str>)> {
    ["3", "2", "1"]
        .into_iter()
        .zip(table)
        .map(|(z, r)| (z, r.to_vec()))
        .collect()
}

#[test]
fn peg_in_hole_prints_table_2_with_every_pinned_value_in_its_cell() {
    assert_table(
        &["table", "examples/peg_in_hole.hyb"],
        "z \\ x",
        &peg_rows(&TABLE_2),
        &["1", "2", "3", "4", "5"],
    );
}

#[test]
fn peg_in_hole_with_behaviors_prints_table_3() {
    assert_table(
        &["table", "examples/peg_in_hole.hyb", "--use", "behaviors"],
        "z \\ x",
        &peg_rows(&TABLE_3),
        &["1", "2", "3", "4", "5"],
    );
}

#[test]
fn the_policy_table_names_the_pinned_choices() {
    // tests/peg.rs's TABLE: towards x = 3 at both heights, then down.
    let want = vec![
        ("3", vec!["right", "right", "down", "left", "left"]),
        ("2", vec!["right", "right", "down", "left", "left"]),
        ("1", vec!["*", "*", "G", "*", "*"]),
    ];
    assert_table(
        &["table", "examples/peg_in_hole.hyb", "--policy"],
        "z \\ x",
        &want,
        &["1", "2", "3", "4", "5"],
    );
}

#[test]
fn markdown_is_a_pipe_table_with_escaped_marks() {
    let o = hybridc(&["table", "examples/peg_in_hole.hyb", "--markdown"]);
    assert_success(&o, "table --markdown");
    let text = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(
        lines,
        [
            "| z \\\\ x | 1 | 2 | 3 | 4 | 5 |",
            "|---|---:|---:|---:|---:|---:|",
            "| **3** | 652.661 | 726.29 | 808.1 | 726.29 | 652.661 |",
            "| **2** | 718.69 | 804.1 | 899 | 804.1 | 718.69 |",
            "| **1** | \\* | \\* | G | \\* | \\* |",
        ]
    );
}

/// Two modes over x in 0..2, y in 0..1, target (2, 1) in both. In `fast` each move costs 1, so
/// V = d, the moves left to the target, d = (2 - x) + (1 - y). In `slow` a move costs 2 and a
/// switch to `fast` costs 1, so V = min(2d, 1 + d): d = 1 gives 2, d = 2 gives 3, d = 3 gives 4.
const TWO_MODES: &str = "tests/models/two_modes.hyb";

#[test]
fn a_model_of_several_modes_needs_mode_and_shows_the_one_named() {
    let o = hybridc(&["table", TWO_MODES]);
    assert_eq!(o.status.code(), Some(2), "several modes, no --mode");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 modes (slow, fast)") && err.contains("--mode"),
        "{err}"
    );
    let cols = ["0", "1", "2"];
    let slow = vec![("1", vec!["3", "2", "G"]), ("0", vec!["4", "3", "2"])];
    assert_table(
        &["table", TWO_MODES, "--mode", "slow"],
        "y \\ x",
        &slow,
        &cols,
    );
    let fast = vec![("1", vec!["2", "1", "G"]), ("0", vec!["3", "2", "1"])];
    assert_table(
        &["table", TWO_MODES, "--mode", "fast"],
        "y \\ x",
        &fast,
        &cols,
    );
    let o = hybridc(&["table", TWO_MODES, "--mode", "medium"]);
    assert_eq!(o.status.code(), Some(2), "an unknown mode");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no mode `medium`; the modes are slow, fast"),
        "{err}"
    );
}

fn refused(source: &str, needle: &str) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.hyb");
    std::fs::write(&path, source).expect("writes");
    let o = hybridc(&["table", path.to_str().expect("utf-8")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "usage error: {err}");
    assert!(err.contains(needle), "{err}");
    assert!(o.stdout.is_empty(), "no table printed");
}

#[test]
fn models_of_one_or_three_variables_or_real_ones_are_refused_with_the_reason() {
    refused(
        "system one\nstate x: int in 0..3\ntarget x == 3\naction go { x := x + 1 } cost 1\n",
        "two state variables; one has 1 (x)",
    );
    refused(
        "system three\nstate x: int in 0..1\nstate y: int in 0..1\nstate z: int in 0..1\n\
         target x == 1\naction go { x := x + 1 } cost 1\n",
        "two state variables; three has 3 (x, y, z)",
    );
    refused(
        "system ball\nstate h: real in [0, 1]\nstate y: int in 0..1\ntarget h >= 1\n\
         flow { h' = 1 }\ncost 1\nsolve { grid h: 11 }\n",
        "`h` is a real variable",
    );
}

#[test]
fn a_missing_file_is_an_io_error_and_a_wrong_model_its_diagnostics() {
    let o = hybridc(&["table", "no/such/model.hyb"]);
    assert_eq!(o.status.code(), Some(2));
    refused_with_code("system s\nstate x: int in 0..3\ntarget y == 3\n", 1);
}

fn refused_with_code(source: &str, code: i32) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.hyb");
    std::fs::write(&path, source).expect("writes");
    let o = hybridc(&["table", path.to_str().expect("utf-8")]);
    assert_eq!(
        o.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_solve_stopped_by_its_iteration_limit_prints_its_last_iterate_and_exits_3() {
    // One sweep of value iteration on a 3-cell line (x = 0, 1, 2; target 2; cost 1 a move,
    // undiscounted) does not converge from the pessimistic start; the table is still printed.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.hyb");
    std::fs::write(
        &path,
        "system slow\nstate x: int in 0..2\nstate y: int in 0..0\ntarget x == 2\n\
         action right { x := x + 1 } cost 1\nsolve { max_iterations 1 }\n",
    )
    .expect("writes");
    let o = hybridc(&["table", path.to_str().expect("utf-8")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let (header, body) = rows(&o.stdout);
    assert_eq!(header, ["y", "\\", "x", "0", "1", "2"]);
    assert_eq!(body.len(), 1);
    assert_eq!(body[0].1[2], "G", "the target cell");
}
