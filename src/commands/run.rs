//! `hybridc run`: lower, compile, solve, report.

use crate::cli::{self, ModelArgs, Session, UseArg, bounds};
use crate::failure::Failure;
use crate::output::{self, Out, outln};
use crate::plot;
use crate::progress::{ProgressArgs, Reporter};
use crate::results::{self, ValueTable, fmt_value, json_number, json_seconds};
use clap::ValueEnum;
use hybridc_compiler::behavior::Stepper;
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model::{self, Method as ModelMethod};
use hybridc_runtime::{self as runtime, Model, Solution, SolveOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Solver options of `hybridc run` (each overrides the model's `solve` block).
#[derive(clap::Args, Clone)]
pub struct SolveArgs {
    /// Solver method.
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Value-iteration sweep: gauss_seidel (default) or jacobi.
    #[arg(long, value_enum, default_value = "gauss_seidel")]
    sweep: SweepArg,
    /// Stop when the largest relative change of a sweep is at most this, in (0, 1].
    #[arg(long, value_parser = bounds::tolerance, allow_negative_numbers = true)]
    tolerance: Option<f64>,
    /// Most sweeps (or policy improvements), at least 1.
    #[arg(long, value_parser = bounds::max_iterations, allow_negative_numbers = true)]
    max_iterations: Option<u64>,
    /// Override the `solve` block's flow time step `dt` (the same as `--solve-dt`).
    #[arg(
        long,
        value_name = "H",
        allow_negative_numbers = true,
        conflicts_with = "solve_dt"
    )]
    dt: Option<String>,
    /// Override the `solve` block's `max_steps`, the most steps of one behavior (the same as
    /// `--solve-max-steps`).
    #[arg(
        long,
        value_name = "N",
        allow_negative_numbers = true,
        conflicts_with = "solve_max_steps"
    )]
    max_steps: Option<String>,
    /// Worker threads (0: all cores; at most 1024). Results are identical for any count.
    #[arg(long, default_value_t = 0, value_parser = bounds::threads, allow_negative_numbers = true)]
    threads: usize,
    /// What the planner may choose from.
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Write values.csv and summary.json here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write a self-contained report.html here: the summary, the warnings, the figures of
    /// `hybridc plot` (inline SVG) and, for a two-variable discrete model, the tables.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    /// Evaluate with the reference interpreter instead of the compiled kernel (slow; for
    /// explaining and cross-checking).
    #[arg(long)]
    interpret: bool,
    #[command(flatten)]
    progress: ProgressArgs,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
