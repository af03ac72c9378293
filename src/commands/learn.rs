//! `hybridc learn`: reinforcement learning on the compiled model, with its learning curve
//! measured against the planner's values for the same choice set; `--compare` (in
//! [`compare`]) runs several choice sets over several seeds against the optimal values.

use crate::cli::{self, ModelArgs, UseArg, bounds};
use crate::failure::Failure;
use crate::output::{self, Out, outln};
use crate::plot;
use crate::progress::{ProgressArgs, Reporter};
use crate::results::{self, ValueTable, fmt_value};
use clap::ValueEnum;
use hybridc_compiler::learn::{self, LearnOptions, Learned};
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model::{self, Algorithm, Use};
use hybridc_runtime::{self as runtime, Model, Solution, SolveOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod compare;

/// Options of `hybridc learn` (each overrides the model's `learn` block).
#[derive(clap::Args, Clone)]
pub struct LearnArgs {
    /// The algorithm.
    #[arg(long, value_enum)]
    algorithm: Option<AlgorithmArg>,
    /// What the learner may choose from.
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Episodes, 1 to 10000000.
    #[arg(long, value_parser = bounds::episodes, allow_negative_numbers = true)]
    episodes: Option<u64>,
    /// Learning rate (the step size of each update), a finite number above 0.
    #[arg(long, value_parser = bounds::alpha, allow_negative_numbers = true)]
    alpha: Option<f64>,
    /// Decaying step size: alpha / (1 + D * visits of the state-choice pair); 0 is constant;
    /// D in [0, 1e12].
    #[arg(long, default_value_t = 0.0, value_name = "D", value_parser = bounds::decay, allow_negative_numbers = true)]
    alpha_decay: f64,
    /// Exploration rate of the epsilon-greedy choice, in [0, 1].
    #[arg(long, value_parser = bounds::epsilon, allow_negative_numbers = true)]
    epsilon: Option<f64>,
    /// Decaying exploration: epsilon / (1 + D * episode); 0 is constant; D in [0, 1e12].
    #[arg(long, default_value_t = 0.0, value_name = "D", value_parser = bounds::decay, allow_negative_numbers = true)]
    epsilon_decay: f64,
    /// Seed of the sampler.
    #[arg(long)]
    seed: Option<u64>,
    /// Most primitive steps of one episode, at least 1.
    #[arg(long, value_parser = bounds::max_steps, allow_negative_numbers = true)]
    max_steps: Option<u64>,
    /// Write curve.csv and values.csv here (with --compare: compare.csv and figure3.png and
    /// .svg; default `compare`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Compare learning over these choice sets (e.g. `actions,behaviors`), each measured
    /// against the optimal values (the actions' plan) and its own plan: the seed's Figure 3.
    #[arg(long, value_name = "SETS", conflicts_with_all = ["use_", "seed", "report"])]
    compare: Option<String>,
    /// With --compare: learn with the seeds 0 to N-1 (1 to 100; default 10).
    #[arg(long, value_name = "N", requires = "compare", value_parser = seeds)]
    seeds: Option<u64>,
    /// Write a self-contained report.html here: the summary, the warnings, the learned value
    /// and greedy policy (the figures of `hybridc plot`, inline SVG), the learning curve and,
    /// for a two-variable discrete model, the tables.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    #[command(flatten)]
    progress: ProgressArgs,
}

/// The algorithms (`--help` lists each with its line).
#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum AlgorithmArg {
    /// TD(0) evaluation of the planner's own policy (no exploration, no improvement).
    Td0,
    /// TD(0) control: state values with epsilon exploration, choices greedy through the
    /// model's one-step lookahead (over behaviors, their macro models); learns the optimal
    /// values.
    Td0Control,
    /// Q-learning, off-policy (over behaviors: SMDP Q-learning).
    QLearning,
    /// SARSA, on-policy: the values of the epsilon-greedy policy.
    Sarsa,
    /// SMDP Q-learning over behaviors, one update per behavior run.
    SmdpQ,
    /// Intra-option Q-learning over behaviors, every primitive step updating every behavior
    /// that would have taken it.
    IntraOption,
}

