//! The reference suite (issue 10, item 7): eight continuous and hybrid control problems with
//! answers derived independently of hybridc (`tests/reference/exact.rs`, cross-checked by
//! `tests/reference/check.py`), each solved by the `hybridc` binary at three grid sizes. For
//! each run: the largest and the mean error over the states the reference covers, the error
//! at a named point, the observed order log2(e_coarse / e_fine) of both, the run time, and
//! the `inf` counts: states the continuous problem can solve that came back `inf`, and states
//! it cannot solve that came back finite. The table is printed (`-- --nocapture`, and on
//! failure) and reproduced in `docs/accuracy.md`.
//!
//! `cargo test --test reference -- --nocapture` runs every grid (under 20 s in a debug
//! build on two cores, under 10 s in release) and prints the table;
//! `HYBRIDC_REFERENCE_ONLY=NAME` runs one problem. The bounds are in one table, `BOUNDS`; every failure is collected and reported
//! together, after the table.

mod common;
#[path = "reference/exact.rs"]
mod exact;

use exact::Truth;
use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// One reference problem: `tests/reference/NAME.hyb`, the grid of each real axis at the three
/// levels, the classification of its states, and a named point (a grid point at every level)
/// whose error is reported.
struct Problem {
    name: &'static str,
    grids: &'static [(&'static str, [u32; 3])],
    truth: fn(&str, &[f64]) -> Truth,
    point: (&'static str, [f64; 2]),
}

const PROBLEMS: [Problem; 8] = [
    Problem {
        name: "double_integrator",
        grids: &[("x", [41, 81, 161]), ("v", [41, 81, 161])],
        truth: exact::double_integrator,
        point: ("main", [1.0, 0.0]),
    },
    Problem {
        name: "zermelo",
        grids: &[("x", [21, 41, 81]), ("y", [21, 41, 81])],
        truth: exact::zermelo,
        point: ("main", [-0.8, 0.4]),
    },
    Problem {
        name: "lq",
        grids: &[("x", [21, 41, 81]), ("v", [21, 41, 81])],
        truth: exact::lq,
        point: ("main", [1.0, 0.0]),
    },
    Problem {
        name: "wall",
        grids: &[("x", [41, 81, 161]), ("v", [41, 81, 161])],
        truth: exact::wall,
        point: ("main", [0.0, 0.0]),
    },
    Problem {
        name: "hysteresis",
        grids: &[("x", [41, 81, 161])],
        truth: exact::hysteresis,
        point: ("on", [1.0, 0.0]),
    },
    Problem {
        name: "ball",
        grids: &[("h", [41, 81, 161]), ("v", [41, 81, 161])],
        truth: exact::ball,
        point: ("main", [1.25, 0.0]),
    },
    Problem {
        name: "attitude",
        grids: &[("th", [40, 80, 160]), ("w", [41, 81, 161])],
        truth: exact::attitude,
        point: ("main", [-FRAC_PI_2, 0.0]),
    },
    Problem {
        name: "gears",
        grids: &[("x", [41, 81, 161])],
        truth: exact::gears,
        point: ("slow", [1.5, 0.0]),
    },
];

/// The bounds, one row per problem: the largest error and the mean error allowed at each
/// level, and the least observed order of the mean error between consecutive levels. Where
/// main converges (zermelo, lq's compared region, hysteresis, gears) they are the measured
/// numbers of docs/accuracy.md plus about 25% (orders: measured 0.96 to 1.08, bound 0.85 or
/// 0.9; zermelo's below). Where main does not yet (state constraints: double_integrator, wall, ball; the
/// periodic axis: attitude) they are what a first-order scheme should meet: the ball's from
/// a variant whose box is invariant (a ceiling and a terminal speed outside the compared
/// energies: 0.253/0.129/0.064 max, 0.190/0.096/0.047 mean), the others scaled from the
/// error at the named point and from zermelo. Re-tune here once those land.
const BOUNDS: [(&str, [f64; 3], [f64; 3], f64); 8] = [
    // Max error on the switching curve from the box's corner (v = 2, x = -2), where T has
    // a kink: measured 0.306, 0.242, 0.204 (order 0.3); the mean converges at 0.90, 0.83.
    (
        "double_integrator",
        [0.34, 0.27, 0.23],
        [0.05, 0.027, 0.015],
        0.75,
    ),
    // Measured max 0.106, 0.072, 0.048; mean 0.059, 0.040, 0.024 (orders 0.56, 0.75; 0.80
    // on to 161 x 161, mean 0.0135). Until targets held within a billionth of a cell the
    // disk left out (0.1, 0) and (0, 0.1), whose coordinates round above 0.1, and kept their
    // mirrors: errors twice as large on the coarse grids (mean 0.134, 0.066, 0.031), of the
    // target's own O(h), which made the order look like 1.
    ("zermelo", [0.13, 0.09, 0.06], [0.074, 0.05, 0.03], 0.5),
    ("lq", [0.36, 0.17, 0.086], [0.17, 0.083, 0.042], 0.85),
    // Measured max 0.206, 0.115, 0.060; mean 0.165, 0.081, 0.046 (orders 1.03, 0.83).
    ("wall", [0.23, 0.13, 0.067], [0.185, 0.09, 0.051], 0.75),
    (
        "hysteresis",
        [0.075, 0.037, 0.018],
        [0.042, 0.02, 0.0099],
        0.9,
    ),
    // Measured max 0.252, 0.129, 0.064; mean 0.189, 0.095, 0.047 (orders 0.99, 1.01).
    ("ball", [0.28, 0.145, 0.072], [0.21, 0.106, 0.053], 0.85),
    // Slow: every optimal path ends riding a switching curve at up to |w| = 2.75, where the
    // value has a kink. Measured max 0.822, 0.715, 0.574; mean 0.265, 0.197, 0.137 (orders
    // 0.42, 0.53). The periodic axis is not the cause: the same problem unrolled on
    // [-3 PI, 3 PI] without `periodic` agrees within 3.3e-6 where |w| < 2.5.
    ("attitude", [0.9, 0.79, 0.64], [0.29, 0.22, 0.152], 0.35),
    (
        "gears",
        [0.028, 0.014, 0.0072],
        [0.0104, 0.0053, 0.0027],
        0.9,
    ),
];

