//! `--method fast_marching` (issue 11, item 1): the label-setting solver against value
//! iteration on every example and reference problem it applies to, against closed forms and an
//! independent dynamic program on discrete models (where it is exact in one pass), its refusal
//! of the models it does not apply to, and the command line.

mod common;

use common::{compiled, example, example_paths, hybridc, lowered, lowered_as_declared, solved_to};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::{Method, Model, NO_CHOICE, Objective, Solution, SolveError, SolveOptions};

/// Both methods are run to this residual before their values are compared.
const TOLERANCE: f64 = 1e-11;

/// The largest relative difference allowed between the two solutions. Each stops at a
/// residual of at most `TOLERANCE`, and is then within about `TOLERANCE / (1 - rho)` of the
/// fixed point, with `rho` the sweep's contraction; the slowest models here (the discounted
/// thermostat, the bouncing ball) need thousands of sweeps, so `rho` is near `1 - 1e-3`,
/// which gives about `1e-8`.
const AGREEMENT: f64 = 1e-7;

/// Solves `m` by fast marching to `tolerance`.
fn marched(m: &dyn Model, tolerance: f64) -> Result<Solution, SolveError> {
    let options = SolveOptions {
        method: Method::FastMarching,
        tolerance,
        ..SolveOptions::default()
    };
    hybridc_runtime::solve(m, &options)
}

/// Asserts that fast marching and value iteration give the same values (within
/// [`AGREEMENT`]) and the same `inf` states on `m`; returns the largest relative difference.
fn agrees_with_value_iteration(name: &str, m: &dyn Model) -> f64 {
    let vi = solved_to(m, Method::ValueIteration, TOLERANCE);
    let fm = marched(m, TOLERANCE).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(fm.converged && fm.residual <= TOLERANCE, "{name}");
    assert_eq!(fm.infeasible_states, vi.infeasible_states, "{name}");
    let mut worst = 0.0f64;
    for (s, (&f, &v)) in fm.values.iter().zip(&vi.values).enumerate() {
        if v.is_infinite() || f.is_infinite() {
            assert_eq!(f, v, "{name}: {} is {f} by fast marching", m.state_name(s));
            assert_eq!(fm.policy[s], NO_CHOICE, "{name}: {}", m.state_name(s));
            continue;
        }
        let diff = (f - v).abs() / v.abs().max(1.0);
        assert!(
            diff <= AGREEMENT,
            "{name}: {} is {f} by fast marching, {v} by value iteration",
            m.state_name(s)
        );
        worst = worst.max(diff);
    }
    worst
}

#[test]
fn every_example_that_minimizes_agrees_with_value_iteration() {
    for path in example_paths() {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let jit = compiled(&lowered_as_declared(&example(&name)));
        if jit.objective() == Objective::Maximize {
            // The peg maximizes a reward: refused, naming the alternative.
            let Err(SolveError::Unsupported(message)) = marched(&jit, TOLERANCE) else {
                panic!("{name}: a maximization must be refused");
            };
            assert!(message.contains("--method value_iteration"), "{message}");
            continue;
        }
        let worst = agrees_with_value_iteration(&name, &jit);
        eprintln!("{name}: largest relative difference {worst:.2e}");
    }
}

#[test]
fn every_reference_problem_agrees_with_value_iteration() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/reference");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("tests/reference")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "hyb"))
        .collect();
    paths.sort();
    assert_eq!(paths.len(), 8, "the eight reference problems");
    for path in paths {
        let source = std::fs::read_to_string(&path).expect("readable");
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let jit = compiled(&lowered_as_declared(&source));
        let worst = agrees_with_value_iteration(&name, &jit);
        eprintln!("{name}: largest relative difference {worst:.2e}");
    }
}

/// A 41 x 31 grid with unit moves along the axes and a diagonal move towards the corner at
/// 1.5: the shortest path from `(x, y)` to `(0, 0)` takes the diagonal `min(x, y)` times (1.5 <
/// 1 + 1) and the axis `|x - y|` times, so `V = 1.5 min(x, y) + |x - y|` (every value a
/// multiple of 0.5, exact in binary). The moves away from the target never help.
const GRID: &str = "system grid
state x: int in 0..40
state y: int in 0..30
target x == 0 && y == 0
action w { x := x - 1 } cost 1
action s { y := y - 1 } cost 1
action sw { x := x - 1; y := y - 1 } cost 1.5
action e { x := x + 1 } cost 1
action n { y := y + 1 } cost 1
";

#[test]
fn a_deterministic_grid_is_solved_exactly_in_one_pass() {
    let ir = lowered(GRID, Use::All);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for (name, m) in [("compiled", &jit as &dyn Model), ("interpreted", &interp)] {
        let sol = marched(m, 1e-12).expect("solves");
        // One finishing sweep, which found nothing to change.
        assert_eq!((sol.sweeps, sol.residual), (1, 0.0), "{name}");
        for x in 0..=40i64 {
            for y in 0..=30i64 {
                let s = ir.layout.encode(0, &[x, y]).expect("in range") as usize;
                let want = 1.5 * x.min(y) as f64 + (x - y).abs() as f64;
                assert_eq!(sol.values[s], want, "{name}: V({x}, {y})");
            }
        }
    }
}