// The names are the values `--method` takes (value_iteration, ...).
#[allow(clippy::enum_variant_names)]
enum MethodArg {
    ValueIteration,
    PolicyIteration,
    IntervalIteration,
    LinearProgram,
    FastMarching,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum SweepArg {
    GaussSeidel,
    Jacobi,
}

/// Most start states `summary.json` lists by name (`start_states` counts them all).
const SUMMARY_STARTS: usize = 1000;

struct Timings {
    parse: f64,
    check: f64,
    compile: f64,
    solve: f64,
}

/// Runs `hybridc run`: the summary on stdout, `values.csv` and `summary.json` under `--out`.
pub fn run(args: &ModelArgs, opts: &SolveArgs) -> Result<(), Failure> {
    let args = args.with_solve(opts.dt.as_deref(), opts.max_steps.as_deref());
    let (mut session, checked) = cli::open(&args)?;
    let model = &checked.model;
    let use_ = UseArg::or_model(opts.use_, model);
    let options = solve_options(opts, model)?;
    for dir in [&opts.out, &opts.report].into_iter().flatten() {
        crate::output::writable_dir(dir)?;
    }
    let t1 = Instant::now();
    let reporter = opts.progress.reporter();
    let ir = reporter.stage("lowering", || session.lower(model, use_))?;
    let kernel = reporter.stage("compilation", || stepper(&mut session, &ir, opts.interpret))?;
    let planning =
        reporter.stage_when(!ir.behaviors.is_empty(), "behavior macro models", || {
            results::planning_model(kernel.as_ref(), &ir, model.solve.max_steps)
        })?;
    let planner: &dyn Model = match &planning {
        Some(m) => m,
        None => kernel.as_ref(),
    };
    let compile = t1.elapsed().as_secs_f64();
    let asked = options.method;
    let (solution, solve_s, unconverged) = solve(&mut session, planner, options, &reporter)?;
    reporter.close();
    if asked != solution.method {
        // Fast marching hands a model with free loops that its march cannot settle to policy
        // iteration (docs/language.md, "Solution methods"): say so, beside the method line.
        crate::output::warn(format!(
            "{asked} handed the solve to {}: where a step costs nothing (a free loop) its \
             repaired policy still looped, and {} answers such models",
            solution.method, solution.method
        ));
    }
    let seconds = session.seconds();
    let timings = Timings {
        parse: seconds.parse,
        check: seconds.check,
        compile,
        solve: solve_s,
    };
    let solved = Solved::new(model, &ir, planner, &solution, timings, use_)?;
    let summary = solved.summary(session.name(), opts.interpret);
    if let Some(dir) = &opts.report {
        let mut warnings = solved.warnings.clone();
        warnings.extend(unconverged.clone());
        let report = plot::report::Report {
            command: command_line(),
            summary: summary.as_str().to_string(),
            warnings,
            diagnostics: session.diagnostics_text(),
            view: solved.view(),
            extras: plot::Extras::default(),
        };
        plot::report::write(dir, &report)?;
    }
    // The files are written even when the reader of stdout has gone.
    let printed = summary.print();
    if let Some(dir) = &opts.out {
        solved
            .write(dir)
            .map_err(|e| Failure::Io(format!("cannot write {}: {e}", dir.display())))?;
    }
    printed?;
    // A run stopped by the iteration limit still reports and writes its last iterate
    // (`"converged": false`), then exits 3.
    match unconverged {
        Some(message) => Err(Failure::Unconverged(message)),
        None => Ok(()),
    }
}

/// The command line as typed (for a report's heading).
fn command_line() -> String {
    let mut words = vec!["hybridc".to_string()];
    words.extend(std::env::args().skip(1));
    words.join(" ")
}

/// The solver's options: the command line's, else the model's `solve` block.
fn solve_options(opts: &SolveArgs, model: &model::Model) -> Result<SolveOptions, Failure> {
    // `--method` offers only the methods that run; the checker refuses the others (H0039)
    // in a `solve` block.
    let method = match (opts.method, model.solve.method) {
        (Some(MethodArg::ValueIteration), _) | (None, ModelMethod::ValueIteration) => {
            runtime::Method::ValueIteration
        }
        (Some(MethodArg::PolicyIteration), _) | (None, ModelMethod::PolicyIteration) => {
            runtime::Method::PolicyIteration
        }
        (Some(MethodArg::IntervalIteration), _) | (None, ModelMethod::IntervalIteration) => {
            runtime::Method::IntervalIteration
        }
        (Some(MethodArg::LinearProgram), _) | (None, ModelMethod::LinearProgram) => {
            runtime::Method::LinearProgram
        }
        (Some(MethodArg::FastMarching), _) | (None, ModelMethod::FastMarching) => {
            runtime::Method::FastMarching
        }
    };
    // `--tolerance` is in (0, 1] as parsed, the `solve` block's as checked (H0028).
    let tolerance = opts.tolerance.unwrap_or(model.solve.tolerance);
    Ok(SolveOptions {
        method,
        sweep: match opts.sweep {
            SweepArg::GaussSeidel => runtime::Sweep::GaussSeidel,
            SweepArg::Jacobi => runtime::Sweep::Jacobi,
        },
        tolerance,
        max_iterations: opts.max_iterations.unwrap_or(model.solve.max_iterations),
        threads: opts.threads,
        ..SolveOptions::default()
    })
}

/// The kernel that evaluates the IR: compiled, or the reference interpreter.
fn stepper(
    session: &mut Session,
    ir: &KernelIr,
    interpret: bool,
) -> Result<Box<dyn Stepper>, Failure> {
    if interpret {
        Ok(Box::new(hybridc_ir::interp::Interpreter::new(ir.clone())))
    } else {
        Ok(Box::new(session.compile(ir.clone())?))
    }
}

/// Solves; the solution, the seconds, and, where the iteration limit stopped it first, the
/// message (the solution is then the last iterate).
fn solve(
    session: &mut cli::Session,
    planner: &dyn Model,
    mut options: SolveOptions,
    reporter: &Reporter,
) -> Result<(Solution, f64, Option<String>), Failure> {
    options.progress = reporter.solve_callback();
    let stop = stop_on_ctrl_c();
    options.stop = Some(stop.clone());
    let start = Instant::now();
    let result = runtime::solve(planner, &options);
    reporter.finish();
    let seconds = start.elapsed().as_secs_f64();
    match result {
        Ok(s) => Ok((s, seconds, None)),
        Err(e) => match &e {
            runtime::SolveError::NotConverged {
                partial,
                iterations,
                residual,
                ..
            } => {
                let why = if stop.load(Ordering::Relaxed) {
                    format!(
                        "interrupted (Ctrl-C or a termination signal) after {iterations} iterations at residual {}: the last iterate \
                         is reported and written, not converged",
                        crate::results::fmt_value(*residual)
                    )
                } else {
                    e.to_string()
                };
                Ok(((**partial).clone(), seconds, Some(why)))
            }
            _ => Err(session.solve_failure(&e)),
        },
    }
}

/// A flag that the first Ctrl-C (or SIGTERM or SIGHUP: what `timeout` and job schedulers
/// send) sets, so that the solve stops after its current sweep and its last iterate is
/// written; a second one ends the process at once (exit 130). Where no handler can be
/// installed the flag is never set.
fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let _ = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
    });
    stop
}

