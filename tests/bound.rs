//! `hybridc bound` against the reference problems' closed forms (`tests/reference/exact.rs`,
//! derived independently of hybridc, see docs/accuracy.md): at every grid point where the
//! continuous problem's value is known, `lower <= V <= upper`; where the problem has no
//! admissible trajectory, no upper bound is finite; where it is solvable, the lower bound is
//! finite. The gap must shrink from one grid to the next. Also its refusals: models the
//! method does not support, and bad options.

#[path = "reference/exact.rs"]
#[allow(dead_code)]
mod exact;

mod common;

use exact::Truth;
use std::path::Path;

/// One problem, its grid sizes (every axis the same, the periodic one one point fewer),
/// extra arguments, and its closed form. The grids are small, for a debug build in CI; the
/// table of docs/accuracy.md has larger ones.
struct Case {
    name: &'static str,
    axes: &'static [&'static str],
    grids: [u32; 2],
    extra: &'static [&'static str],
    truth: fn(&str, &[f64]) -> Truth,
}

const CASES: [Case; 8] = [
    Case {
        name: "double_integrator",
        axes: &["x", "v"],
        grids: [31, 51],
        extra: &[],
        truth: exact::double_integrator,
    },
    Case {
        name: "zermelo",
        axes: &["x", "y"],
        grids: [41, 61],
        extra: &["--control", "h=9"],
        truth: exact::zermelo,
    },
    Case {
        name: "lq",
        axes: &["x", "v"],
        grids: [21, 31],
        extra: &[],
        truth: exact::lq,
    },
    Case {
        name: "wall",
        axes: &["x", "v"],
        grids: [41, 61],
        extra: &[],
        truth: exact::wall,
    },
    Case {
        name: "hysteresis",
        axes: &["x"],
        grids: [41, 161],
        extra: &[],
        truth: exact::hysteresis,
    },
    Case {
        name: "ball",
        axes: &["h", "v"],
        grids: [41, 61],
        extra: &[],
        truth: exact::ball,
    },
    Case {
        name: "attitude",
        axes: &["th", "w"],
        grids: [41, 61],
        extra: &[],
        truth: exact::attitude,
    },
    Case {
        name: "gears",
        axes: &["x"],
        grids: [41, 161],
        extra: &[],
        truth: exact::gears,
    },
];

/// What one grid's bounds showed.
#[derive(Debug, Default)]
struct Tally {
    /// Points whose value is known.
    known: usize,
    /// Of them, points with a finite upper bound.
    certified: usize,
    /// Mean gap over the known points with a finite upper bound.
    mean_gap: f64,
}

/// Runs `hybridc bound` on one problem at one grid size; checks every point; tallies.
fn check_grid(case: &Case, points: u32, dir: &Path) -> Tally {
    let model = format!("tests/reference/{}.hyb", case.name);
    let mut args: Vec<String> = vec!["bound".into(), model];
    for a in case.axes {
        let n = if *a == "th" { points - 1 } else { points };
        args.push("--grid".into());
        args.push(format!("{a}={n}"));
    }
    args.extend(case.extra.iter().map(|s| s.to_string()));
    let out = dir.join(format!("{}-{points}", case.name));
    args.push("--out".into());
    args.push(out.display().to_string());
    let run = common::hybridc(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        run.status.success(),
        "{}: {}",
        case.name,
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header[0], "mode");
    assert_eq!(&header[header.len() - 2..], ["lower", "upper"]);
    let mut tally = Tally::default();
    let mut gaps = 0.0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let p: Vec<f64> = f[1..f.len() - 2]
            .iter()
            .map(|s| s.parse().expect("coordinate"))
            .collect();
        let lower: f64 = f[f.len() - 2].parse().expect("lower");
        let upper: f64 = f[f.len() - 1].parse().expect("upper");
        assert!(lower <= upper, "{}: lower above upper at {line}", case.name);
        match (case.truth)(f[0], &p) {
            // The closed form does not apply (hysteresis outside a mode's invariant, where
            // the point is not a state and its value inf).
            Truth::Value(v) if v.is_nan() => {}
            Truth::Value(v) => {
                // The closed forms are exact to rounding: a billionth of slack.
                let slack = 1e-9 * v.abs().max(1.0);
                assert!(
                    lower <= v + slack && v - slack <= upper,
                    "{}: the value {v} is outside [{lower}, {upper}] at {line}",
                    case.name
                );
                tally.known += 1;
                if upper.is_finite() {
                    tally.certified += 1;
                    gaps += upper - lower;
                }
            }
            Truth::Solvable => assert!(
                lower.is_finite(),
                "{}: a solvable point has lower bound inf at {line}",
                case.name
            ),
            Truth::Unsolvable => assert!(
                upper.is_infinite(),
                "{}: a point with no admissible path has a finite upper bound at {line}",
                case.name
            ),
            Truth::Unknown => {}
        }
    }
    tally.mean_gap = gaps / tally.certified.max(1) as f64;
    tally
}

#[test]
fn the_closed_forms_lie_within_the_bounds_and_the_gap_shrinks() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut table =
        String::from("| problem | grid | known | certified | mean gap |\n|---|---|---|---|---|\n");
    for case in &CASES {
        let coarse = check_grid(case, case.grids[0], dir.path());
        let fine = check_grid(case, case.grids[1], dir.path());
        for (n, t) in case.grids.iter().zip([&coarse, &fine]) {
            table.push_str(&format!(
                "| {} | {n} | {} | {} | {:.4} |\n",
                case.name, t.known, t.certified, t.mean_gap
            ));
        }
        assert!(coarse.known > 0, "{}: no point compared", case.name);
        // The finer grid certifies at least the same share of the known points, and where
        // the coarse one certified a good part of them, with a smaller mean gap. (The
        // bouncing ball certifies none: its bounces accumulate, a Zeno limit that no finite
        // abstraction follows, docs/accuracy.md.)
        let share = |t: &Tally| t.certified as f64 / t.known.max(1) as f64;
        assert!(
            share(&fine) + 0.01 >= share(&coarse),
            "{}: the certified share fell from {} to {}",
            case.name,
            share(&coarse),
            share(&fine)
        );
        if share(&coarse) >= 0.5 {
            assert!(
                fine.mean_gap < coarse.mean_gap,
                "{}: the mean gap grew from {} to {}",
                case.name,
                coarse.mean_gap,
                fine.mean_gap
            );
        }
        if case.name != "ball" {
            assert!(fine.certified > 0, "{}: no finite upper bound", case.name);
        }
    }
    println!("{table}");
}

#[test]
fn models_the_method_does_not_support_are_refused() {
    for (model, says) in [
        ("examples/slip_grid.hyb", "has no flow"),
        ("examples/peg_in_hole.hyb", "maximizes a reward"),
        ("examples/inventory.hyb", "has no flow"),
    ] {
        let run = common::hybridc(&["bound", model]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{model}: {err}");
        assert!(err.contains(says), "{model}: {err}");
        assert!(!err.contains("panicked"), "{model}: {err}");
    }
}

#[test]
fn bad_options_are_usage_errors() {
    for bad in [["--dt", "0"], ["--dt", "nan"], ["--tolerance", "2"]] {
        let run = common::hybridc(&["bound", "tests/reference/gears.hyb", bad[0], bad[1]]);
        assert_eq!(run.status.code(), Some(2), "{bad:?}");
    }
}
