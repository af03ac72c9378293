//! The memory promise (H0035): a model too large for the budget or over a documented limit is
//! refused before anything is allocated, naming the quantity and by how much, whatever the
//! command. Each case runs the binary under an address-space cap (`prlimit --as`, where the
//! tool exists), so an allocation that escapes the estimate shows as an abort instead of a
//! passing test. Exit codes: 1 the model is refused (README, "Commands"). No case asserts a
//! time; the inputs are refused before any long computation.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The address-space cap the binary runs under (4 GB).
const CAP: &str = "--as=4000000000";

fn hybridc(args: &[&str]) -> Output {
    let bin = env!("CARGO_BIN_EXE_hybridc");
    let capped = Command::new("prlimit").arg("--version").output().is_ok();
    let mut cmd = if capped {
        let mut c = Command::new("prlimit");
        c.arg(CAP).arg(bin);
        c
    } else {
        Command::new(bin)
    };
    cmd.args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

/// Asserts that `args` exits 1 with `code` and every one of `needles` on stderr (and no abort).
fn refused(args: &[&str], code: &str, needles: &[&str]) {
    let o = hybridc(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    assert!(err.contains(code), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: missing {n:?} in {err}");
    }
    assert!(
        !err.contains("memory allocation") && !err.contains("panicked"),
        "{args:?}: {err}"
    );
}

/// Every command that builds the kernels, on file `f` with extra `opts`.
fn every_command(f: &str, from: &str, opts: &[&str], code: &str, needles: &[&str]) {
    let commands: [&[&str]; 6] = [
        &["check"],
        &["run"],
        &["emit", "kernel"],
        &["export", "prism"],
        &["simulate", "--from", from],
        &["learn", "--episodes", "1"],
    ];
    for c in commands {
        let mut args: Vec<&str> = c.to_vec();
        args.push(f);
        args.extend_from_slice(opts);
        refused(&args, code, needles);
    }
}

/// A 1-D model with a flow and one control on a 3-point grid.
fn tiny(levels: &str) -> String {
    format!(
        "system tiny\nstate x: real in [0, 1]\ncontrol u: real in [-1, 1]\n\
discount rate 0.5\ncost x^2 + u^2\nflow {{ x' = u }}\n\
solve {{ grid x: 3; control u: {levels} }}\n"
    )
}

#[test]
fn too_many_control_levels_are_refused_by_every_command() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(dir.path(), "tiny.hyb", &tiny("2000000"));
    every_command(
        f.to_str().unwrap(),
        "x=0",
        &[],
        "H0035",
        &["control `u` has 2000000 levels", "limit of 10000 levels"],
    );
}

#[test]
fn the_largest_level_count_is_refused_not_a_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(dir.path(), "tiny.hyb", &tiny("9223372036854775807"));
    let f = f.to_str().unwrap();
    // The levels' step cannot be told apart from the ends (H0020) before the size limit.
    for args in [
        &["check", f][..],
        &["run", f],
        &["check", f, "--control", "u=9223372036854775807"],
    ] {
        let o = hybridc(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("9223372036854775807 levels"),
            "{args:?}: {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("capacity overflow"),
            "{err}"
        );
    }
}

#[test]
fn a_huge_control_set_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let values: Vec<String> = (0..200_000).map(|i| i.to_string()).collect();
    let text = format!(
        "system set\nstate x: real in [0, 1]\ncontrol u in {{{}}}\n\
discount rate 0.5\ncost x^2\nflow {{ x' = u * 0.000001 }}\nsolve {{ grid x: 3 }}\n",
        values.join(", ")
    );
    let f = write(dir.path(), "set.hyb", &text);
    let f = f.to_str().unwrap();
    refused(&["check", f], "H0035", &["control `u` has 200000 levels"]);
    refused(&["run", f], "H0035", &["control `u` has 200000 levels"]);
}