/// A solved model with what its report says about it.
struct Solved<'a> {
    model: &'a model::Model,
    ir: &'a KernelIr,
    planner: &'a dyn Model,
    sol: &'a Solution,
    existing: Vec<usize>,
    starts: Vec<usize>,
    /// The mean value of the start states; `None` when `start` selects no state.
    start_mean: Option<f64>,
    /// Allowed state-choice pairs.
    choices: usize,
    timings: Timings,
    /// The choice set planned with.
    use_: model::Use,
    /// The warnings written about the solution (a report repeats them).
    warnings: Vec<String>,
}

/// Share of existing states above which `run` warns that many states have an infinite value.
const INFEASIBLE_SHARE: f64 = 0.05;

/// The states where a `start` holds but that do not exist (a `forbid` or an invariant removes
/// them), which the start states silently leave out: how many, and the first.
fn removed_starts(ir: &KernelIr, existing: &[usize]) -> Option<String> {
    use hybridc_ir::expr::ExprKind;
    if ir
        .modes
        .iter()
        .all(|m| matches!(m.start.kind, ExprKind::Bool(true)))
    {
        return None;
    }
    let mut next = existing.iter().peekable();
    let mut removed = (0..ir.layout.num_states as usize).filter(|&s| {
        if next.peek() == Some(&&s) {
            next.next();
            return false;
        }
        let (mode, vars) = ir.layout.decode(s as u64);
        hybridc_ir::interp::start_holds(ir, mode, &vars)
    });
    let first = removed.next()?;
    let count = 1 + removed.count();
    Some(format!(
        "{count} state{} where a `start` holds {} (first {}): a `forbid` or the mode's invariant \
         removes {}, so {} not among the start states",
        if count == 1 { "" } else { "s" },
        if count == 1 {
            "does not exist"
        } else {
            "do not exist"
        },
        ir.layout.state_name(first as u64),
        if count == 1 { "it" } else { "them" },
        if count == 1 { "it is" } else { "they are" },
    ))
}

/// A warning when more than [`INFEASIBLE_SHARE`] of the existing states have an infinite
/// value (no policy keeps them to the box and reaches a target, or runs on discounted): how many, the
/// first, and the box of grid values they span per mode, so that a modeller can see where
/// the feasible set ends.
fn infeasible_share(
    ir: &KernelIr,
    existing: &[usize],
    values: &[f64],
    targets: usize,
) -> Option<String> {
    let inf: Vec<usize> = existing
        .iter()
        .copied()
        .filter(|s| values[*s].is_infinite())
        .collect();
    let share = inf.len() as f64 / existing.len().max(1) as f64;
    if share <= INFEASIBLE_SHARE {
        return None;
    }
    let l = &ir.layout;
    let mut boxes: Vec<Option<Vec<(i64, i64)>>> = vec![None; l.modes.len()];
    for &s in &inf {
        let (m, vals) = l.decode(s as u64);
        let b = boxes[m].get_or_insert_with(|| vals.iter().map(|v| (*v, *v)).collect());
        for (r, v) in b.iter_mut().zip(&vals) {
            *r = (r.0.min(*v), r.1.max(*v));
        }
    }
    let regions: Vec<String> = boxes
        .iter()
        .enumerate()
        .filter_map(|(m, b)| {
            let axes: Vec<String> = l
                .axes
                .iter()
                .zip(b.as_ref()?)
                .map(|(a, (lo, hi))| format!("{} in [{}, {}]", a.name, a.show(*lo), a.show(*hi)))
                .collect();
            let mode = if l.modes.len() > 1 {
                format!("mode {}: ", l.modes[m])
            } else {
                String::new()
            };
            Some(format!("{mode}{}", axes.join(", ")))
        })
        .collect();
    // A flow model whose target holds at a grid point or two: steps of exactly two cells (the
    // automatic dt) from a grid point land only an even number of cells away.
    let hint = if ir.dt.is_some() && (1..=2).contains(&targets) {
        format!(
            "; the target holds at only {targets} grid point{}, and flow steps that move a \
             whole number of cells from a grid point may never land on it: a finer grid, more \
             control levels or a `dt` setting helps",
            if targets == 1 { "" } else { "s" }
        )
    } else {
        String::new()
    };
    Some(format!(
        "{} of {} states ({:.1}%) have no finite value (value {}): no policy keeps them to the state box and reaches a target with probability 1 (or, discounted, runs on for ever); the first {}; they span {}{hint}",
        inf.len(),
        existing.len(),
        100.0 * share,
        fmt_value(values[inf[0]]),
        l.state_name(inf[0] as u64),
        regions.join("; ")
    ))
}

