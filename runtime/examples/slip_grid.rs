//! Solves the hand-written slip grid with every method and prints timings.
//!
//! Usage: `cargo run --release -p hybridc-runtime --example slip_grid -- [n] [threads]
//! [max_iterations] [vi|pi|ii]`.

use std::time::Instant;

use hybridc_runtime::reference::SlipGrid;
use hybridc_runtime::{Method, SolveOptions, solve};

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let threads: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(0);
    let max_iterations: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(100_000);
    let only = args.next();
    let grid = SlipGrid { n };
    for (name, method) in [
        ("vi", Method::ValueIteration),
        ("pi", Method::PolicyIteration),
        ("ii", Method::IntervalIteration),
    ] {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let options = SolveOptions {
            method,
            threads,
            max_iterations,
            tolerance: 1e-8,
            ..SolveOptions::default()
        };
        let start = Instant::now();
        match solve(&grid, &options) {
            Ok(sol) => println!(
                "{method}: {} states, {} iterations, {} sweeps, residual {:.2e}, V(0) = {:.6}, {:.3} s",
                n * n,
                sol.iterations,
                sol.sweeps,
                sol.residual,
                sol.values[0],
                start.elapsed().as_secs_f64()
            ),
            Err(e) => println!("{method}: {e} ({:.3} s)", start.elapsed().as_secs_f64()),
        }
    }
}
