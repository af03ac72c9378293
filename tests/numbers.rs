//! Readable numbers end to end: no output of `run` (stdout, `values.csv`, `summary.json`) on
//! every example and on flow models over awkward grids carries representation noise
//! (`0.30000000000000004`, `652.6610000000001`); `summary.json` has numbers or `null` where
//! numbers belong, never strings; neighbouring grid points print differently; and
//! `--precision full` writes values that read back as the solver's f64s, bit for bit.

mod common;

use common::{EXAMPLES, assert_success, hybridc};
use hybridc_runtime::{Method, SolveOptions};
use std::path::Path;

/// A flow on `[0, 1]` whose grid the tests override with `--grid x=N`.
const UNIT: &str = "system unit
state x: real in [0, 1]
control u in {-1, 1}
flow { x' = u }
cost 1
target x >= 0.9
solve { grid x: 11 }
";

/// Two axes whose ends are not multiples of their steps' binary values.
const OFFSET: &str = "system offset
state x: real in [-1, 1]
state v: real in [-0.3, 0.7]
control u in {-1, 1}
flow {
  x' = v
  v' = u
}
cost 1
target abs(x) <= 0.2 && abs(v) <= 0.2
start abs(x) <= 0.55 && v >= 0.25
solve {
  grid x: 21
  grid v: 11
}
";

/// A heading that wraps at +-pi on 72 points.
const HEADING: &str = "system heading
const PI = 3.141592653589793
state th: real in [-PI, PI] periodic
control u in {-1, 0, 1}
flow { th' = u }
cost 1
target abs(th - 1) <= 0.1
solve { grid th: 72 }
";

/// A discrete model whose start state cannot reach the target: its value is `inf`.
const STUCK: &str = "system stuck
state x: int in 0..3
target x == 2
start x == 3
action right when x < 2 { x := x + 1 } cost 1
";

/// What `run --out` wrote: stdout, `values.csv`, `summary.json`.
struct Run {
    stdout: String,
    csv: String,
    summary: String,
}

fn run(file: &Path, extra: &[&str]) -> Run {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let mut args = vec![
        "run",
        file.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend(extra);
    let o = hybridc(&args);
    assert_success(&o, &format!("{} {extra:?}", file.display()));
    Run {
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        csv: std::fs::read_to_string(out.join("values.csv")).expect("values.csv"),
        summary: std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    }
}

/// Writes `source` to a temporary file and runs it.
fn run_source(source: &str, extra: &[&str]) -> Run {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("model.hyb");
    std::fs::write(&file, source).expect("writes");
    run(&file, extra)
}

/// The number tokens of `text`: `-?digits(.digits)?(e[-+]?digits)?`.
fn numbers(text: &str) -> Vec<&str> {
    let b = text.as_bytes();
    let digits = |mut i: usize| {
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if !b[i].is_ascii_digit()
            || (i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            i += 1;
            continue;
        }
        let start = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
        let mut end = digits(i);
        if end + 1 < b.len() && b[end] == b'.' && b[end + 1].is_ascii_digit() {
            end = digits(end + 1);
        }
        if end < b.len() && (b[end] == b'e' || b[end] == b'E') {
            let sign = usize::from(end + 1 < b.len() && matches!(b[end + 1], b'-' | b'+'));
            if end + 1 + sign < b.len() && b[end + 1 + sign].is_ascii_digit() {
                end = digits(end + 1 + sign);
            }
        }
        out.push(&text[start..end]);
        i = end;
    }
    out
}

/// A number with more significant digits than 12: the form representation noise takes
/// (`0.30000000000000004`, `0.4999999999999999`, `652.6610000000001` have 15 to 17; a value
/// rounded to 12 digits cannot show it, and a run of zeros or nines there, `2.00000000001`, is
/// the solver's own error, within its tolerance).
fn noisy(token: &str) -> bool {
    let mantissa = token.split(['e', 'E']).next().unwrap_or("");
    if !mantissa.contains('.') && mantissa.trim_start_matches('-').len() <= 12 {
        // An integer (a count, a grid point) of up to 12 digits.
        return false;
    }
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    digits.trim_start_matches('0').len() > 12
}

/// Every noisy number in `text`.
fn noisy_numbers(text: &str) -> Vec<String> {
    numbers(text)
        .into_iter()
        .filter(|t| noisy(t))
        .map(str::to_string)
        .collect()
}

#[test]
fn the_noise_check_finds_noise() {
    let text = "x=0.30000000000000004, dt 0.4999999999999999 v 652.6610000000001 1e-7 -0.5 \
                (x=0.3) 652.661 1.5e-7 12.754699707 10201 h2o";
    assert_eq!(
        noisy_numbers(text),
        [
            "0.30000000000000004",
            "0.4999999999999999",
            "652.6610000000001"
        ]
    );
}

fn assert_readable(what: &str, r: &Run) {
    for (name, text) in [
        ("stdout", &r.stdout),
        ("values.csv", &r.csv),
        ("summary.json", &r.summary),
    ] {
        let noisy = noisy_numbers(text);
        assert!(noisy.is_empty(), "{what}: {name} has {noisy:?}");
    }
    assert_summary_numbers(what, &r.summary);
}

/// `summary.json` parses; a string appears only as a name (`model`, `method`, a start's
/// `state`), every other leaf is a number, a Boolean or `null`.
fn assert_summary_numbers(what: &str, summary: &str) {
    let json: serde_json::Value = serde_json::from_str(summary).expect("summary.json parses");
    fn walk(key: &str, v: &serde_json::Value, bad: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) if !matches!(key, "model" | "method" | "state") => {
                bad.push(format!("{key}: {s:?}"));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(key, x, bad)),
            serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| walk(k, x, bad)),
            _ => {}
        }
    }
    let mut bad = Vec::new();
    walk("", &json, &mut bad);
    assert!(
        bad.is_empty(),
        "{what}: strings where numbers belong: {bad:?}"
    );
}