/// Two modes joined by a controlled switch and an urgent jump. In `low` a step costs 1 and
/// `up` switches to `high` for 2.75; in `high` a step costs 0.5, but at `x == 12` the jump
/// `slip` (the only choice there) drops back to `low` for 1. The values were computed by an
/// independent Bellman-Ford iteration over this graph in Python (200 rounds of
/// `V_low(x) = min(1 + V_low(x+1), 2.75 + V_high(x))`, `V_high(12) = 1 + V_low(12)`,
/// `V_high(x) = 0.5 + V_high(x+1)` elsewhere): for example `V_low(0) = 17` (switch up at
/// once, slip at 12, walk to 13, switch up again: 2.75 + 6 + 1 + 1 + 2.75 + 3.5),
/// `V_low(12) = 7.25`, `V_high(12) = 8.25`, `V_low(14) = 5.75`.
const SHIFT: &str = "system shift
state x: int in 0..20
target x == 20
mode low {
  action step { x := x + 1 } cost 1
  switch up -> high cost 2.75
}
mode high {
  action step { x := x + 1 } cost 0.5
  jump slip when x == 12 -> low cost 1
}
";

#[test]
fn jumps_and_switches_between_modes_are_marched_through() {
    let low = [
        17.0, 16.5, 16.0, 15.5, 15.0, 14.25, 13.25, 12.25, 11.25, 10.25, 9.25, 8.25, 7.25, 6.25,
        5.75, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0,
    ];
    let high = [
        14.25, 13.75, 13.25, 12.75, 12.25, 11.75, 11.25, 10.75, 10.25, 9.75, 9.25, 8.75, 8.25, 3.5,
        3.0, 2.5, 2.0, 1.5, 1.0, 0.5, 0.0,
    ];
    let ir = lowered(SHIFT, Use::All);
    let jit = compiled(&ir);
    let sol = marched(&jit, 1e-12).expect("solves");
    assert_eq!((sol.sweeps, sol.residual), (1, 0.0));
    let vi = solved_to(&jit, Method::ValueIteration, 1e-12);
    for (mode, want) in [(0, low), (1, high)] {
        for (x, &v) in want.iter().enumerate() {
            let s = ir.layout.encode(mode, &[x as i64]).expect("in range") as usize;
            assert_eq!(sol.values[s], v, "V({mode}, {x})");
            assert_eq!(sol.policy[s], vi.policy[s], "policy at ({mode}, {x})");
        }
    }
    let at = |mode, x| ir.layout.encode(mode, &[x]).expect("in range") as usize;
    assert_eq!(jit.choice_name(sol.policy[at(0, 0)]), "switch:up");
    assert_eq!(jit.choice_name(sol.policy[at(1, 12)]), "jump:slip");
    assert_eq!(jit.choice_name(sol.policy[at(0, 12)]), "step");
}

#[test]
fn the_command_line_runs_it_from_the_flag_and_the_solve_block() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("shift.hyb");
    std::fs::write(
        &path,
        SHIFT.replace(
            "system shift",
            "system shift\nsolve { method fast_marching }",
        ),
    )
    .expect("writable");
    let path = path.to_string_lossy().to_string();
    let o = hybridc(&["check", &path]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = dir.path().join("out");
    let o = hybridc(&["run", &path, "--out", &out.to_string_lossy()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("method     fast marching"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    assert!(csv.contains("low,0,17,switch:up\n"), "{csv}");
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    assert!(
        summary.contains("\"method\": \"fast marching\""),
        "{summary}"
    );
    let o = hybridc(&["run", "examples/slip_grid.hyb", "--method", "fast_marching"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_maximization_and_a_negative_cost_are_refused_with_exit_1_and_the_alternative() {
    let o = hybridc(&[
        "run",
        "examples/peg_in_hole.hyb",
        "--method",
        "fast_marching",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("fast marching solves minimization problems with non-negative costs")
            && stderr.contains("use --method value_iteration"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    // A negative cost under `minimize` (value iteration solves it: -3 from x = 0) is refused
    // when the scan finds it, naming the first such choice and state.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("neg.hyb");
    std::fs::write(
        &path,
        "system neg\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost -1\n",
    )
    .expect("writable");
    let path = path.to_string_lossy().to_string();
    let o = hybridc(&["run", &path, "--method", "fast_marching"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("fast marching needs non-negative step costs, and choice `up` at (x=0) costs -1: use --method value_iteration"),
        "{stderr}"
    );
    let o = hybridc(&["run", &path]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("(x=0) = -3\n"));
}

#[test]
fn the_benchmark_maze_has_its_closed_form_value() {
    // `bench/maze.hyb` at N = 200: walls at x = 50 (gap at y >= 190) and x = 150 (gap at
    // y <= 9), so the shortest path from (0, 0) to (199, 0) climbs 190, crosses, descends
    // 181 to y = 9, crosses, descends the last 9: 190 + 181 + 9 = 380 moves along y and 199
    // along x, 579 in all.
    for method in ["fast_marching", "value_iteration"] {
        let o = hybridc(&[
            "run",
            "bench/maze.hyb",
            "--set",
            "N=200",
            "--method",
            method,
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(stdout.contains("(x=0, y=0) = 579\n"), "{method}: {stdout}");
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    // The slip grid takes the estimated (stochastic) path of the march and many sweeps.
    let jit = compiled(&lowered_as_declared(&example("slip_grid")));
    let with = |threads| {
        let options = SolveOptions {
            method: Method::FastMarching,
            threads,
            ..SolveOptions::default()
        };
        hybridc_runtime::solve(&jit, &options).expect("solves")
    };
    let (one, two) = (with(1), with(2));
    assert_eq!(one.values, two.values);
    assert_eq!(one.policy, two.policy);
    assert_eq!(one.sweeps, two.sweeps);
}
