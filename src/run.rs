//! `hybridc run`: lower, compile, solve, report.

use crate::cli::{Loaded, ModelArgs, front};
use clap::ValueEnum;
use hybridc_compiler::behavior::{self, Stepper};
use hybridc_compiler::diagnostic::{Diagnostic, codes};
use hybridc_compiler::lower::{self, KernelIr};
use hybridc_compiler::model::{Method as ModelMethod, Model as Checked, Use};
use hybridc_compiler::render;
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{self as runtime, Model, NO_CHOICE, Progress, Solution, SolveOptions};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Arc;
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
    /// Stop when the largest relative change of a sweep is at most this.
    #[arg(long)]
    tolerance: Option<f64>,
    /// Most sweeps (or policy improvements).
    #[arg(long)]
    max_iterations: Option<u64>,
    /// Worker threads (0: all cores). Results are identical for any count.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// What the planner may choose from.
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Write values.csv and summary.json here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Evaluate with the reference interpreter instead of the compiled kernel (slow; for
    /// explaining and cross-checking).
    #[arg(long)]
    interpret: bool,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum MethodArg {
    ValueIteration,
    PolicyIteration,
    LinearProgram,
    IntervalIteration,
    FastMarching,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum SweepArg {
    GaussSeidel,
    Jacobi,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum UseArg {
    Actions,
    Behaviors,
    All,
}

/// Lowers the model, printing a diagnostic when this version cannot.
pub fn lower(model: &Checked, use_: Use, loaded: &Loaded) -> Result<KernelIr, i32> {
    lower::lower(model, use_).map_err(|e| {
        let d = Diagnostic::error(codes::UNSUPPORTED, e.message, e.span)
            .with_label("not supported yet");
        eprint!(
            "{}",
            render::render(
                &[d],
                &loaded.name,
                &loaded.text,
                std::io::stderr().is_terminal()
            )
        );
        1
    })
}

struct Timings {
    parse: f64,
    check: f64,
    compile: f64,
    solve: f64,
}

/// Runs `hybridc run`; returns the exit code.
pub fn run(args: &ModelArgs, opts: &SolveArgs) -> i32 {
    let (loaded, f) = match front(args) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let Some(model) = f.model.clone() else {
        return 1;
    };
    let use_ = match opts.use_ {
        Some(UseArg::Actions) => Use::Actions,
        Some(UseArg::Behaviors) => Use::Behaviors,
        Some(UseArg::All) => Use::All,
        None => model.solve.use_,
    };
    let method = match opts.method {
        Some(MethodArg::ValueIteration) => ModelMethod::ValueIteration,
        Some(MethodArg::PolicyIteration) => ModelMethod::PolicyIteration,
        Some(MethodArg::LinearProgram) => ModelMethod::LinearProgram,
        Some(MethodArg::IntervalIteration) => ModelMethod::IntervalIteration,
        Some(MethodArg::FastMarching) => ModelMethod::FastMarching,
        None => model.solve.method,
    };
    let rt_method = match method {
        ModelMethod::ValueIteration => runtime::Method::ValueIteration,
        ModelMethod::PolicyIteration => runtime::Method::PolicyIteration,
        ModelMethod::IntervalIteration => runtime::Method::IntervalIteration,
        other => {
            eprintln!(
                "error: the method `{}` is not implemented yet; use value_iteration, policy_iteration or interval_iteration",
                other.name()
            );
            return 2;
        }
    };
    let tolerance = opts.tolerance.unwrap_or(model.solve.tolerance);
    if !(tolerance > 0.0 && tolerance <= 1.0) {
        eprintln!("error: --tolerance must be in (0, 1], got {tolerance}");
        return 2;
    }
    let t1 = Instant::now();
    let ir = match lower(&model, use_, &loaded) {
        Ok(ir) => ir,
        Err(code) => return code,
    };
    let kernel: Box<dyn Stepper> = if opts.interpret {
        Box::new(hybridc_ir::interp::Interpreter::new(ir.clone()))
    } else {
        match CompiledKernel::compile(ir.clone()) {
            Ok(k) => Box::new(k),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    };
    // With behaviors, the planner works on the semi-MDP whose behavior choices are computed
    // here, by the compiled kernel's successor function (exact macro models).
    let planning = if ir.behaviors.is_empty() {
        None
    } else {
        match behavior::planning_model(kernel.as_ref(), &ir, model.solve.max_steps) {
            Ok(m) => Some(m),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    };
    let planner: &dyn Model = match &planning {
        Some(m) => m,
        None => kernel.as_ref(),
    };
    let compile_s = t1.elapsed().as_secs_f64();
    if use_ != model.solve.use_ {
        // The front end reported the warnings of the model's own `use`; these are of `--use`.
        let warnings = lower::warnings(&model, &ir);
        let tty = std::io::stderr().is_terminal();
        eprint!(
            "{}",
            render::render(&warnings, &loaded.name, &loaded.text, tty)
        );
    }

    let bar = progress_bar();
    let mut options = SolveOptions {
        method: rt_method,
        sweep: match opts.sweep {
            SweepArg::GaussSeidel => runtime::Sweep::GaussSeidel,
            SweepArg::Jacobi => runtime::Sweep::Jacobi,
        },
        tolerance,
        max_iterations: opts.max_iterations.unwrap_or(model.solve.max_iterations),
        threads: opts.threads,
        ..SolveOptions::default()
    };
    if let Some(bar) = &bar {
        let bar = bar.clone();
        options.progress = Some(Arc::new(move |p: &Progress| {
            bar.set_message(format!(
                "{:?} iteration {} residual {:.3e}",
                p.phase, p.iteration, p.residual
            ));
            bar.tick();
        }));
    }
    let t2 = Instant::now();
    let result = runtime::solve(planner, &options);
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let solve_s = t2.elapsed().as_secs_f64();
    let solution = match result {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let timings = Timings {
        parse: f.seconds.0,
        check: f.seconds.1,
        compile: compile_s,
        solve: solve_s,
    };
    report(&loaded, &model, &ir, planner, &solution, &timings, opts)
}

fn progress_bar() -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new_spinner();
    // Shown only when the solve lasts long enough to be worth a bar.
    bar.enable_steady_tick(std::time::Duration::from_millis(1000));
    Some(bar)
}

/// The states that exist (not forbidden, inside their mode's invariant).
pub fn existing_states(ir: &KernelIr) -> Vec<usize> {
    hybridc_ir::interp::Interpreter::new(ir.clone()).existing_states()
}

/// The existing states where a start declaration holds (all of them when there is none).
pub fn start_states(ir: &KernelIr, existing: &[usize]) -> Vec<usize> {
    hybridc_ir::interp::Interpreter::new(ir.clone()).start_states(existing)
}

/// A value as `values.csv` writes it: full precision, `inf` and `-inf` for infinities.
pub fn fmt_value(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{v}")
    }
}

fn report(
    loaded: &Loaded,
    model: &Checked,
    ir: &KernelIr,
    kernel: &dyn Model,
    sol: &Solution,
    t: &Timings,
    opts: &SolveArgs,
) -> i32 {
    let n = kernel.num_states();
    let existing = existing_states(ir);
    let mut buf = Vec::new();
    let mut choices = 0usize;
    for s in &existing {
        for c in 0..kernel.num_choices() as u32 {
            if let Ok(Some(_)) = kernel.successors(*s, c, &mut buf) {
                choices += 1;
            }
        }
    }
    if choices == 0
        && let Some(&s) = existing.iter().find(|s| kernel.terminal(**s).is_none())
    {
        eprintln!(
            "error: no choice is allowed at any state that is not a target (for example at {}): every guard is false; check the `when` conditions of the actions and switches",
            kernel.state_name(s)
        );
        return 1;
    }
    let starts = start_states(ir, &existing);
    if let Some(&s) = starts.iter().find(|s| sol.values[**s].is_infinite()) {
        eprintln!(
            "warning: the start state {} cannot reach a target with probability 1 under any policy: its value is {}",
            kernel.state_name(s),
            fmt_value(sol.values[s])
        );
    }
    let start_mean = if starts.is_empty() {
        f64::NAN
    } else {
        starts.iter().map(|s| sol.values[*s]).sum::<f64>() / starts.len() as f64
    };
    let method = sol.method.to_string();
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(out, "model      {} ({})", model.name, loaded.name);
    let _ = writeln!(
        out,
        "states     {} ({} modes; {} in the index space)",
        existing.len(),
        ir.layout.modes.len(),
        n
    );
    let _ = writeln!(out, "choices    {choices} (allowed state-choice pairs)");
    let _ = writeln!(
        out,
        "method     {method}{}",
        if opts.interpret {
            " (interpreted)"
        } else {
            " (compiled kernel)"
        }
    );
    if let Some(dt) = ir.dt {
        let _ = writeln!(
            out,
            "dt         {dt}{}",
            if model.solve.dt.is_some() {
                ""
            } else {
                " (chosen: the fastest flow crosses two cells per step)"
            }
        );
    }
    let _ = writeln!(out, "iterations {} ({} sweeps)", sol.iterations, sol.sweeps);
    let _ = writeln!(out, "residual   {:.3e}", sol.residual);
    let _ = writeln!(
        out,
        "seconds    parse {:.3}, check {:.3}, compile {:.3}, solve {:.3}",
        t.parse, t.check, t.compile, t.solve
    );
    let _ = writeln!(
        out,
        "start      {} state{}, expected value {}",
        starts.len(),
        if starts.len() == 1 { "" } else { "s" },
        fmt_value(start_mean)
    );
    for s in starts.iter().take(10) {
        let _ = writeln!(
            out,
            "  {} = {}",
            kernel.state_name(*s),
            fmt_value(sol.values[*s])
        );
    }
    print!("{out}");
    if let Some(dir) = &opts.out
        && let Err(e) = write_outputs(
            dir, model, ir, kernel, sol, &existing, &starts, start_mean, choices, t,
        )
    {
        eprintln!("error: cannot write {}: {e}", dir.display());
        return 2;
    }
    0
}

/// Writes `values.csv`: `mode,<state vars>,value,action` (plus `lower,upper` when given), one
/// row per existing state.
#[allow(clippy::too_many_arguments)]
pub fn write_values(
    path: &std::path::Path,
    model: &Checked,
    ir: &KernelIr,
    names_from: &dyn Model,
    values: &[f64],
    policy: &[u32],
    existing: &[usize],
    bounds: Option<(&[f64], &[f64])>,
) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut w = std::io::BufWriter::new(file);
    let names: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
    write!(w, "mode,{},value,action", names.join(","))?;
    if bounds.is_some() {
        write!(w, ",lower,upper")?;
    }
    writeln!(w)?;
    for &s in existing {
        let (mode, vars) = ir.layout.decode(s as u64);
        let vars: Vec<String> = vars
            .iter()
            .zip(&ir.layout.axes)
            .map(|(v, a)| a.show(*v))
            .collect();
        let action = if policy[s] == NO_CHOICE {
            String::new()
        } else {
            names_from.choice_name(policy[s])
        };
        write!(
            w,
            "{},{},{},{}",
            ir.layout.modes[mode],
            vars.join(","),
            fmt_value(values[s]),
            action
        )?;
        if let Some((lo, hi)) = bounds {
            write!(w, ",{},{}", fmt_value(lo[s]), fmt_value(hi[s]))?;
        }
        writeln!(w)?;
    }
    w.flush()
}

/// Most start states `summary.json` lists by name (`start_states` counts them all).
pub const SUMMARY_STARTS: usize = 1000;

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    dir: &PathBuf,
    model: &Checked,
    ir: &KernelIr,
    kernel: &dyn Model,
    sol: &Solution,
    existing: &[usize],
    starts: &[usize],
    start_mean: f64,
    choices: usize,
    t: &Timings,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let bounds = match (&sol.lower, &sol.upper) {
        (Some(lo), Some(hi)) => Some((lo.as_slice(), hi.as_slice())),
        _ => None,
    };
    write_values(
        &dir.join("values.csv"),
        model,
        ir,
        kernel,
        &sol.values,
        &sol.policy,
        existing,
        bounds,
    )?;
    // The start states listed by name, up to a bound (a model without a `start` line starts
    // everywhere: a million entries would take more memory than the solve).
    let start_values: Vec<serde_json::Value> = starts
        .iter()
        .take(SUMMARY_STARTS)
        .map(|s| serde_json::json!({ "state": kernel.state_name(*s), "value": json_number(sol.values[*s]) }))
        .collect();
    let summary = serde_json::json!({
        "model": model.name,
        "states": existing.len(),
        "choices": choices,
        "method": sol.method.to_string(),
        "iterations": sol.iterations,
        "dt": ir.dt,
        "sweeps": sol.sweeps,
        "residual": sol.residual,
        "converged": sol.converged,
        "seconds": { "parse": t.parse, "check": t.check, "compile": t.compile, "solve": t.solve },
        "start_states": starts.len(),
        "start_mean": json_number(start_mean),
        "start": start_values,
    });
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    Ok(())
}

fn json_number(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::json!(fmt_value(v))
    }
}
