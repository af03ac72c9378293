//! `hybridc learn`: reinforcement learning on the compiled model, with its learning curve
//! measured against the planner's values for the same choice set.

use crate::cli::{ModelArgs, front};
use crate::run::{existing_states, fmt_value, lower, start_states, write_values};
use clap::ValueEnum;
use hybridc_compiler::behavior::{self, Stepper};
use hybridc_compiler::learn::{self, LearnOptions};
use hybridc_compiler::model::{Algorithm, Use};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{self as runtime, Model, SolveOptions};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Options of `hybridc learn` (each overrides the model's `learn` block).
#[derive(clap::Args, Clone)]
pub struct LearnArgs {
    /// The algorithm.
    #[arg(long, value_enum)]
    algorithm: Option<AlgorithmArg>,
    /// What the learner may choose from.
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Episodes.
    #[arg(long)]
    episodes: Option<u64>,
    /// Learning rate (the step size of each update).
    #[arg(long)]
    alpha: Option<f64>,
    /// Decaying step size: alpha / (1 + D * visits of the state-choice pair); 0 is constant.
    #[arg(long, default_value_t = 0.0, value_name = "D")]
    alpha_decay: f64,
    /// Exploration rate of the epsilon-greedy choice.
    #[arg(long)]
    epsilon: Option<f64>,
    /// Decaying exploration: epsilon / (1 + D * episode); 0 is constant.
    #[arg(long, default_value_t = 0.0, value_name = "D")]
    epsilon_decay: f64,
    /// Seed of the sampler.
    #[arg(long)]
    seed: Option<u64>,
    /// Most primitive steps of one episode.
    #[arg(long)]
    max_steps: Option<u64>,
    /// Write curve.csv and values.csv here.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum AlgorithmArg {
    Td0,
    QLearning,
    Sarsa,
    SmdpQ,
    IntraOption,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum UseArg {
    Actions,
    Behaviors,
    All,
}

/// Runs `hybridc learn`; returns the exit code.
pub fn learn(args: &ModelArgs, opts: &LearnArgs) -> i32 {
    let (loaded, f) = match front(args) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let Some(model) = f.model.clone() else {
        return 1;
    };
    let algorithm = match opts.algorithm {
        Some(AlgorithmArg::Td0) => Algorithm::Td0,
        Some(AlgorithmArg::QLearning) => Algorithm::QLearning,
        Some(AlgorithmArg::Sarsa) => Algorithm::Sarsa,
        Some(AlgorithmArg::SmdpQ) => Algorithm::SmdpQ,
        Some(AlgorithmArg::IntraOption) => Algorithm::IntraOption,
        None => model.learn.algorithm,
    };
    let use_ = match opts.use_ {
        Some(UseArg::Actions) => Use::Actions,
        Some(UseArg::Behaviors) => Use::Behaviors,
        Some(UseArg::All) => Use::All,
        None => model.solve.use_,
    };
    let ir = match lower(&model, use_, &loaded) {
        Ok(ir) => ir,
        Err(code) => return code,
    };
    let kernel = match CompiledKernel::compile(ir.clone()) {
        Ok(k) => k,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    // The yardstick: the planner's values and policy for the same choice set.
    let planning = if ir.behaviors.is_empty() {
        None
    } else {
        match behavior::planning_model(&kernel, &ir, model.solve.max_steps) {
            Ok(m) => Some(m),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    };
    let planner: &dyn Model = match &planning {
        Some(m) => m,
        None => &kernel,
    };
    let reference = match runtime::solve(
        planner,
        &SolveOptions {
            tolerance: 1e-10,
            ..SolveOptions::default()
        },
    ) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: planning the reference values failed: {e}");
            return 1;
        }
    };
    let existing = existing_states(&ir);
    let starts = start_states(&ir, &existing);
    let options = LearnOptions {
        algorithm,
        episodes: opts.episodes.unwrap_or(model.learn.episodes),
        alpha: opts.alpha.unwrap_or(model.learn.alpha),
        alpha_decay: opts.alpha_decay,
        epsilon: opts.epsilon.unwrap_or(model.learn.epsilon),
        epsilon_decay: opts.epsilon_decay,
        seed: opts.seed.unwrap_or(model.learn.seed),
        max_steps: opts.max_steps.unwrap_or(model.learn.max_steps),
        behavior_max_steps: model.solve.max_steps,
        record_errors: true,
    };
    if options.alpha > 1.0 {
        eprintln!(
            "warning: alpha {} is above 1: each update overshoots its target, and above 2 the values diverge",
            options.alpha
        );
    }
    let sim: &dyn Stepper = &kernel;
    let t = Instant::now();
    let learned = match learn::learn(
        sim,
        &ir,
        &starts,
        &reference.values,
        &reference.policy,
        &options,
    ) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let seconds = t.elapsed().as_secs_f64();
    let last = learned.curve.last().copied();
    println!("model      {} ({})", model.name, loaded.name);
    println!("algorithm  {} over {}", algorithm.name(), use_.name());
    println!(
        "episodes   {} ({} primitive steps, {:.3} s, {:.2e} steps/s)",
        options.episodes,
        learned.steps,
        seconds,
        learned.steps as f64 / seconds.max(1e-9)
    );
    if let Some(r) = last {
        println!(
            "error      rms {:.3e}, max {:.3e} (relative to the planner's values)",
            r.rms_error, r.max_error
        );
        if let Some(first) = learned.curve.iter().find(|r| r.rms_error <= 0.01) {
            println!("1% rms     first reached after episode {}", first.episode);
        } else {
            println!("1% rms     not reached");
        }
    }
    for s in starts.iter().take(10) {
        println!(
            "  {} learned {} planned {}",
            ir.layout.state_name(*s as u64),
            fmt_value(learned.values[*s]),
            fmt_value(reference.values[*s])
        );
    }
    if let Some(dir) = &opts.out {
        let written = std::fs::create_dir_all(dir)
            .and_then(|()| write_curve(&dir.join("curve.csv"), &learned.curve))
            .and_then(|()| {
                write_values(
                    &dir.join("values.csv"),
                    &model,
                    &ir,
                    planner,
                    &learned.values,
                    &learned.policy,
                    &existing,
                    None,
                )
            });
        if let Err(e) = written {
            eprintln!("error: cannot write {}: {e}", dir.display());
            return 2;
        }
    }
    0
}

fn write_curve(path: &std::path::Path, curve: &[learn::EpisodeRecord]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "episode,rms_error,max_error,return,steps")?;
    for r in curve {
        writeln!(
            w,
            "{},{},{},{},{}",
            r.episode, r.rms_error, r.max_error, r.ret, r.steps
        )?;
    }
    w.flush()
}