/// The coordinates of `values.csv`'s column `col` (1 = the first state variable), in order,
/// without repeats next to each other.
fn column(csv: &str, col: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for line in csv.lines().skip(1) {
        let cell = line.split(',').nth(col).expect("a cell").to_string();
        if out.last() != Some(&cell) {
            out.push(cell);
        }
    }
    out
}

#[test]
fn no_output_of_run_has_representation_noise() {
    for example in EXAMPLES {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("examples/{example}.hyb"));
        assert_readable(example, &run(&file, &[]));
    }
    for (what, source, extra) in [
        ("unit 7", UNIT, &["--grid", "x=7"][..]),
        ("offset", OFFSET, &[][..]),
        ("heading", HEADING, &[][..]),
        ("stuck", STUCK, &[][..]),
    ] {
        assert_readable(what, &run_source(source, extra));
    }
}

#[test]
fn neighbouring_grid_points_print_differently() {
    for points in [3, 7, 11, 1001] {
        let r = run_source(UNIT, &["--grid", &format!("x={points}")]);
        let xs = column(&r.csv, 1);
        assert_eq!(xs.len(), points, "[0, 1] on {points} points: {xs:?}");
        let step = 1.0 / (points - 1) as f64;
        for (i, x) in xs.iter().enumerate() {
            let v: f64 = x.parse().expect("a number");
            // Within half a unit of the twelfth digit of the axis's magnitude (1).
            assert!(
                (v - step * i as f64).abs() <= 5e-12,
                "point {i} of {points}: {x}"
            );
        }
        if points == 11 {
            assert_eq!(xs[3], "0.3");
        }
    }
    let r = run_source(HEADING, &[]);
    let th = column(&r.csv, 1);
    assert_eq!(th.len(), 72, "{th:?}");
    assert_eq!(th[36], "0", "the middle of [-pi, pi)");
    let mut sorted = th.clone();
    sorted.dedup();
    assert_eq!(sorted.len(), 72, "{th:?}");
    let r = run_source(OFFSET, &[]);
    assert!(r.stdout.contains("(x=-0.5, v=0.3)"), "{}", r.stdout);
    assert!(r.csv.contains("\nmain,-0.5,0.3,"), "{}", r.csv);
}

#[test]
fn an_infinite_value_is_null_and_infeasible_in_summary_json() {
    let r = run_source(STUCK, &[]);
    let json: serde_json::Value = serde_json::from_str(&r.summary).expect("json");
    assert!(json["start_mean"].is_null(), "{}", r.summary);
    assert_eq!(json["start_infeasible"], 1, "{}", r.summary);
    let start = &json["start"][0];
    assert!(start["value"].is_null(), "{}", r.summary);
    assert_eq!(start["feasible"], false, "{}", r.summary);
    assert!(r.csv.contains(",inf,"), "{}", r.csv);
}