/// `--seeds`: 1 to [`compare::MAX_SEEDS`].
fn seeds(s: &str) -> Result<u64, String> {
    match s.parse::<u64>() {
        Ok(n) if (1..=compare::MAX_SEEDS).contains(&n) => Ok(n),
        _ => Err(format!(
            "must be a whole number from 1 to {} (the seeds are 0 to N-1)",
            compare::MAX_SEEDS
        )),
    }
}

/// Runs `hybridc learn`: the summary on stdout, `curve.csv` and `values.csv` under `--out`
/// (with `--compare`, the comparison of [`compare`]).
pub fn learn(args: &ModelArgs, opts: &LearnArgs) -> Result<(), Failure> {
    if let Some(list) = &opts.compare {
        return compare::compare(args, opts, list);
    }
    let (mut session, checked) = cli::open(args)?;
    for dir in [&opts.out, &opts.report].into_iter().flatten() {
        crate::output::writable_dir(dir)?;
    }
    let model = &checked.model;
    let use_ = UseArg::or_model(opts.use_, model);
    let reporter = opts.progress.reporter();
    // The yardstick: the planner's values and policy for the same choice set.
    let built = results::Built::new(&mut session, model, use_, &reporter, &|_| Ok(()))?;
    let (ir, kernel, planner) = (&built.ir, &built.kernel, built.planner());
    let existing = results::existing_states(ir);
    let starts = results::start_states(ir, &existing);
    if starts.is_empty() {
        // Episodes begin at start states: with none there is nothing to learn from, and the
        // planning pass of the yardstick would be wasted.
        return Err(Failure::Model(
            "the `start` condition selects no state: there is no start state to begin episodes from".into(),
        ));
    }
    let mut reference = reference_values(planner, &reporter)?;
    // A planning model over behaviors may have running states after the kernel's: the
    // learner compares the kernel's states only.
    reference.values.truncate(kernel.num_states());
    reference.policy.truncate(kernel.num_states());
    let mut options = learn_options(opts, model);
    let episodes = reporter.clone();
    options.progress = Some(learn::EpisodeProgress(std::sync::Arc::new(move |d, t| {
        episodes.episode(d, t)
    })));
    let mut warnings = Vec::new();
    if options.alpha > 1.0 {
        warnings.push(format!(
            "alpha {} is above 1: each update overshoots its target, and above 2 the values diverge",
            fmt_value(options.alpha)
        ));
        output::warn(&warnings[0]);
    }
    let t = Instant::now();
    let learned = learn::learn(
        kernel,
        ir,
        &starts,
        &reference.values,
        &reference.policy,
        &options,
    )
    .map_err(|e| Failure::Model(e.to_string()));
    reporter.close();
    let learned = learned?;
    let seconds = t.elapsed().as_secs_f64();
    let report = Report {
        model,
        ir,
        use_,
        options: &options,
        learned: &learned,
        reference: &reference,
    };
    let summary = report.summary(session.name(), &starts, seconds);
    if let Some(dir) = &opts.report {
        let html = plot::report::Report {
            command: command_line(),
            summary: summary.as_str().to_string(),
            warnings,
            diagnostics: session.diagnostics_text(),
            view: plot::solved::View {
                name: &model.name,
                ir,
                use_,
                planner,
                values: &learned.values,
                policy: &learned.policy,
                existing: &existing,
                learned: true,
            },
            extras: plot::Extras {
                trajectory: None,
                curves: vec![(
                    format!("{} over {}", options.algorithm.name(), use_.name()),
                    learned
                        .curve
                        .iter()
                        .map(|r| (r.episode as f64, r.rms_error))
                        .collect(),
                )],
            },
        };
        plot::report::write(dir, &html)?;
    }
    // The files are written even when the reader of stdout has gone.
    let printed = summary.print();
    if let Some(dir) = &opts.out {
        report
            .write(dir, planner, &existing)
            .map_err(|e| Failure::Io(format!("cannot write {}: {e}", dir.display())))?;
    }
    printed
}

