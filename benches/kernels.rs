//! Per-sweep time of the compiled slip-grid kernel against the hand-written Rust kernel (the
//! limit) and the reference interpreter, measured side by side in one run.
//!
//! Run: `cargo bench --bench kernels` (optionally `-- N` for the grid side, default 300).

use hybridc_compiler::{
    check::Override, estimate, front_end, interp::Interpreter, jit::CompiledKernel, lower,
    model::Use,
};
use hybridc_runtime::{Model, reference::SlipGrid};
use std::time::Instant;

fn sweep_seconds(model: &dyn Model, sweeps: usize) -> f64 {
    let n = model.num_states();
    let read = vec![0.0; n];
    let mut values = vec![0.0; n];
    let mut policy = vec![0u32; n];
    let mut times = Vec::new();
    for i in 0..sweeps {
        let t = Instant::now();
        let change = model
            .update_block(0, &read, &mut values, &mut policy, true, i % 2 == 0)
            .expect("sweep");
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(change);
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn main() {
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(300);
    let source = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/slip_grid.hyb"
    ))
    .expect("example");
    let set = [Override {
        name: "N".into(),
        value: n.to_string(),
    }];
    let model = front_end(&source, &set, estimate::DEFAULT_BUDGET)
        .model
        .expect("checks");
    let ir = lower::lower(&model, Use::Actions).expect("lowers");
    let compiled = CompiledKernel::compile(ir.clone()).expect("compiles");
    let interp = Interpreter::new(ir);
    let hand = SlipGrid { n };
    let t_hand = sweep_seconds(&hand, 21);
    let t_jit = sweep_seconds(&compiled, 21);
    let t_interp = sweep_seconds(&interp, 3);
    println!(
        "slip grid {n}x{n} ({} states), median time of one Gauss-Seidel sweep:",
        n * n
    );
    println!("  hand-written Rust kernel  {:8.3} ms", t_hand * 1e3);
    println!(
        "  compiled kernel (JIT)     {:8.3} ms   speed vs hand-written: {:.2}x",
        t_jit * 1e3,
        t_hand / t_jit
    );
    println!(
        "  reference interpreter     {:8.3} ms   JIT speed-up over it: {:.1}x",
        t_interp * 1e3,
        t_interp / t_jit
    );
}
