//! `hybridc shoot`: the switching times and control arcs over a given mode sequence that
//! reach the target at least cost, optimized on the continuous dynamics from the grid
//! policy's trajectory (`hybridc_compiler::shoot`).
//!
//! Input: the model arguments, `--modes A,B,C`, `--from`, `--intervals`, `--out`. Output: the
//! cost, the switching times and the control arcs on stdout; `trajectory.csv` under `--out`
//! (the columns of `simulate`'s). Errors: an unknown mode, a sequence the mode graph does not
//! join, a model or mode without flows, a set-valued control, a start outside the state box
//! and an answer the optimizer could not make feasible are exit 1 with a sentence; a
//! malformed `--modes` or `--from` is a usage error (exit 2).

use crate::cli::{self, ModelArgs, UseArg, bounds};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::results::{self, fmt_value};
use hybridc_compiler::model::{Discount, Model};
use hybridc_compiler::shoot::guess::{Guess, Source};
use hybridc_compiler::shoot::{self, Plan, Settings, Solution, Via};
use hybridc_compiler::simulate::simulate as roll;
use hybridc_runtime::{self as runtime, SolveOptions};
use std::path::PathBuf;

/// Options of `hybridc shoot`.
#[derive(clap::Args, Clone)]
pub struct ShootArgs {
    /// The mode sequence, `--modes low,high`: the first is the start's mode, each next one is
    /// reached by a switch (where the optimizer puts it) or a jump (where its guard is hit).
    #[arg(long)]
    modes: String,
    /// The start point: `x=1.5,v=0` (every state variable; `mode=NAME`, when given, must be
    /// the first of --modes).
    #[arg(long)]
    from: String,
    /// Control sub-intervals per mode segment (each control constant on each), 1 to 64.
    #[arg(long, default_value_t = 8, value_parser = bounds::intervals)]
    intervals: usize,
    /// Write trajectory.csv here.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    progress: crate::progress::ProgressArgs,
}

/// Runs `hybridc shoot`.
pub fn shoot(args: &ModelArgs, opts: &ShootArgs) -> Result<(), Failure> {
    let (mut session, checked) = cli::open(args)?;
    if let Some(dir) = &opts.out {
        crate::output::writable_dir(dir)?;
    }
    let model = &checked.model;
    let names: Vec<&str> = opts.modes.split(',').map(str::trim).collect();
    if names.iter().any(|n| n.is_empty()) {
        return Err(Failure::Usage(format!(
            "--modes expects mode names separated by commas, got `{}`",
            opts.modes
        )));
    }
    let (mode, x) = cli::start_point(model, &opts.from)?;
    let mut plan =
        Plan::new(model, &names, x.clone(), opts.intervals, 0.0).map_err(Failure::Model)?;
    let first = plan.segments[0].mode;
    if let Some(m) = mode
        && m != first
    {
        return Err(Failure::Usage(format!(
            "--from names mode `{}` but --modes starts with `{}`",
            model.modes[m].name, model.modes[first].name
        )));
    }
    cli::inside(model, first, &x)?;
    let use_ = UseArg::or_model(None, model);
    let reporter = opts.progress.reporter();
    let built = results::Built::new(&mut session, model, use_, &reporter, &|_| Ok(()))?;
    let (ir, planner) = (&built.ir, built.planner());
    let options = SolveOptions {
        tolerance: model.solve.tolerance,
        max_iterations: model.solve.max_iterations,
        progress: reporter.solve_callback(),
        ..SolveOptions::default()
    };
    let solution = runtime::solve(planner, &options);
    let solution = solution.map_err(|e| Failure::Model(e.to_string()))?;
    plan.lambda = rate(model, ir.dt);
    // A grid policy that cannot be rolled out leaves the even guess.
    let rows = roll(model, ir, &solution.values, first, x, 10_000, None, 20)
        .map(|t| t.rows)
        .unwrap_or_default();
    let guess = Guess::from_rows(&plan, &rows);
    let answer = reporter.stage("shooting", || {
        shoot::shoot(&plan, &guess, &Settings::default()).map_err(Failure::Model)
    });
    reporter.close();
    let answer = answer?;
    let mut out = Out::new();
    summary(&mut out, &plan, &guess, &answer, session.name())?;
    let printed = out.print();
    if let Some(dir) = &opts.out {
        results::write_trajectory(dir, model, &answer.rows)
            .map_err(|e| Failure::Io(format!("cannot write {}: {e}", dir.display())))?;
    }
    printed
}