impl<'a> Solved<'a> {
    /// Counts the allowed choices (none at all, outside targets, is an error) and the start
    /// states (one that cannot reach a target is warned about).
    fn new(
        model: &'a model::Model,
        ir: &'a KernelIr,
        planner: &'a dyn Model,
        sol: &'a Solution,
        timings: Timings,
        use_: model::Use,
    ) -> Result<Solved<'a>, Failure> {
        let existing = results::existing_states(ir);
        let choices = count_choices(planner, &existing);
        if choices == 0
            && let Some(&s) = existing.iter().find(|s| planner.terminal(**s).is_none())
        {
            return Err(Failure::Model(format!(
                "no choice is allowed at any state that is not a target (for example at {}): every guard is false; check the `when` conditions of the actions and switches",
                planner.state_name(s)
            )));
        }
        let starts = results::start_states(ir, &existing);
        let mut warnings = Vec::new();
        let targets = existing
            .iter()
            .filter(|&&s| planner.terminal(s).is_some())
            .count();
        if let Some(w) = infeasible_share(ir, &existing, &sol.values, targets) {
            warnings.push(w);
        }
        if let Some(w) = removed_starts(ir, &existing) {
            warnings.push(w);
        }
        if let Some(&s) = starts.iter().find(|s| sol.values[**s].is_infinite()) {
            warnings.push(format!(
                "the start state {} has no finite value ({}): no policy keeps it to the state box and reaches a target with probability 1 (or, discounted, runs on for ever)",
                planner.state_name(s),
                fmt_value(sol.values[s])
            ));
        }
        if starts.is_empty() {
            warnings.push(
                "the `start` condition selects no state: there is no expected value to report"
                    .to_string(),
            );
        }
        for w in &warnings {
            output::warn(w);
        }
        let start_mean = if starts.is_empty() {
            None
        } else {
            Some(starts.iter().map(|s| sol.values[*s]).sum::<f64>() / starts.len() as f64)
        };
        Ok(Solved {
            model,
            ir,
            planner,
            sol,
            existing,
            starts,
            start_mean,
            choices,
            timings,
            use_,
            warnings,
        })
    }

    /// What a report draws of the solution.
    fn view(&self) -> plot::solved::View<'_> {
        plot::solved::View {
            name: &self.model.name,
            ir: self.ir,
            use_: self.use_,
            planner: self.planner,
            values: &self.sol.values,
            policy: &self.sol.policy,
            existing: &self.existing,
            learned: false,
        }
    }

    /// The summary printed on stdout.
    fn summary(&self, file: &str, interpret: bool) -> Out {
        let (model, ir, sol, t) = (self.model, self.ir, self.sol, &self.timings);
        let mut out = Out::new();
        outln!(out, "model      {} ({})", model.name, file);
        outln!(
            out,
            "states     {} ({} modes; {} in the index space)",
            self.existing.len(),
            ir.layout.modes.len(),
            // The kernel's index space (a planning model over behaviors may add running
            // states after it).
            ir.layout.num_states
        );
        outln!(
            out,
            "choices    {} (allowed state-choice pairs)",
            self.choices
        );
        let how = if interpret {
            " (interpreted)"
        } else {
            " (compiled kernel)"
        };
        outln!(out, "method     {}{how}", sol.method);
        if let Some(dt) = ir.dt {
            let chosen = if model.solve.dt.is_some() {
                ""
            } else {
                " (chosen: the fastest flow crosses two cells per step)"
            };
            outln!(out, "dt         {}{chosen}", fmt_value(dt));
        }
        outln!(out, "iterations {} ({} sweeps)", sol.iterations, sol.sweeps);
        outln!(out, "residual   {:.3e}", sol.residual);
        match sol.error_bound {
            Some(e) => outln!(
                out,
                "error      <= {e:.1e} relative (proven: |V - V*| <= {e:.1e} * max(|V|, 1))"
            ),
            None if !sol.converged => outln!(
                out,
                "error      not proven (the iterations stopped before the values converged)"
            ),
            None => outln!(
                out,
                "error      not proven (the last residual is small, but no bound on the \
                 distance to the solution holds; --method interval_iteration proves one)"
            ),
        }
        outln!(
            out,
            "seconds    parse {:.3}, check {:.3}, compile {:.3}, solve {:.3}",
            t.parse,
            t.check,
            t.compile,
            t.solve
        );
        match self.start_mean {
            Some(mean) => outln!(
                out,
                "start      {} state{}, expected value {}",
                self.starts.len(),
                if self.starts.len() == 1 { "" } else { "s" },
                fmt_value(mean)
            ),
            None => outln!(
                out,
                "start      0 states (the `start` condition selects none)"
            ),
        }
        for s in self.starts.iter().take(10) {
            let name = self.planner.state_name(*s);
            outln!(out, "  {name} = {}", fmt_value(sol.values[*s]));
        }
        out
    }

    /// Writes `values.csv` and `summary.json` into `dir`.
    fn write(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let bounds = match (&self.sol.lower, &self.sol.upper) {
            (Some(lo), Some(hi)) => Some((lo.as_slice(), hi.as_slice())),
            _ => None,
        };
        let table = ValueTable {
            model: self.model,
            ir: self.ir,
            names_from: self.planner,
            values: &self.sol.values,
            policy: &self.sol.policy,
            existing: &self.existing,
            bounds,
        };
        table.write(&dir.join("values.csv"))?;
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string_pretty(&self.summary_json())? + "\n",
        )
    }

    /// `summary.json`: every number a JSON number in the process's precision, or `null` where
    /// there is none (an infinite value: `"feasible": false` says why).
    fn summary_json(&self) -> serde_json::Value {
        let (sol, t) = (self.sol, &self.timings);
        // The start states listed by name, up to a bound (a model without a `start` line
        // starts everywhere: a million entries would take more memory than the solve).
        let start_values: Vec<serde_json::Value> = self
            .starts
            .iter()
            .take(SUMMARY_STARTS)
            .map(|s| {
                let v = sol.values[*s];
                serde_json::json!({
                    "state": self.planner.state_name(*s),
                    "value": json_number(v),
                    "feasible": !v.is_infinite(),
                })
            })
            .collect();
        let infinite = self
            .starts
            .iter()
            .filter(|s| sol.values[**s].is_infinite())
            .count();
        serde_json::json!({
            "model": self.model.name,
            "states": self.existing.len(),
            "choices": self.choices,
            "method": sol.method.to_string(),
            "iterations": sol.iterations,
            "dt": self.ir.dt.map_or(serde_json::Value::Null, json_number),
            "sweeps": sol.sweeps,
            "residual": json_number(sol.residual),
            "error_bound": sol.error_bound.map_or(serde_json::Value::Null, json_number),
            "converged": sol.converged,
            "seconds": {
                "parse": json_seconds(t.parse),
                "check": json_seconds(t.check),
                "compile": json_seconds(t.compile),
                "solve": json_seconds(t.solve),
            },
            "start_states": self.starts.len(),
            "start_infeasible": infinite,
            "start_mean": self.start_mean.map_or(serde_json::Value::Null, json_number),
            "start": start_values,
        })
    }
}

/// The allowed state-choice pairs among the existing states.
fn count_choices(planner: &dyn Model, existing: &[usize]) -> usize {
    let mut buf = Vec::new();
    let mut choices = 0usize;
    for s in existing {
        for c in 0..planner.num_choices() as u32 {
            if let Ok(Some(_)) = planner.successors(*s, c, &mut buf) {
                choices += 1;
            }
        }
    }
    choices
}