/// The command line as typed (for a report's heading).
fn command_line() -> String {
    let mut words = vec!["hybridc".to_string()];
    words.extend(std::env::args().skip(1));
    words.join(" ")
}

/// The planner's values for the learner's choice set, solved tightly.
fn reference_values(planner: &dyn Model, reporter: &Reporter) -> Result<Solution, Failure> {
    let options = SolveOptions {
        tolerance: 1e-10,
        progress: reporter.solve_callback(),
        ..SolveOptions::default()
    };
    let solved = runtime::solve(planner, &options);
    reporter.finish();
    solved.map_err(|e| Failure::Model(format!("planning the reference values failed: {e}")))
}

/// The learner's options: the command line's, else the model's `learn` block.
fn learn_options(opts: &LearnArgs, model: &model::Model) -> LearnOptions {
    let algorithm = match opts.algorithm {
        Some(AlgorithmArg::Td0) => Algorithm::Td0,
        Some(AlgorithmArg::Td0Control) => Algorithm::Td0Control,
        Some(AlgorithmArg::QLearning) => Algorithm::QLearning,
        Some(AlgorithmArg::Sarsa) => Algorithm::Sarsa,
        Some(AlgorithmArg::SmdpQ) => Algorithm::SmdpQ,
        Some(AlgorithmArg::IntraOption) => Algorithm::IntraOption,
        None => model.learn.algorithm,
    };
    LearnOptions {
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
        progress: None,
    }
}

/// What was learned, beside the planner's values.
struct Report<'a> {
    model: &'a model::Model,
    ir: &'a KernelIr,
    use_: Use,
    options: &'a LearnOptions,
    learned: &'a Learned,
    reference: &'a Solution,
}

impl Report<'_> {
    /// The summary printed on stdout.
    fn summary(&self, file: &str, starts: &[usize], seconds: f64) -> Out {
        let (learned, options) = (self.learned, self.options);
        let mut out = Out::new();
        outln!(out, "model      {} ({})", self.model.name, file);
        outln!(
            out,
            "algorithm  {} over {}",
            options.algorithm.name(),
            self.use_.name()
        );
        outln!(
            out,
            "episodes   {} ({} primitive steps, {:.3} s, {:.2e} steps/s)",
            options.episodes,
            learned.steps,
            seconds,
            learned.steps as f64 / seconds.max(1e-9)
        );
        if let Some(r) = learned.curve.last() {
            outln!(
                out,
                "error      rms {:.3e}, max {:.3e} (relative to the planner's values)",
                r.rms_error,
                r.max_error
            );
            match learned.first_within_1pct {
                Some(first) => outln!(
                    out,
                    "1% rms     first reached after episode {}",
                    first.episode
                ),
                None => outln!(out, "1% rms     not reached"),
            }
        }
        for s in starts.iter().take(10) {
            outln!(
                out,
                "  {} learned {} planned {}",
                self.ir.layout.state_name(*s as u64),
                fmt_value(learned.values[*s]),
                fmt_value(self.reference.values[*s])
            );
        }
        out
    }

    /// Writes `curve.csv` and `values.csv` (learned values, greedy choices) into `dir`.
    fn write(&self, dir: &Path, planner: &dyn Model, existing: &[usize]) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        write_curve(&dir.join("curve.csv"), &self.learned.curve)?;
        let table = ValueTable {
            model: self.model,
            ir: self.ir,
            names_from: planner,
            values: &self.learned.values,
            policy: &self.learned.policy,
            existing,
            bounds: None,
        };
        table.write(&dir.join("values.csv"))
    }
}

fn write_curve(path: &Path, curve: &[learn::EpisodeRecord]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "episode,rms_error,max_error,return,steps")?;
    for r in curve {
        writeln!(
            w,
            "{},{},{},{},{}",
            r.episode,
            fmt_value(r.rms_error),
            fmt_value(r.max_error),
            fmt_value(r.ret),
            r.steps
        )?;
    }
    w.flush()
}
