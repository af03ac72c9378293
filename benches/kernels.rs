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

/// One in-place Gauss-Seidel sweep of a whole model at a time, timed.
struct Sweeper<'m> {
    model: &'m dyn Model,
    read: Vec<f64>,
    values: Vec<f64>,
    policy: Vec<u32>,
    times: Vec<f64>,
}

impl<'m> Sweeper<'m> {
    fn new(model: &'m dyn Model) -> Self {
        let n = model.num_states();
        Sweeper {
            model,
            read: vec![0.0; n],
            values: vec![0.0; n],
            policy: vec![0; n],
            times: Vec::new(),
        }
    }

    fn sweep(&mut self, forward: bool) {
        let t = Instant::now();
        let change = self
            .model
            .update_block(
                0,
                &self.read,
                &mut self.values,
                &mut self.policy,
                true,
                forward,
            )
            .expect("sweep");
        self.times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(change);
    }

    fn median(&mut self) -> f64 {
        self.times.sort_by(f64::total_cmp);
        self.times[self.times.len() / 2]
    }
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
    // The kernels take turns sweep by sweep, so that both see the same machine load.
    let (mut h, mut j, mut i) = (
        Sweeper::new(&hand),
        Sweeper::new(&compiled),
        Sweeper::new(&interp),
    );
    for k in 0..41 {
        h.sweep(k % 2 == 0);
        j.sweep(k % 2 == 0);
        if k % 8 == 0 {
            i.sweep(k % 2 == 0);
        }
    }
    let (t_hand, t_jit, t_interp) = (h.median(), j.median(), i.median());
    println!(
        "slip grid {n}x{n} ({} states), median of 41 interleaved Gauss-Seidel sweeps (interpreter: 6):",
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
