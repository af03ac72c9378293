//! Per-sweep time of the compiled slip-grid kernel against the hand-written Rust kernel (the
//! limit) and the reference interpreter, measured side by side in one run.
//!
//! Run: `cargo bench --bench kernels` (optionally `-- N` for the grid side, default 300).

use hybridc_compiler::{check::Override, estimate, front_end, lower, model::Use};
use hybridc_ir::interp::Interpreter;
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{
    Model,
    reference::{DoubleIntegrator, SlipGrid},
};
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

fn compiled(file: &str, set: &[Override]) -> (CompiledKernel, Interpreter) {
    let source =
        std::fs::read_to_string(format!("{}/{file}", env!("CARGO_MANIFEST_DIR"))).expect("model");
    let model = front_end(&source, set, estimate::DEFAULT_BUDGET)
        .model
        .expect("checks");
    let ir = lower::lower(&model, Use::Actions).expect("lowers");
    (
        CompiledKernel::compile(ir.clone()).expect("compiles"),
        Interpreter::new(ir),
    )
}

fn compare(title: &str, hand: &dyn Model, compiled: &dyn Model, interp: &dyn Model) {
    // The kernels take turns sweep by sweep, so that both see the same machine load.
    let (mut h, mut j, mut i) = (
        Sweeper::new(hand),
        Sweeper::new(compiled),
        Sweeper::new(interp),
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
        "{title} ({} states), median of 41 interleaved Gauss-Seidel sweeps (interpreter: 6):",
        hand.num_states()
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

fn main() {
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(300);
    let set = [Override::constant("N", n.to_string())];
    let (jit, interp) = compiled("examples/slip_grid.hyb", &set);
    compare(
        &format!("slip grid {n}x{n}"),
        &SlipGrid { n },
        &jit,
        &interp,
    );
    // The 2-D flow model: the same grid spacing ratio as bench/double_integrator.hyb.
    let m = n + 1;
    let dt = 4.0 / (m - 1) as f64;
    let set = [
        Override::constant("N", m.to_string()),
        Override::constant("DT", format!("{dt}")),
    ];
    let (jit, interp) = compiled("bench/double_integrator.hyb", &set);
    compare(
        &format!("double integrator {m}x{m} (flows, interpolation)"),
        &DoubleIntegrator { n: m, dt },
        &jit,
        &interp,
    );
}