/// `--precision full` writes the solver's own f64s; the default writes them rounded to 12
/// significant digits.
#[test]
fn full_precision_restores_the_exact_values() {
    for (what, source) in [
        ("slip grid", common::example("slip_grid")),
        ("offset", OFFSET.to_string()),
    ] {
        let ir = common::lowered_as_declared(&source);
        let model = common::checked(&source);
        let kernel = common::compiled(&ir);
        let options = SolveOptions {
            method: Method::ValueIteration,
            tolerance: model.solve.tolerance,
            max_iterations: model.solve.max_iterations,
            ..SolveOptions::default()
        };
        let sol = hybridc_runtime::solve(&kernel, &options).expect("solves");
        let existing = hybridc_ir::interp::existing_states(&ir);
        let full = run_source(&source, &["--precision", "full"]);
        let readable = run_source(&source, &[]);
        let value_col = ir.layout.axes.len() + 1;
        let rows = full.csv.lines().skip(1).zip(readable.csv.lines().skip(1));
        let mut longer = 0;
        for ((f, r), s) in rows.zip(&existing) {
            let exact = sol.values[*s];
            let fv = f.split(',').nth(value_col).expect("value");
            let rv = r.split(',').nth(value_col).expect("value");
            let parsed: f64 = if fv == "inf" {
                f64::INFINITY
            } else {
                fv.parse().expect("a number")
            };
            assert_eq!(parsed.to_bits(), exact.to_bits(), "{what}: {f}");
            assert_eq!(
                rv,
                hybridc_ir::num::Precision::Readable.show(exact),
                "{what}"
            );
            longer += usize::from(fv.len() > rv.len());
        }
        assert!(
            longer > 0,
            "{what}: full precision shows more digits somewhere"
        );
        // serde_json's own float parser may be an ulp off: the numbers are read from the text.
        let mut name = String::new();
        let mut checked = 0;
        for line in full.summary.lines().map(str::trim) {
            if let Some(n) = line.strip_prefix("\"state\": \"") {
                name = n.trim_end_matches(['"', ',']).to_string();
            } else if let Some(v) = line.strip_prefix("\"value\": ") {
                let v: f64 = v.trim_end_matches(',').parse().expect("a number");
                let s = existing
                    .iter()
                    .find(|s| ir.layout.state_name(**s as u64) == name)
                    .expect("a start state");
                assert_eq!(v.to_bits(), sol.values[*s].to_bits(), "{what}: {name}");
                checked += 1;
            }
        }
        assert!(checked > 0, "{what}: {}", full.summary);
    }
}

#[test]
fn learn_and_export_write_readable_numbers() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("learn");
    let o = hybridc(&[
        "learn",
        "examples/peg_in_hole.hyb",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_success(&o, "learn");
    let mut texts = vec![(
        "learn stdout",
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )];
    for f in ["curve.csv", "values.csv"] {
        texts.push((f, std::fs::read_to_string(out.join(f)).expect("a file")));
    }
    let file = dir.path().join("offset.hyb");
    std::fs::write(&file, OFFSET).expect("writes");
    let prism = dir.path().join("offset.prism");
    let o = hybridc(&[
        "export",
        "prism",
        file.to_str().expect("utf-8"),
        "-o",
        prism.to_str().expect("utf-8"),
    ]);
    assert_success(&o, "export");
    let text = std::fs::read_to_string(&prism).expect("the export");
    let comments: Vec<&str> = text.lines().filter(|l| l.starts_with("//")).collect();
    assert!(
        comments.contains(&"// grid v lo=-0.3 step=0.1 points=11: the variable is the grid index i of the point lo + step * i"),
        "{comments:?}"
    );
    texts.push(("export comments", comments.join("\n")));
    for (what, text) in texts {
        let noisy = noisy_numbers(&text);
        assert!(noisy.is_empty(), "{what}: {noisy:?}");
    }
}

/// `simulate`'s trajectory of the bouncing ball (off-grid points of the continuous dynamics,
/// bisected jump times) and its summary: no representation noise.
#[test]
fn no_output_of_simulate_has_representation_noise() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = format!("{}/examples/bouncing_ball.hyb", env!("CARGO_MANIFEST_DIR"));
    let o = hybridc(&[
        "simulate",
        &file,
        "--from",
        "h=2,v=0",
        "--steps",
        "300",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let traj = std::fs::read_to_string(dir.path().join("trajectory.csv")).expect("trajectory");
    assert!(traj.lines().count() > 100, "{traj}");
    for (name, text) in [
        ("stdout", String::from_utf8_lossy(&o.stdout).into_owned()),
        ("trajectory.csv", traj),
    ] {
        let noisy = noisy_numbers(&text);
        assert!(noisy.is_empty(), "simulate {name}: {noisy:?}");
    }
}