#[test]
fn the_gearbox_with_too_many_levels_is_refused_by_its_kernels_size() {
    // 1000 levels of u: within the per-control limit, but the kernels would not fit 8 GiB.
    every_command(
        "examples/gearbox.hyb",
        "x=0,v=0,mode=gear1",
        &["--control", "u=1000"],
        "H0035",
        &["the kernels", "over the limit of 8.0 GiB"],
    );
    // With a smaller budget, fewer levels are refused the same way.
    refused(
        &[
            "check",
            "examples/gearbox.hyb",
            "--control",
            "u=200",
            "--memory-limit",
            "256",
        ],
        "H0035",
        &["the kernels", "over the limit of 256.0 MiB"],
    );
}

#[test]
fn a_fan_out_of_jumps_is_refused_by_the_choices_per_mode() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut text = String::from(
        "system fan\nstate x: real in [0, 1]\ndiscount rate 0.5\n\
mode m {\n  flow { x' = 0.1 }\n  cost 1\n",
    );
    for i in 0..30 {
        text.push_str(&format!("  jump j{i} when true -> m cost 1\n"));
    }
    text.push_str("}\nsolve { grid x: 3; dt 0.1 }\n");
    let f = write(dir.path(), "fan.hyb", &text);
    every_command(
        f.to_str().unwrap(),
        "x=0",
        &[],
        "H0035",
        &[
            "mode `m` would lower into 837931 choices",
            "limit of 100000 choices per mode",
        ],
    );
}

