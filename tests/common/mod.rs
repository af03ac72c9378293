//! Helpers shared by the integration tests (all but `tests/cli.rs`, which tests the binary's
//! interface on its own terms): the examples, the front end under the default memory budget,
//! lowering, compiling, solving, the choice a policy takes, the `hybridc` binary, and the
//! settings of the stage snapshots.
//!
//! Each test file includes this module (`mod common;`) and uses a part of it.

#![allow(dead_code)]

use hybridc_compiler::{self as compiler, estimate, lower, model};
use hybridc_ir::interp::Interpreter;
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Stepper};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{self as runtime, Method, Model, NO_CHOICE, Solution, SolveOptions};
use std::path::PathBuf;
use std::process::{Command, Output};

/// The examples under `examples/`, by name, in the order of PROBLEMS.md (the inventory,
/// an impulse-control problem, last).
pub const EXAMPLES: [&str; 7] = [
    "peg_in_hole",
    "slip_grid",
    "thermostat",
    "bouncing_ball",
    "gearbox",
    "stairs",
    "inventory",
];

/// Every solver method, for the tests that pin values under each.
pub const METHODS: [Method; 3] = [
    Method::ValueIteration,
    Method::PolicyIteration,
    Method::IntervalIteration,
];

/// The source of `examples/NAME.hyb`.
pub fn example(name: &str) -> String {
    let path = format!("{}/examples/{name}.hyb", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The paths of every `examples/*.hyb`, sorted.
pub fn example_paths() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/examples"))
        .expect("examples/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "hyb"))
        .collect();
    v.sort();
    v
}

/// The front end (parse, check, graph, size estimate) under the default memory budget.
pub fn front(source: &str) -> compiler::Front {
    compiler::front_end(source, &[], estimate::DEFAULT_BUDGET)
}

/// The checked model; panics with the diagnostics when there is an error.
pub fn checked(source: &str) -> model::Model {
    let f = front(source);
    let errors: Vec<_> = f.diagnostics.iter().filter(|d| d.is_error()).collect();
    assert!(errors.is_empty(), "errors: {errors:?}");
    f.model.expect("checks")
}

/// The kernel IR of the source, planning over `use_`.
pub fn lowered(source: &str, use_: model::Use) -> KernelIr {
    lower::lower(&checked(source), use_).expect("lowers")
}

/// The kernel IR of the source with its own `use` setting (`use all` without one).
pub fn lowered_as_declared(source: &str) -> KernelIr {
    let m = checked(source);
    lower::lower(&m, m.solve.use_).expect("lowers")
}

/// The JIT-compiled kernels of the IR (verified by cranelift).
pub fn compiled(ir: &KernelIr) -> CompiledKernel {
    CompiledKernel::compile(ir.clone()).expect("compiles")
}

/// The solution with the default options.
pub fn solved(m: &dyn Model) -> Solution {
    runtime::solve(m, &SolveOptions::default()).expect("solves")
}

/// The solution by `method` to a tolerance of 1e-12, for values pinned to 1e-9.
pub fn solved_exactly(m: &dyn Model, method: Method) -> Solution {
    solved_to(m, method, 1e-12)
}

/// The solution by `method` to `tolerance`.
pub fn solved_to(m: &dyn Model, method: Method, tolerance: f64) -> Solution {
    let options = SolveOptions {
        method,
        tolerance,
        ..SolveOptions::default()
    };
    runtime::solve(m, &options).expect("solves")
}

/// The name of the choice the policy takes at `s` (empty at a target or an infeasible state).
pub fn chosen(m: &dyn Model, sol: &Solution, s: usize) -> String {
    match sol.policy[s] {
        NO_CHOICE => String::new(),
        c => m.choice_name(c),
    }
}

/// Asserts that the compiled and the interpreted termination conditions of every behavior of
/// `ir` agree at every state, after every kind of last step in `lasts` and every step count
/// in `steps`; returns how many of those cases end the behavior.
pub fn until_agrees(ir: &KernelIr, lasts: &[LastStep], steps: &[u64]) -> usize {
    let jit = compiled(ir);
    let interp = Interpreter::new(ir.clone());
    let mut ends = 0;
    for b in 0..ir.behaviors.len() {
        for s in 0..jit.num_states() {
            for &last in lasts {
                for &k in steps {
                    let compiled = Stepper::until(&jit, ir, b, s, last, k).expect("compiled");
                    let interpreted =
                        Stepper::until(&interp, ir, b, s, last, k).expect("interpreted");
                    assert_eq!(
                        compiled, interpreted,
                        "behavior {b} state {s} {last:?} {k} steps"
                    );
                    ends += usize::from(compiled);
                }
            }
        }
    }
    ends
}

/// The last row's `rms_error` of a learning curve (`curve.csv` of `hybridc learn`).
pub fn final_rms_error(curve: &str) -> f64 {
    curve
        .lines()
        .last()
        .and_then(|l| l.split(',').nth(1))
        .and_then(|x| x.parse().ok())
        .expect("an rms_error column")
}

/// Runs the `hybridc` binary in the repository root.
pub fn hybridc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hybridc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

/// Asserts that a run of the binary exited with 0, showing its standard error otherwise.
pub fn assert_success(o: &Output, what: &str) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The settings of a stage snapshot: named without the test module's prefix
/// (`gearbox__kernel`), the source as its description. Use as
/// `stage_settings(src).bind(|| insta::assert_snapshot!(name, text))`, so that the snapshot
/// is the calling file's.
pub fn stage_settings(source: &str) -> insta::Settings {
    let mut settings = insta::Settings::clone_current();
    settings.set_prepend_module_to_snapshot(false);
    settings.set_description(source.to_string());
    settings
}
