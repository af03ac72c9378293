//! `hybridc learn --compare actions,behaviors --seeds N`: the seed's Figure 3. Learning runs
//! over each choice set for seeds `0..N`, each episode's learned values measured against the
//! **optimal** values (the primitive actions' planned solution, what `run --use actions`
//! gives) and against the set's **own** planned solution.
//!
//! Input: the model (it must declare behaviors), the sets, the seeds, the learner's options
//! (the `learn` block and the command line's, one for every set and seed). Output: under
//! `--out DIR` (default `compare`) `compare.csv` (one row per set, seed and episode),
//! `figure3.png` and `figure3.svg` (the mean over the seeds as a line, the min-max band);
//! the summary on stdout.
//! Invariants: the metric is the learning curve's (`learn`'s `rms_error`: the root mean
//! square over the existing non-target states with a finite planned value of `|learned -
//! planned| / max(|planned|, 1)`), with the optimal values or the set's own as `planned`;
//! every set's planner and learner are over one state space (refused otherwise); seed `k` of
//! a set is the run `learn --use SET --seed k` makes.

use super::{LearnArgs, learn_options, reference_values};
use crate::cli::{self, ModelArgs};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::plot::{draw, figures};
use crate::results::{self, fmt_value};
use hybridc_compiler::learn::{self, EpisodeRecord};
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model::{self, Algorithm, Use};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::Solution;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Most seeds of `--seeds` (the curves kept: at most 10001 records per set and seed).
pub const MAX_SEEDS: u64 = 100;

/// The choice sets `--compare` names: known names, at least two, none twice.
fn parse_sets(list: &str) -> Result<Vec<Use>, Failure> {
    let mut sets = Vec::new();
    for word in list.split(',').map(str::trim) {
        let set = match word {
            "actions" => Use::Actions,
            "behaviors" => Use::Behaviors,
            "all" => Use::All,
            _ => {
                return Err(Failure::Usage(format!(
                    "--compare: unknown choice set `{word}`; the sets are actions, behaviors and all (e.g. --compare actions,behaviors)"
                )));
            }
        };
        if sets.contains(&set) {
            return Err(Failure::Usage(format!(
                "--compare: `{word}` is named twice"
            )));
        }
        sets.push(set);
    }
    if sets.len() < 2 {
        return Err(Failure::Usage(
            "--compare needs at least two choice sets to compare, e.g. --compare actions,behaviors"
                .into(),
        ));
    }
    Ok(sets)
}

/// One set's runs: its records per seed.
struct SetRuns {
    set: Use,
    algorithm: Algorithm,
    runs: Vec<Vec<EpisodeRecord>>,
}

/// The algorithm of a set: the one asked for, except that an algorithm over behaviors
/// (`smdp_q`, `intra_option`) runs on the actions as `q_learning`, which each is when every
/// choice is one primitive step (an SMDP step of length 1 is a Q-learning step, and the
/// intra-option update of a one-step option is the Q-learning update).
fn algorithm_for(set: Use, asked: Algorithm) -> Algorithm {
    match (set, asked) {
        (Use::Actions, Algorithm::SmdpQ | Algorithm::IntraOption) => Algorithm::QLearning,
        _ => asked,
    }
}

/// Runs `learn --compare`.
pub fn compare(args: &ModelArgs, opts: &LearnArgs, list: &str) -> Result<(), Failure> {
    let sets = parse_sets(list)?;
    let seeds = opts.seeds.unwrap_or(10);
    let (mut session, checked) = cli::open(args)?;
    let model = &checked.model;
    if model.behaviors.is_empty() {
        return Err(Failure::Usage(format!(
            "--compare compares learning over choice sets, but `{}` declares no behavior: its only choice set is its actions",
            model.name
        )));
    }
    let optimal = planned(&mut session, model, Use::Actions)?.0.values;
    let mut options = learn_options(opts, model);
    let base = options.algorithm;
    let mut all = Vec::new();
    for &set in &sets {
        let (own, ir, kernel) = planned(&mut session, model, set)?;
        // TD(0) evaluates the set's planned policy; the others ignore it.
        let (own, policy) = (own.values, own.policy);
        if own.len() != optimal.len() {
            return Err(Failure::Model(format!(
                "the {} planner's states are not the actions' states: the errors cannot be compared",
                set.name()
            )));
        }
        let existing = results::existing_states(&ir);
        let starts = results::start_states(&ir, &existing);
        let mut runs = Vec::new();
        options.algorithm = algorithm_for(set, base);
        for seed in 0..seeds {
            options.seed = seed;
            let learned = learn::learn_against(
                &kernel,
                &ir,
                &starts,
                &own,
                Some(&optimal),
                &policy,
                &options,
            )
            .map_err(|e| Failure::Model(format!("learning over {}: {e}", set.name())))?;
            runs.push(learned.curve);
        }
        all.push(SetRuns {
            set,
            algorithm: options.algorithm,
            runs,
        });
    }
    let dir = opts.out.clone().unwrap_or_else(|| PathBuf::from("compare"));
    write_outputs(&dir, model, &all)?;
    let mut out = summary(model, session.name(), &options, &all);
    outln!(out, "wrote      {}", dir.join("compare.csv").display());
    for ext in ["png", "svg"] {
        outln!(
            out,
            "wrote      {}",
            dir.join(format!("figure3.{ext}")).display()
        );
    }
    out.print()
}