/// The continuous discount rate of the model's flows (a per-step factor read over the
/// discretization's time step, as `simulate` reads it).
fn rate(model: &Model, dt: Option<f64>) -> f64 {
    match model.discount {
        Discount::Rate(l) => l,
        Discount::Factor(f) => dt.map_or(0.0, |dt| -f.ln() / dt),
        Discount::None => 0.0,
    }
}

/// Writes the answer: the cost, the guess, the switching times and each segment's arcs.
fn summary(
    out: &mut Out,
    plan: &Plan<'_>,
    guess: &Guess,
    answer: &Solution,
    file: &str,
) -> Result<(), Failure> {
    let model = plan.model;
    let mode_names = |ms: &[usize]| -> String {
        let names: Vec<&str> = ms.iter().map(|&m| model.modes[m].name.as_str()).collect();
        names.join(" -> ")
    };
    let modes: Vec<usize> = plan.segments.iter().map(|s| s.mode).collect();
    outln!(out, "model        {} ({file})", model.name);
    outln!(out, "modes        {}", mode_names(&modes));
    let source = match &guess.source {
        Source::Grid => "the grid policy's trajectory".to_string(),
        Source::Even(Some(ms)) => format!(
            "even durations (the grid policy's trajectory follows {})",
            mode_names(ms)
        ),
        Source::Even(None) => "even durations (the grid policy does not reach the target)".into(),
    };
    outln!(
        out,
        "guess        {source}: cost {}",
        fmt_value(answer.guess_cost)
    );
    outln!(
        out,
        "cost         {} (along the replayed trajectory)",
        fmt_value(answer.cost)
    );
    outln!(
        out,
        "residual     {} (the largest constraint violation)",
        fmt_value(answer.violation)
    );
    outln!(
        out,
        "optimizer    {} multiplier updates, {} trajectory evaluations",
        answer.iterations,
        answer.evaluations
    );
    let times: Vec<String> = answer.segments[..answer.segments.len() - 1]
        .iter()
        .map(|s| fmt_value(s.end))
        .collect();
    outln!(
        out,
        "switch times {}",
        if times.is_empty() {
            "none".into()
        } else {
            times.join(", ")
        }
    );
    for (k, s) in answer.segments.iter().enumerate() {
        let mode = &model.modes[s.segment.mode];
        let then = match s.segment.via {
            Via::Jump(j) => format!("jump `{}`", mode.jumps[j].name),
            Via::Switch(j) => format!("switch `{}`", mode.switches[j].name),
            Via::Target => "the target".into(),
        };
        outln!(
            out,
            "segment {}    {} on [{}, {}], then {then}",
            k + 1,
            mode.name,
            fmt_value(s.start),
            fmt_value(s.end)
        );
        for line in arcs(plan, s) {
            outln!(out, "  {line}");
        }
    }
    if let Some(last) = answer.rows.last() {
        let point: Vec<String> = model
            .states
            .iter()
            .zip(&last.x)
            .map(|(s, v)| format!("{}={}", s.name, fmt_value(*v)))
            .collect();
        outln!(
            out,
            "end          {} at t = {}",
            point.join(", "),
            fmt_value(last.t)
        );
    }
    Ok(())
}

/// A segment's control arcs: runs of sub-intervals with the same controls (within a
/// millionth of each range), as `u=1 on [0, 1.2]`; sub-intervals the optimizer shrank to
/// (nearly) nothing are left out.
fn arcs(plan: &Plan<'_>, s: &shoot::SegmentResult) -> Vec<String> {
    let model = plan.model;
    if model.controls.is_empty() {
        return Vec::new();
    }
    let tiny = 1e-9 * (s.end - s.start).max(1.0);
    let same = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .zip(&plan.bounds)
            .all(|((x, y), (lo, hi))| (x - y).abs() <= 1e-6 * (hi - lo).max(1e-12))
    };
    // Runs of (controls, start, end) over the sub-intervals that last.
    let mut runs: Vec<(&[f64], f64, f64)> = Vec::new();
    let mut t = s.start;
    for (u, len) in s.controls.iter().zip(&s.lengths) {
        let end = t + len;
        if *len > tiny {
            match runs.last_mut() {
                Some(run) if same(run.0, u) => run.2 = end,
                _ => runs.push((u, t, end)),
            }
        }
        t = end;
    }
    runs.iter()
        .map(|(u, a, b)| {
            let values: Vec<String> = model
                .controls
                .iter()
                .zip(u.iter())
                .map(|(c, v)| format!("{}={}", c.name, fmt_value(*v)))
                .collect();
            format!(
                "{} on [{}, {}]",
                values.join(", "),
                fmt_value(*a),
                fmt_value(*b)
            )
        })
        .collect()
}
