//! `hybridc simulate` follows the solver: among jumps that hold at once it takes the one the
//! Bellman update takes, and it stops at a target reached within a rounding of a cell.

mod common;
#[allow(dead_code)]
#[path = "reference/exact.rs"]
mod exact;

use common::hybridc;
use hybridc_compiler::simulate::simulate;
use hybridc_compiler::{behavior, lower};
use hybridc_runtime::{self as runtime, Model, SolveOptions};

/// Runs `simulate` and returns (the total cost, how the run ended).
fn simulated(file: &str, from: &str) -> (f64, String) {
    let o = hybridc(&["simulate", file, "--from", from]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let total = text
        .lines()
        .find(|l| l.starts_with("total cost"))
        .and_then(|l| l.split_whitespace().nth(2))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let ended = text
        .lines()
        .find(|l| l.starts_with("rows"))
        .unwrap_or_default()
        .to_string();
    (total, ended)
}

/// A walker falling at unit speed from x = 3; at x = 0 two jumps hold at once: `slow`
/// (back to x = 1, cost 5) and `fast` (to x = 9.6, past the target x >= 9.5, cost 1). The
/// value is 3 (the fall) + 1 (the fast jump) = 4, whichever jump is declared first.
fn two_jumps(slow_first: bool) -> String {
    let slow = "  jump slow when x <= 0 -> fall { x := 1 } cost 5\n";
    let fast = "  jump fast when x <= 0 -> fall { x := 9.6 } cost 1\n";
    let (a, b) = if slow_first {
        (slow, fast)
    } else {
        (fast, slow)
    };
    format!(
        "system pick\nstate x: real in [0, 10]\ncontrol u in {{1}}\ntarget x >= 9.5\n\
         start in fall where x == 3\nmode fall {{\n  flow {{ x' = -u }}\n  cost 1\n{a}{b}}}\n\
         solve {{\n  grid x: 101\n  dt 0.1\n}}\n"
    )
}

#[test]
fn among_simultaneous_jumps_the_simulation_takes_the_solvers() {
    let dir = tempfile::tempdir().unwrap();
    for slow_first in [true, false] {
        let file = dir.path().join(format!("pick{slow_first}.hyb"));
        std::fs::write(&file, two_jumps(slow_first)).unwrap();
        let (total, ended) = simulated(file.to_str().unwrap(), "x=3");
        assert!(ended.contains("ended by `target`"), "{ended}");
        assert!(
            (total - 4.0).abs() < 1e-6,
            "slow first {slow_first}: {total}"
        );
    }
}

#[test]
fn the_stairs_end_at_the_door() {
    // The walk reaches x = 5.4999999999999885 by fine steps: within a billionth of a cell of
    // the target `x >= 5.5`, so the run ends there (it used to idle for ~1000 s). Its total
    // is within 2% of the value function at the start (12.75).
    let (total, ended) = simulated("examples/stairs.hyb", "x=0,mode=floor");
    assert!(ended.contains("ended by `target`"), "{ended}");
    assert!((total - 12.75).abs() / 12.75 < 0.02, "{total}");
}

/// Solves `source` as `simulate` does (its own `use`; with behaviors, the planning model) and
/// simulates from each start: `(value at the start, simulated total)` each.
fn value_and_total(source: &str, starts: &[(&str, &[f64])]) -> Vec<(f64, f64)> {
    let model = common::checked(source);
    let ir = lower::lower(&model, model.solve.use_).expect("lowers");
    let kernel = common::compiled(&ir);
    let planning = (!ir.behaviors.is_empty())
        .then(|| behavior::planning_model(&kernel, &ir, model.solve.max_steps).expect("plans"));
    let planner: &dyn Model = match &planning {
        Some(m) => m,
        None => &kernel,
    };
    let options = SolveOptions {
        tolerance: model.solve.tolerance,
        max_iterations: model.solve.max_iterations,
        ..SolveOptions::default()
    };
    let solution = runtime::solve(planner, &options).expect("solves");
    starts
        .iter()
        .map(|(mode, x)| {
            let m = model.mode_index(mode).expect("a mode");
            let t = simulate(
                &model,
                &ir,
                &solution.values,
                m,
                x.to_vec(),
                10_000,
                None,
                20,
            )
            .expect("simulates");
            (t.value_at_start, t.total)
        })
        .collect()
}

/// A start: mode, point, and the measured (value at the start, simulated total).
type Start = (&'static str, &'static [f64], (f64, f64));
/// A start of a reference problem (a point of one or two variables, as its closed form
/// takes it).
type Start2 = (&'static str, [f64; 2], (f64, f64));
/// Text replacements in a model file (`from`, `to`).
type Edits = &'static [(&'static str, &'static str)];

/// One start's agreement: the value and the simulated total within 10% of each other, and
/// each as measured (to 1e-6 relative: the numbers in the tables below).
fn assert_agrees(what: &str, got: (f64, f64), measured: (f64, f64)) {
    let (value, total) = got;
    println!(
        "{what}: value {value}, total {total}, ratio {:.4}",
        total / value
    );
    assert!(
        (total / value - 1.0).abs() <= 0.10,
        "{what}: simulated {total}, value {value}"
    );
    for (g, m) in [(value, measured.0), (total, measured.1)] {
        assert!(
            (g - m).abs() <= 1e-6 * m.abs().max(1.0),
            "{what}: {g} (measured {m})"
        );
    }
}

/// A model file's source with `from` replaced by `to` (a finer grid).
fn source(path: &str, edits: &[(&str, &str)]) -> String {
    let mut s = std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR")))
        .expect("the model file");
    for (from, to) in edits {
        assert!(s.contains(from), "{path} has no `{from}`");
        s = s.replace(from, to);
    }
    s
}

#[test]
fn simulated_totals_agree_with_the_value_function_on_the_examples() {
    // Measured: model, start, value, simulated total, ratio. `peg_in_hole` and `slip_grid`
    // have no flow (nothing to simulate in continuous time).
    let cases: [(&str, [Start; 3]); 4] = [
        (
            "examples/bouncing_ball.hyb",
            [
                // ratio 0.938, 0.917, 0.969: the rest is the value's grid error (101^2).
                (
                    "main",
                    &[2.0, 0.0],
                    (1.3217160345526338, 1.2399099597589218),
                ),
                (
                    "main",
                    &[1.5, 0.0],
                    (0.9588161694782624, 0.8789016232621282),
                ),
                ("main", &[3.0, 2.0], (2.6357107524453824, 2.554399151034857)),
            ],
        ),
        (
            "examples/gearbox.hyb",
            [
                // ratio 0.999 each (minimum time to the line, within a step).
                (
                    "gear1",
                    &[0.0, 0.0],
                    (14.94578838793715, 14.935000000000942),
                ),
                (
                    "gear1",
                    &[20.0, 5.0],
                    (12.659011373840173, 12.645000000000584),
                ),
                (
                    "gear2",
                    &[40.0, 15.0],
                    (8.517214632115012, 8.50499999999993),
                ),
            ],
        ),
        (
            "examples/stairs.hyb",
            [
                // ratio 1.013, 1.014, 1.011.
                ("floor", &[0.0], (12.754699707031248, 12.925000000000082)),
                ("floor", &[0.4], (12.185943603515623, 12.356250000000067)),
                ("tread1", &[2.5], (7.5656249999999945, 7.646875000000032)),
            ],
        ),
        (
            "examples/thermostat.hyb",
            [
                // ratio 0.955, 0.983, 0.990.
                ("on", &[11.0], (203.02393547730583, 193.87760998083496)),
                ("off", &[18.0], (43.09702560834677, 42.374259721004904)),
                ("on", &[21.0], (37.33739850985283, 36.94693733985085)),
            ],
        ),
    ];
    for (path, starts) in cases {
        let src = source(path, &[]);
        let points: Vec<(&str, &[f64])> = starts.iter().map(|(m, x, _)| (*m, *x)).collect();
        for ((m, x, measured), got) in starts.iter().zip(value_and_total(&src, &points)) {
            assert_agrees(&format!("{path} {m} {x:?}"), got, *measured);
        }
    }
}

#[test]
fn simulated_totals_agree_with_the_value_function_on_the_reference_problems_with_jumps() {
    // Measured: start, value, simulated total; the closed form T of docs/accuracy.md in the
    // comments. The values were re-measured when `run` began to stop on a proven error bound
    // (the ball's at 161 x 161 had been 1.9e-4 off the exact discrete solution, which
    // interval iteration gives as 0.6564337194 at (1, 0); the new one is within 2.2e-7).
    // Where the model has no control (hysteresis, ball) the simulation is the true
    // motion and its total equals T to 2e-6 (asserted to 1e-5); elsewhere it follows the
    // computed policy, so its total is at least T and (measured) within 7% of it.
    let ball161: Edits = &[("grid h: 41; grid v: 41", "grid h: 161; grid v: 161")];
    let cases: [(&str, Edits, [Start2; 3]); 5] = [
        // T = 1.070958, 1.277807, 1.194131: ratio 0.985, 0.972, 0.984.
        (
            "hysteresis",
            &[],
            [
                ("off", [1.0, 0.0], (1.0875543833644046, 1.070959941217455)),
                ("on", [1.0, 0.0], (1.3148224936352322, 1.2778090237909079)),
                ("off", [0.8, 0.0], (1.21324094412443, 1.1941332038466006)),
            ],
        ),
        // T = 0.611529, 1.421643, 0.723218: ratio 0.932, 0.962, 0.943 at 161 x 161. At the
        // file's 41 x 41 the value is 31%, 13% and 26% above the total (0.8010, 1.6111,
        // 0.9088), the total still T to 2e-7: the disagreement is the value function's
        // first-order grid error (0.19 at 41 points, halving with each refinement), not the
        // simulation.
        (
            "ball",
            ball161,
            [
                ("main", [1.0, 0.0], (0.6564335791557797, 0.6115292943099643)),
                ("main", [2.0, -1.0], (1.4775666779813699, 1.42164317983891)),
                ("main", [0.5, 3.0], (0.7668633894362369, 0.7232182870486378)),
            ],
        ),
        // T = 1.224196, 0.610860, 1.032408: ratio 1.006, 1.012, 1.007.
        (
            "gears",
            &[],
            [
                ("slow", [3.0, 0.0], (1.2173000578040047, 1.224444444444449)),
                ("fast", [1.5, 0.0], (0.6046191719890182, 0.6118518518518533)),
                ("slow", [2.0, 0.0], (1.0258892562323134, 1.0333333333333463)),
            ],
        ),
        // T = 1, 0.621320, 1.049510: ratio 0.968, 1.009, 1.002.
        (
            "double_integrator",
            &[],
            [
                ("main", [1.0, 0.0], (1.0386995596791064, 1.0050000000000006)),
                (
                    "main",
                    [-1.0, 0.5],
                    (0.6242134363131322, 0.6300000000000004),
                ),
                ("main", [1.5, -0.5], (1.078255967553837, 1.079999999999999)),
            ],
        ),
        // T = 2.083333, 2.833333, 1.166667: ratio 0.960, 0.968, 0.928.
        (
            "wall",
            &[],
            [
                ("main", [1.0, 0.5], (2.2608801820938504, 2.1712499999999877)),
                ("main", [0.5, 0.0], (3.02106997971167, 2.9250000000000163)),
                ("main", [2.0, 1.0], (1.3372746369433683, 1.2412499999999975)),
            ],
        ),
    ];
    for (problem, edits, starts) in cases {
        let src = source(&format!("tests/reference/{problem}.hyb"), edits);
        let dims = if matches!(problem, "hysteresis" | "gears") {
            1
        } else {
            2
        };
        let points: Vec<(&str, &[f64])> = starts.iter().map(|(m, x, _)| (*m, &x[..dims])).collect();
        for ((m, x, measured), got) in starts.iter().zip(value_and_total(&src, &points)) {
            let what = format!("{problem} {m} {:?}", &x[..dims]);
            assert_agrees(&what, got, *measured);
            let (truth, total) = (exact::closed_form(problem, m, *x), got.1);
            if matches!(problem, "hysteresis" | "ball") {
                assert!(
                    (total - truth).abs() <= 1e-5 * truth,
                    "{what}: {total} vs {truth}"
                );
            } else {
                assert!(
                    total >= truth * (1.0 - 1e-9),
                    "{what}: {total} below {truth}"
                );
                assert!(total <= truth * 1.07, "{what}: {total} vs {truth}");
            }
        }
    }
}

/// The line of `tests/hold.rs`: x' = u on [0, 2]; in `a` (cost 1) a jump at x >= 1 to `b`
/// (cost 2), the target x >= 1.5. `run_a` holds u = 1 until `jumped`; `half` holds u = 0.5
/// until `time >= 0.4` (twice the cost per distance: never chosen).
const LINE: &str = "system hold_line
state x: real in [0, 2]
control u: real in [0, 1]
mode a {
  invariant x <= 1.2
  flow { x' = u }
  cost 1
  jump go when x >= 1 -> b { x := 1 }
}
mode b {
  flow { x' = u }
  cost 2
}
target x >= 1.5
behavior run_a = hold u = 1 until jumped
behavior half = hold u = 0.5 until time >= 0.4
solve { grid x: 21; control u: 3; dt 0.1; use behaviors }
";

/// The rows' events of `trajectory.csv`, the total and the value printed, by `simulate FILE
/// --from FROM ARGS`.
fn events(file: &str, from: &str, args: &[&str]) -> (Vec<String>, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let mut all = vec!["simulate", file, "--from", from, "--out", out];
    all.extend(args);
    let o = hybridc(&all);
    common::assert_success(&o, "simulate");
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
        .and_then(|c| c.parse().ok());
    let events = rows.into_iter().map(|r| r[r.len() - 2].clone()).collect();
    (events, total.unwrap_or(f64::NAN), value)
}

#[test]
fn a_plan_over_behaviors_is_simulated_by_running_their_laws() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("line.hyb");
    std::fs::write(&file, LINE).unwrap();
    let file = file.to_str().unwrap();
    // From (a, 0.35) under `use behaviors` (the file's): `run_a` drives x at unit speed to
    // the jump at x = 1 (0.65 s at cost 1), where it ends (`jumped`); chosen again in `b`, it
    // runs 0.5 s at cost 2 to the target: 0.65 + 1.0 = 1.65 by hand, the value interpolated
    // between V(a, 0.3) = 1.7 and V(a, 0.4) = 1.6 (tests/hold.rs) is 1.65 too.
    let (ev, total, value) = events(file, "x=0.35,mode=a", &[]);
    assert!((total - 1.65).abs() < 1e-9, "{total}");
    assert!((value - 1.65).abs() < 1e-9, "{value}");
    let jump = ev.iter().position(|e| e == "jump:go").expect("the jump");
    assert_eq!(ev[0], "start");
    assert_eq!(ev.last().map(String::as_str), Some("target"));
    for (i, e) in ev.iter().enumerate() {
        if i > 0 && i != jump && i + 1 < ev.len() {
            assert_eq!(e, "behavior:run_a", "row {i} of {ev:?}");
        }
    }
    // 0.65 s in `a` is 7 steps of 0.1 (the 7th cut by the jump, its rest in `b`), then 5.
    assert_eq!(jump, 7, "{ev:?}");
    assert_eq!(ev.len(), 1 + 7 + 1 + 5 + 1, "{ev:?}");
    // `--use actions` overrides the file: the primitive flow steps at the levels (0, 0.5,
    // 1), no behavior. Measured: value 1.65, total 1.75 (the interpolated values near the
    // jump make u = 0.5 look as good as 1 for two steps).
    let (ev, total, value) = events(file, "x=0.35,mode=a", &["--use", "actions"]);
    assert!(ev.iter().all(|e| !e.starts_with("behavior:")), "{ev:?}");
    assert!(ev.iter().any(|e| e == "step"), "{ev:?}");
    assert!((total - 1.75).abs() < 1e-6, "{total}");
    assert!((total / value - 1.0).abs() <= 0.10, "{total} vs {value}");
}

#[test]
fn a_thermostat_planned_over_behaviors_simulates_to_its_value() {
    // The thermostat example with two laws: `warm` (P = clamp(0.5 (20 - T), 0, 1), in `on`,
    // until T >= 19.5 or 30 min) and `coast` (P = 0 for 2 min); under `--use behaviors` the
    // heater follows only these laws (no switches). Measured: value, simulated total, ratio.
    let src = common::example("thermostat").replace(
        "solve {",
        "behavior warm = hold P = clamp(0.5 * (20 - T), 0, 1) in on until T >= 19.5 || time >= 30\n\
         behavior coast = hold P = 0 until time >= 2\nsolve {",
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("thermostat.hyb");
    std::fs::write(&file, src).unwrap();
    let file = file.to_str().unwrap();
    for (from, value, measured) in [
        ("T=11,mode=on", 224.52937251589486, 215.1406957603726), // 0.958
        ("T=18,mode=off", 83.76500092976735, 82.34086654817993), // 0.983
        ("T=21,mode=on", 59.503697406678185, 58.801658541043054), // 0.988
    ] {
        let (ev, total, v) = events(file, from, &["--use", "behaviors"]);
        assert!(
            (total - measured).abs() < 1e-6 * measured,
            "{from}: {total}"
        );
        assert!((v - value).abs() < 1e-6 * value, "{from}: {v}");
        assert!(
            (total / value - 1.0).abs() <= 0.10,
            "{from}: {total} vs {value}"
        );
        assert!(
            ev.iter()
                .all(|e| !e.starts_with("step") && !e.starts_with("switch")),
            "{from}: {ev:?}"
        );
        assert!(
            ev.iter()
                .any(|e| e == "behavior:warm" || e == "behavior:coast")
        );
    }
}

/// A newcomer's exit problem with its target on the edge of the box: `x' = 1` on `[0, 1]`,
/// `target x >= 1`, cost 1, so the minimum time is `1 - x` exactly. From 0.05, off the grid
/// (cells of 0.05, dt 0.1), the last planning step from 0.95 would end at 1.05, outside the
/// box, through the target; the simulation used to refuse it and end `stuck` at 0.95.
#[test]
fn a_simulation_leaves_the_box_through_the_target_on_its_edge() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("edge.hyb");
    std::fs::write(
        &file,
        "system edge\nstate x: real in [0, 1]\nflow { x' = 1 }\ncost 1\ntarget x >= 1\nsolve { grid x: 21 }\n",
    )
    .expect("write");
    for from in ["x=0.05", "x=0.12"] {
        let (total, ended) = simulated(file.to_str().expect("utf-8"), from);
        let x0: f64 = from[2..].parse().expect("number");
        assert!(ended.contains("ended by `target`"), "{from}: {ended}");
        assert!((total - (1.0 - x0)).abs() < 1e-9, "{from}: {total}");
    }
}