/// What one run gave, against the reference.
#[derive(Debug, Default)]
struct Measured {
    states: usize,
    compared: usize,
    max: f64,
    mean: f64,
    at_point: Option<f64>,
    solvable: usize,
    inf_solvable: usize,
    finite_unsolvable: usize,
    seconds: f64,
}

/// Runs `hybridc run` on the problem at `level` and measures its values against the truth.
fn measure(p: &Problem, level: usize) -> Result<Measured, String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let file = format!("tests/reference/{}.hyb", p.name);
    let out = dir.path().join("out");
    let mut args = vec![
        "run".to_string(),
        file,
        "--out".to_string(),
        out.to_str().expect("utf-8 path").to_string(),
    ];
    for (axis, n) in p.grids {
        args.push("--grid".to_string());
        args.push(format!("{axis}={}", n[level]));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let start = Instant::now();
    let o = common::hybridc(&args);
    let seconds = start.elapsed().as_secs_f64();
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        return Err(format!(
            "hybridc run failed: {}",
            err.lines().next().unwrap_or("")
        ));
    }
    let mut m = compare(p, &out.join("values.csv"))?;
    m.seconds = seconds;
    Ok(m)
}

/// Reads `values.csv` (`mode,<axes>,value,action`) and compares it with the truth.
fn compare(p: &Problem, csv: &Path) -> Result<Measured, String> {
    let text = std::fs::read_to_string(csv).map_err(|e| e.to_string())?;
    let axes = p.grids.len();
    let mut m = Measured::default();
    let mut sum = 0.0;
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.splitn(axes + 3, ',').collect();
        let coords: Vec<f64> = f[1..=axes].iter().map(|c| c.parse().unwrap()).collect();
        let value: f64 = f[axes + 1]
            .parse()
            .map_err(|_| format!("bad value: {line}"))?;
        m.states += 1;
        let truth = (p.truth)(f[0], &coords);
        let solvable = matches!(truth, Truth::Value(_) | Truth::Solvable);
        m.solvable += usize::from(solvable);
        m.inf_solvable += usize::from(solvable && !value.is_finite());
        m.finite_unsolvable += usize::from(truth == Truth::Unsolvable && value.is_finite());
        // The errors are taken over the finite values; the `inf` ones are counted above.
        if let (Truth::Value(r), true) = (truth, value.is_finite()) {
            let e = (value - r).abs();
            m.compared += 1;
            sum += e;
            m.max = m.max.max(e);
            let (mode, at) = p.point;
            if f[0] == mode && coords.iter().zip(at).all(|(c, a)| (c - a).abs() < 1e-9) {
                m.at_point = Some(value - r);
            }
        }
    }
    m.mean = if m.compared > 0 {
        sum / m.compared as f64
    } else {
        f64::NAN
    };
    Ok(m)
}

/// log2(coarse / fine), the observed order of an error that halves with the cell.
fn order(coarse: f64, fine: f64) -> f64 {
    (coarse / fine).log2()
}