/// A set's planned solution (tightly solved, as `learn`'s yardstick), its IR and its kernel.
fn planned(
    session: &mut cli::Session,
    model: &model::Model,
    set: Use,
) -> Result<(Solution, KernelIr, CompiledKernel), Failure> {
    let off = crate::progress::Reporter::off();
    let built = results::Built::new(session, model, set, &off, &|_| Ok(()))?;
    let solution = reference_values(built.planner(), &off)?;
    Ok((solution, built.ir, built.kernel))
}

/// Writes `compare.csv` and the figure into `dir`.
fn write_outputs(dir: &Path, model: &model::Model, all: &[SetRuns]) -> Result<(), Failure> {
    let io = |e: std::io::Error| Failure::Io(format!("cannot write {}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    write_csv(&dir.join("compare.csv"), all).map_err(io)?;
    let curves: Vec<figures::SpreadCurve> = all
        .iter()
        .map(|s| {
            let name = format!("{} ({})", s.set.name(), s.algorithm.name());
            (name, spread(&s.runs))
        })
        .collect();
    let title = format!(
        "{}: mean of {} seeds (band: min to max; floor {})",
        model.name,
        all[0].runs.len(),
        fmt_value(figures::COMPARE_FLOOR)
    );
    let figure = figures::compare_curves(&title, &curves);
    let png = dir.join("figure3.png");
    draw::png(&figure, &png)
        .map_err(|e| Failure::Io(format!("cannot draw {}: {e}", png.display())))?;
    let svg = draw::svg(&figure).map_err(|e| Failure::Io(format!("cannot draw the SVG: {e}")))?;
    std::fs::write(dir.join("figure3.svg"), svg).map_err(io)
}

fn write_csv(path: &Path, all: &[SetRuns]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "set,seed,episode,error_vs_optimal,error_vs_own,max_error_vs_optimal,max_error_vs_own,return,steps"
    )?;
    for s in all {
        for (seed, run) in s.runs.iter().enumerate() {
            for r in run {
                writeln!(
                    w,
                    "{},{seed},{},{},{},{},{},{},{}",
                    s.set.name(),
                    r.episode,
                    fmt_value(r.rms_vs_optimal),
                    fmt_value(r.rms_error),
                    fmt_value(r.max_vs_optimal),
                    fmt_value(r.max_error),
                    fmt_value(r.ret),
                    r.steps
                )?;
            }
        }
    }
    w.flush()
}

/// Per recorded episode: (episode, mean, min, max) of the error vs the optimum over the runs
/// (every run records the same episodes).
fn spread(runs: &[Vec<EpisodeRecord>]) -> Vec<(f64, f64, f64, f64)> {
    (0..runs[0].len())
        .map(|i| {
            let errors: Vec<f64> = runs.iter().map(|r| r[i].rms_vs_optimal).collect();
            let (mean, _) = mean_sd(&errors);
            let lo = errors.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (runs[0][i].episode as f64, mean, lo, hi)
        })
        .collect()
}

/// Mean and (population) standard deviation.
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The first recorded episode of a run whose error (by `pick`) is at most 1%.
fn first_within(run: &[EpisodeRecord], pick: fn(&EpisodeRecord) -> f64) -> Option<u64> {
    run.iter().find(|r| pick(r) <= 0.01).map(|r| r.episode)
}

/// "mean (min-max) over the seeds that reached it, k of N".
fn episodes_line(runs: &[Vec<EpisodeRecord>], pick: fn(&EpisodeRecord) -> f64) -> String {
    let reached: Vec<f64> = runs
        .iter()
        .filter_map(|r| first_within(r, pick))
        .map(|e| e as f64)
        .collect();
    if reached.is_empty() {
        return format!("not reached (0 of {} seeds)", runs.len());
    }
    let (mean, _) = mean_sd(&reached);
    let lo = reached.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = reached.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!(
        "mean {mean:.1} (min {lo}, max {hi}; {} of {} seeds)",
        reached.len(),
        runs.len()
    )
}

/// The summary: per set, the episodes to 1% of its own and of the optimal values, and the
/// final errors (the last episode's) vs the optimum and its own, mean and spread over seeds.
fn summary(
    model: &model::Model,
    file: &str,
    options: &learn::LearnOptions,
    all: &[SetRuns],
) -> Out {
    let mut out = Out::new();
    outln!(out, "model      {} ({})", model.name, file);
    outln!(
        out,
        "compare    {} seeds (0..{}), {} episodes each, errors after {}",
        all[0].runs.len(),
        all[0].runs.len(),
        options.episodes,
        match options.episodes.div_ceil(learn::MAX_CURVE_POINTS) {
            0 | 1 => "every episode".to_string(),
            k => format!("every {k} episodes and the last"),
        }
    );
    outln!(out, "optimal    the values planned over actions");
    for s in all {
        outln!(out, "{} ({}):", s.set.name(), s.algorithm.name());
        outln!(
            out,
            "  1% of own      {}",
            episodes_line(&s.runs, |r| r.rms_error)
        );
        outln!(
            out,
            "  1% of optimal  {}",
            episodes_line(&s.runs, |r| r.rms_vs_optimal)
        );
        for (what, pick) in [
            (
                "final vs optimal",
                (|r: &EpisodeRecord| r.rms_vs_optimal) as fn(&EpisodeRecord) -> f64,
            ),
            ("final vs own    ", |r: &EpisodeRecord| r.rms_error),
        ] {
            let last: Vec<f64> = s.runs.iter().filter_map(|r| r.last().map(pick)).collect();
            let (mean, sd) = mean_sd(&last);
            let lo = last.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = last.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            outln!(
                out,
                "  {what} rms mean {mean:.3e}, sd {sd:.3e}, min {lo:.3e}, max {hi:.3e}"
            );
        }
    }
    out
}