#[test]
fn the_behaviors_planning_table_counts() {
    // 1,000,000 states: 27 MiB of solver arrays, but a planning table of about 840 MiB
    // (language.md, "Memory estimate": 24 + 2 x 76 + 704 bytes a state).
    let dir = tempfile::tempdir().expect("tempdir");
    let text = "system table\nstate x: int in 0..999\nstate y: int in 0..999\n\
discount 0.9\ntarget x == 999\n\
action right { x := x + 1 } cost 1\naction up { y := y + 1 } cost 1\n\
behavior go = repeat right until x == 999\n\
solve { use all }\n";
    let f = write(dir.path(), "table.hyb", text);
    let f = f.to_str().unwrap();
    refused(
        &["check", f, "--memory-limit", "64"],
        "H0035",
        &[
            "the behaviors' planning table",
            "over the limit of 64.0 MiB",
        ],
    );
    refused(
        &["run", f, "--memory-limit", "64"],
        "H0035",
        &["the behaviors' planning table"],
    );
    // Planned over the actions alone, the same model fits: no table is built.
    let actions = text.replace("use all", "use actions");
    let g = write(dir.path(), "actions.hyb", &actions);
    let o = hybridc(&["check", g.to_str().unwrap(), "--memory-limit", "64"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // `--use` on the command line is estimated for the choice set it names.
    refused(
        &[
            "run",
            g.to_str().unwrap(),
            "--memory-limit",
            "64",
            "--use",
            "all",
        ],
        "H0035",
        &["the behaviors' planning table"],
    );
}

/// A walk up `0..3` to the target `x == 3`, one step `up` at a time, whose step cost is a chain
/// of `n` lets each using the one before twice: `a{i} = (a{i-1} + a{i-1}) / 2`. As a tree,
/// `a{n}` has 2^(n+1) - 1 nodes; its value is exactly `a0 = x` (doubling and halving a small
/// integer is exact in floating point), so the step from `x` costs `x + 1`.
fn doubling_lets(n: usize) -> String {
    let mut text = String::from("system lets\nstate x: int in 0..3\nlet a0 = x\n");
    for i in 1..=n {
        text.push_str(&format!("let a{i} = (a{} + a{}) / 2\n", i - 1, i - 1));
    }
    text.push_str(&format!(
        "target x == 3\naction up {{ x := x + 1 }} cost a{n} + 1\n"
    ));
    text
}

/// Lines of `hybridc emit KIND` of the file, after a successful run.
fn emitted(kind: &str, f: &str) -> String {
    let o = hybridc(&["emit", kind, f]);
    assert_eq!(o.status.code(), Some(0), "emit {kind}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn doubling_lets_are_shared_checked_run_and_emitted_in_linear_size() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut sizes = Vec::new();
    for n in [40, 200] {
        let f = write(dir.path(), &format!("lets{n}.hyb"), &doubling_lets(n));
        let f = f.to_str().unwrap();
        let o = hybridc(&["check", f]);
        assert_eq!(o.status.code(), Some(0), "{n} lets: {}", stderr(&o));
        // By hand: from x the walk pays (x + 1) + ... + 3, so V = 6, 5, 3, 0 at x = 0..3, and
        // every state starts (no `start`): the expected value is 14 / 4 = 3.5.
        for interpret in [false, true] {
            let mut args = vec!["run", f];
            if interpret {
                args.push("--interpret");
            }
            let o = hybridc(&args);
            let out = String::from_utf8_lossy(&o.stdout).into_owned();
            assert_eq!(o.status.code(), Some(0), "{n} lets: {}", stderr(&o));
            assert!(out.contains("expected value 3.5\n"), "{n} lets: {out}");
        }
        let model = emitted("model", f);
        let kernel = emitted("kernel", f);
        let clif = emitted("clif", f);
        // The instructions of the compiled code: the lines that define a value.
        let ops = clif.lines().filter(|l| l.contains(" = ")).count();
        sizes.push((n, model.len(), kernel.len(), ops));
        // PRISM has no shared values: the export refuses to write 2^n copies.
        refused(
            &["export", "prism", f],
            "",
            &["cannot export", "nodes of PRISM text"],
        );
    }
    // Linear growth: 200 lets take at most about 5 times what 40 take (the fixed part of the
    // text makes it less); copies of the let chain would be 2^160 times larger.
    let (a, b) = (sizes[0], sizes[1]);
    assert!(b.1 <= 6 * a.1, "emit model: {sizes:?}");
    assert!(b.2 <= 6 * a.2, "emit kernel: {sizes:?}");
    assert!(b.3 <= 6 * a.3, "compiled instructions: {sizes:?}");
    // And it does grow with the chain: every let is printed and compiled.
    assert!(b.1 > a.1 && b.3 > a.3, "{sizes:?}");
}

#[test]
fn a_model_at_the_control_level_limit_is_accepted_and_solved() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(dir.path(), "tiny.hyb", &tiny("10000"));
    let f = f.to_str().unwrap();
    let o = hybridc(&["check", f]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = hybridc(&["run", f, "--interpret"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // One level more is refused.
    refused(
        &["check", f, "--control", "u=10001"],
        "H0035",
        &["10001 levels"],
    );
}

#[test]
fn learn_keeps_a_bounded_curve() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(dir.path(), "tiny.hyb", &tiny("3"));
    let out = dir.path().join("out");
    let o = hybridc(&[
        "learn",
        f.to_str().unwrap(),
        "--episodes",
        "30000",
        "--max-steps",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let curve = std::fs::read_to_string(out.join("curve.csv")).expect("curve");
    let rows: Vec<&str> = curve.lines().skip(1).collect();
    assert!(rows.len() <= 10_001, "{} rows", rows.len());
    assert!(rows.len() >= 10_000, "{} rows", rows.len());
    assert!(
        rows.last().unwrap().starts_with("30000,"),
        "{:?}",
        rows.last()
    );
}

/// The double integrator `x' = v, v' = a60` where `a60` is `u` behind 60 doubling lets (a
/// tree of 2^61 nodes, shared as a DAG), with an `lqr` law linearized through the chain.
fn doubling_flow(n: usize) -> String {
    let mut text = String::from(
        "system di\nstate x: real in [-1, 1]\nstate v: real in [-1, 1]\ncontrol u: real in [-1, 1]\nlet a0 = u\n",
    );
    for i in 1..=n {
        text.push_str(&format!("let a{i} = (a{} + a{}) / 2\n", i - 1, i - 1));
    }
    text.push_str(&format!(
        "flow {{ x' = v; v' = a{n} }}\ntarget x >= 0.5 && v >= 0\n\
         behavior reg = hold u = lqr(Q = [1, 1], R = [1]) at (x = 0, v = 0) until time >= 0.5\n\
         solve {{ grid x: 11; grid v: 11 }}\n"
    ));
    text
}

#[test]
fn doubling_lets_in_a_flow_are_linearized_bounded_and_run_shared() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(dir.path(), "flow.hyb", &doubling_flow(60));
    let f = f.to_str().unwrap();
    // The linearization differentiates each shared value once; the gain is the double
    // integrator's closed form (tests/lqr.rs) for Q = I, R = 1: K = [1, sqrt(3)].
    let model = emitted("model", f);
    assert!(model.contains("K [[1.0, 1.732050807"), "{model}");
    // The certified bounds evaluate the flow's intervals once per shared value, and the
    // run and the bounds finish (the tree would have 2^61 nodes).
    for args in [["run", f], ["bound", f]] {
        let o = hybridc(&args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    }
}

/// A newcomer's minimum-time walk: the speed written as a `let` used twice (`v = speed +
/// speed`), `x' = v` with `u in [-1, 1]`, so the fastest walk to `x >= 1.5` takes `1.5 - x`
/// (the closed form). `run` finds it on the grid (to within one time step) and `bound`'s
/// certified bounds bracket it.
#[test]
fn a_flow_through_a_shared_let_runs_and_is_bounded_around_the_closed_form() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = write(
        dir.path(),
        "walk.hyb",
        "system walk\nstate x: real in [0, 2]\ncontrol u: real in [-1, 1]\nlet speed = 0.5 * u\n\
         let v = speed + speed\nflow { x' = v }\ncost 1\ntarget x >= 1.5\n\
         solve { grid x: 41; control u: 3 }\n",
    );
    let f = f.to_str().unwrap();
    let table = |args: &[&str]| -> Vec<Vec<String>> {
        let o = hybridc(args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        let out = args.iter().skip_while(|a| **a != "--out").nth(1).unwrap();
        let text = std::fs::read_to_string(Path::new(out).join("values.csv")).unwrap();
        text.lines()
            .skip(1)
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (run_dir, bound_dir) = (dir.path().join("run"), dir.path().join("bound"));
    let run = table(&["run", f, "--out", run_dir.to_str().unwrap()]);
    let bound = table(&["bound", f, "--out", bound_dir.to_str().unwrap()]);
    let exact = |x: f64| (1.5 - x).max(0.0);
    let mut compared = 0;
    for row in &run {
        let x: f64 = row[1].parse().unwrap();
        let v: f64 = row[2].parse().unwrap();
        // Steps of dt = 0.1 (the automatic step): exact where 1.5 - x is a whole number of
        // steps, otherwise at most one step above.
        let whole = [0.0, 0.5, 1.0].contains(&x);
        let err = v - exact(x);
        assert!(err > -1e-9 && err <= 0.1 + 1e-9, "run at x = {x}: {v}");
        assert!(!whole || err.abs() < 1e-9, "run at x = {x}: {v}");
    }
    for row in &bound {
        let (x, lo, hi): (f64, f64, f64) = (
            row[1].parse().unwrap(),
            row[2].parse().unwrap(),
            row[3].parse().unwrap(),
        );
        assert!(
            lo <= exact(x) + 1e-12 && exact(x) <= hi + 1e-12,
            "x = {x}: [{lo}, {hi}]"
        );
        compared += 1;
    }
    assert_eq!((run.len(), compared), (41, 41));
}
