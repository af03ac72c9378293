//! Simulated primitive steps per second of learning on one core: Q-learning on the peg and
//! on the slip grid, the compiled successor function sampling every step.
//!
//! Run: `cargo bench --bench learning`.

use hybridc_compiler::check::Override;
use hybridc_compiler::learn::{LearnOptions, learn};
use hybridc_compiler::model::{Algorithm, Use};
use hybridc_compiler::{estimate, front_end, lower};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::Model;
use std::time::Instant;

fn bench(
    file: &str,
    set: &[Override],
    algorithm: Algorithm,
    use_: Use,
    episodes: u64,
    max_steps: u64,
) {
    let path = format!("{}/examples/{file}", env!("CARGO_MANIFEST_DIR"));
    let source = std::fs::read_to_string(&path).expect("example");
    let model = front_end(&source, set, estimate::DEFAULT_BUDGET)
        .model
        .expect("checks");
    let ir = lower::lower(&model, use_).expect("lowers");
    let kernel = CompiledKernel::compile(ir.clone()).expect("compiles");
    let n = kernel.num_states();
    let starts: Vec<usize> = (0..n)
        .filter(|s| kernel.terminal(*s).is_none())
        .take(64)
        .collect();
    let reference = vec![0.0; n];
    let policy = vec![0u32; n];
    let options = LearnOptions {
        algorithm,
        episodes,
        alpha: 0.1,
        alpha_decay: 0.0,
        epsilon: 0.2,
        epsilon_decay: 0.0,
        seed: 1,
        max_steps,
        behavior_max_steps: 10_000,
        record_errors: false,
        progress: None,
    };
    let t = Instant::now();
    let learned = learn(&kernel, &ir, &starts, &reference, &policy, &options).expect("learns");
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{file:<18} {:<12} {:>11} steps in {secs:6.3} s: {:6.1} million steps/s",
        algorithm.name(),
        learned.steps,
        learned.steps as f64 / secs / 1e6
    );
}

/// One benchmark run: file, constant overrides, algorithm, choice set, episodes, steps per
/// episode.
type Run<'a> = (&'a str, &'a [Override], Algorithm, Use, u64, u64);

fn main() {
    // An argument selects the runs whose file name contains it.
    let only = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .unwrap_or_default();
    println!("learning on one core, errors not recorded (the simulator and the updates alone):");
    let n30 = [Override::constant("N", "30")];
    let runs: [Run; 3] = [
        (
            "peg_in_hole.hyb",
            &[],
            Algorithm::QLearning,
            Use::Actions,
            2_000_000,
            1000,
        ),
        (
            "peg_in_hole.hyb",
            &[],
            Algorithm::IntraOption,
            Use::Behaviors,
            500_000,
            1000,
        ),
        (
            "slip_grid.hyb",
            &n30,
            Algorithm::QLearning,
            Use::Actions,
            20_000,
            2000,
        ),
    ];
    for (file, set, algorithm, use_, episodes, max_steps) in runs {
        if file.contains(&only) {
            bench(file, set, algorithm, use_, episodes, max_steps);
        }
    }
}