#[test]
fn the_reference_problems_converge_to_their_known_answers() {
    let only = std::env::var("HYBRIDC_REFERENCE_ONLY").ok();
    let mut table = String::from(
        "| problem | grid | states | compared (finite) | max error | order | mean error | order \
         | error at point | inf where solvable | finite where unsolvable | seconds |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut failures = Vec::new();
    for p in &PROBLEMS {
        if only.as_deref().is_some_and(|o| o != p.name) {
            continue;
        }
        let bounds = BOUNDS.iter().find(|b| b.0 == p.name).expect("bounds");
        let mut runs: Vec<Measured> = Vec::new();
        for level in 0..3 {
            let grid: Vec<String> = p.grids.iter().map(|(_, n)| n[level].to_string()).collect();
            let grid = grid.join("x");
            let m = match measure(p, level) {
                Ok(m) => m,
                Err(e) => {
                    failures.push(format!("{} at {grid}: {e}", p.name));
                    let _ = writeln!(table, "| {} | {grid} | failed: {e} |", p.name);
                    break;
                }
            };
            let (o_max, o_mean) = match runs.last() {
                Some(prev) => (order(prev.max, m.max), order(prev.mean, m.mean)),
                None => (f64::NAN, f64::NAN),
            };
            let _ = writeln!(
                table,
                "| {} | {grid} | {} | {} | {} | {} | {} | {} | {} | {} of {} | {} | {:.2} |",
                p.name,
                m.states,
                m.compared,
                fmt_error(m.compared, m.max),
                fmt_order(o_max),
                fmt_error(m.compared, m.mean),
                fmt_order(o_mean),
                m.at_point.map_or("-".to_string(), |e| format!("{e:+.4}")),
                m.inf_solvable,
                m.solvable,
                m.finite_unsolvable,
                m.seconds
            );
            check(p.name, &grid, level, &m, o_mean, bounds, &mut failures);
            runs.push(m);
        }
    }
    println!("{table}");
    assert!(
        failures.is_empty(),
        "{} failures:\n{}\n\n{table}",
        failures.len(),
        failures.join("\n")
    );
}

fn fmt_error(compared: usize, e: f64) -> String {
    if compared == 0 {
        "-".to_string()
    } else {
        format!("{e:.4}")
    }
}

fn fmt_order(o: f64) -> String {
    if o.is_nan() {
        "-".to_string()
    } else {
        format!("{o:.2}")
    }
}

/// The assertions on one run: something compared, no `inf` where the problem is solvable,
/// no finite value where it is not, the errors within their bounds, the order at least its
/// bound (from the second level on).
fn check(
    name: &str,
    grid: &str,
    level: usize,
    m: &Measured,
    o_mean: f64,
    bounds: &(&str, [f64; 3], [f64; 3], f64),
    failures: &mut Vec<String>,
) {
    let at = format!("{name} at {grid}");
    if m.compared == 0 {
        failures.push(format!("{at}: no state compared"));
    }
    if m.inf_solvable > 0 {
        failures.push(format!("{at}: {} solvable states are inf", m.inf_solvable));
    }
    if m.finite_unsolvable > 0 {
        failures.push(format!(
            "{at}: {} unsolvable states are finite",
            m.finite_unsolvable
        ));
    }
    if !at_most(m.max, bounds.1[level]) {
        failures.push(format!(
            "{at}: max error {} above {}",
            m.max, bounds.1[level]
        ));
    }
    if !at_most(m.mean, bounds.2[level]) {
        failures.push(format!(
            "{at}: mean error {} above {}",
            m.mean, bounds.2[level]
        ));
    }
    if level > 0 && !at_most(bounds.3, o_mean) {
        failures.push(format!(
            "{at}: order of the mean error {o_mean} below {}",
            bounds.3
        ));
    }
}

/// `a <= b`, false when either is NaN (so that a NaN error or order fails).
fn at_most(a: f64, b: f64) -> bool {
    matches!(
        a.partial_cmp(&b),
        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
    )
}

/// The closed forms agree with the values `check.py` computed by other means, and the
/// Riccati solution solves its equation.
#[test]
fn the_closed_forms_match_the_independent_computations() {
    let p = exact::lq_riccati(1.0);
    let r = exact::lq_residual(p, 1.0);
    assert!(r.iter().all(|x| x.abs() < 1e-12), "{r:?}");
    assert!(
        p[0] > 0.0 && p[0] * p[2] > p[1] * p[1],
        "not positive definite: {p:?}"
    );
    assert!(!exact::CHECKS.is_empty());
    for &(name, mode, at, want) in exact::CHECKS {
        let got = exact::closed_form(name, mode, at);
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "{name} {mode} {at:?}: closed form {got}, check.py {want}"
        );
    }
    // Every named point of the table is among the checked ones, and has a value there.
    for p in &PROBLEMS {
        let (mode, at) = p.point;
        assert!(
            exact::CHECKS
                .iter()
                .any(|c| c.0 == p.name && c.1 == mode && c.2 == at),
            "{}: the named point is not checked",
            p.name
        );
        assert!(
            matches!((p.truth)(mode, &at), Truth::Value(_)),
            "{}: the named point is not compared",
            p.name
        );
    }
}
