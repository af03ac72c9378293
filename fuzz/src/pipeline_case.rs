//! One whole-pipeline fuzz case: bytes -> decode -> front end (under a small memory budget)
//! -> lowering -> cranelift JIT -> a few value-iteration sweeps.
//!
//! Shared by the `pipeline` cargo-fuzz target (through `hybridc_fuzz`) and by the
//! deterministic proptest `compiler/tests/pipeline_fuzz.rs` (through `#[path]`), so that both
//! check the same properties. Only `hybridc_compiler`, `hybridc_jit` and `hybridc_runtime` are
//! used, which both crates depend on.
//!
//! Properties checked (a panic is a finding):
//! - no stage panics;
//! - a front end or lowering that stops (`Halt::Diagnosed`) has an error among the
//!   diagnostics, and every diagnostic renders;
//! - a lowered model always compiles (`Halt::Codegen` is documented as a bug of hybridc);
//! - the solver returns a value or an error for the compiled kernels, never NaN values.

use hybridc_compiler::model::Use;
use hybridc_compiler::pipeline::{Halt, Pipeline};
use hybridc_runtime::{Method, SolveOptions, Sweep};

/// The memory budget of the front end (bytes): models estimated above it are refused there
/// (H0035) and so never reach lowering. Small, so that one execution stays in the tens of
/// milliseconds: compiling a kernel of about 10,000 expression nodes takes about a second in
/// an instrumented build, and the full-size examples (18 to 64 MiB estimated) stop here; the
/// small variants of `fuzz/seeds/` (7 points an axis, 2 control levels) pass it.
pub const MEMORY_BUDGET: u128 = 16 << 20;

/// Models with more states than this are not compiled or solved (they pass the budget but
/// would make one execution slow: the solver's qualitative pre-pass visits every state).
pub const MAX_STATES: usize = 5_000;

/// The most value-iteration sweeps per case.
pub const MAX_SWEEPS: u64 = 4;

/// Inputs longer than this are ignored (the examples are at most a few KiB).
pub const MAX_LEN: usize = 16 << 10;

/// What a case reached: for statistics in tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Reached {
    /// Too long, not text, or stopped by the front end.
    FrontEnd,
    /// Lowering refused it (H0039) or the model is over [`MAX_STATES`].
    Lowered,
    /// Compiled by cranelift and swept by the solver.
    Solved,
}

/// The stack of the thread a case runs on: the one `hybridc`'s `main` gives the front end
/// (`src/main.rs`), which recurses over expressions as deep as the nesting limit allows; on
/// a default 2 MiB (test) or 8 MiB (main) stack the seed `70_nesting_at_limit.hyb` overflows.
pub const STACK: usize = 512 << 20;

/// Runs one case on a thread with a [`STACK`] stack; panics on a finding (the panic of the
/// case, re-raised).
pub fn run(data: &[u8]) -> Reached {
    std::thread::scope(|s| {
        let case = std::thread::Builder::new()
            .stack_size(STACK)
            .spawn_scoped(s, || run_here(data))
            .expect("spawn the case thread");
        case.join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// Runs one case on the calling thread.
fn run_here(data: &[u8]) -> Reached {
    if data.len() > MAX_LEN {
        return Reached::FrontEnd;
    }
    let mut p = Pipeline::new("fuzz.hyb", data);
    let checked = match p.front_end(&[], MEMORY_BUDGET) {
        Ok(c) => c,
        Err(halt) => {
            assert!(matches!(halt, Halt::Diagnosed), "front end: {halt}");
            assert!(p.has_errors(), "front end stopped without an error");
            let _ = p.render_new(false);
            return Reached::FrontEnd;
        }
    };
    let _ = p.render_new(false);
    let model = checked.model;
    // Every `use` (the model's own one was already lowered by the front end): a lowering
    // error for one does not stop the others. Without behaviors, `all` lowers to the same
    // kernels as `actions` (and `behaviors` is refused before lowering), so it is skipped:
    // lowering and compiling a flow model's kernels dominate an execution.
    let uses: &[Use] = if model.behaviors.is_empty() {
        &[Use::Actions, Use::Behaviors]
    } else {
        &[Use::Actions, Use::Behaviors, Use::All]
    };
    // Both sweeps for every model: `all` with behaviors is swept by Jacobi; otherwise the
    // input's length picks one.
    let jacobi_for_actions = data.len() % 2 == 1;
    let mut reached = Reached::Lowered;
    for &use_ in uses {
        let ir = match p.lower(&model, use_) {
            Ok(ir) => ir,
            Err(halt) => {
                assert!(matches!(halt, Halt::Diagnosed), "lower: {halt}");
                assert!(p.has_errors(), "lowering stopped without an error");
                let _ = p.render_new(false);
                continue;
            }
        };
        let n = ir.layout.num_states as usize;
        if n > MAX_STATES {
            continue;
        }
        let kernel = match p.compile(ir) {
            Ok(k) => k,
            Err(halt) => panic!("a lowered model did not compile: {halt}"),
        };
        let options = SolveOptions {
            method: Method::ValueIteration,
            sweep: if use_ == Use::All || (use_ == Use::Actions && jacobi_for_actions) {
                Sweep::Jacobi
            } else {
                Sweep::GaussSeidel
            },
            max_iterations: MAX_SWEEPS,
            threads: 1,
            ..SolveOptions::default()
        };
        if let Ok(solution) = hybridc_runtime::solve(&kernel, &options) {
            assert!(
                solution.values.iter().all(|v| !v.is_nan()),
                "the solver returned NaN"
            );
        }
        reached = Reached::Solved;
    }
    reached
}
