//! The arguments every command takes (the model file, `--set`, `--memory-limit`; `--use` of
//! `run` and `learn`; the start point `--from` of `simulate` and `shoot`) and opening the model
//! they name: the file read and taken through the compiler's pipeline, each stage's
//! diagnostics written to stderr as the stage ends.
//!
//! Input: [`ModelArgs`]. Output: a [`Session`] (the pipeline, reporting as it goes) and the
//! front end's [`Checked`] product, or the [`Failure`] that stops the command. Invariant: every
//! diagnostic of the pipeline is rendered to stderr once, right after the stage that found it.

use crate::failure::Failure;
use crate::output;
use clap::ValueEnum;
use hybridc_compiler::check::Override;
use hybridc_compiler::dynamics::eval_at;
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model::{self, Model, Use, Value};
use hybridc_compiler::pipeline::{Checked, Halt, Pipeline, Seconds};
use hybridc_jit::CompiledKernel;
use std::path::PathBuf;

#[derive(clap::Args, Clone)]
pub struct ModelArgs {
    /// The .hyb model.
    pub file: PathBuf,
    /// Override a constant: `--set N=30` (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// Override the grid points of a real state variable, `grid VAR: N` of the `solve` block:
    /// `--grid x=101` (repeatable).
    #[arg(long = "grid", value_name = "VAR=N")]
    grid: Vec<String>,
    /// Override the levels of a real control, `control U: N` of the `solve` block:
    /// `--control u=5` (repeatable).
    #[arg(long = "control", value_name = "U=N")]
    control: Vec<String>,
    /// Override the `solve` block's flow time step `dt` (not `simulate --dt`, the decision
    /// interval of a simulation).
    #[arg(long = "solve-dt", value_name = "H", allow_negative_numbers = true)]
    solve_dt: Option<String>,
    /// Override the `solve` block's integrator of one flow step: euler, rk2 or rk4.
    #[arg(long = "scheme", value_name = "S")]
    scheme: Option<String>,
    /// Override the `solve` block's `max_steps`, the most steps of one behavior (not
    /// `learn --max-steps`, the most steps of one episode).
    #[arg(
        long = "solve-max-steps",
        value_name = "N",
        allow_negative_numbers = true
    )]
    solve_max_steps: Option<String>,
    /// Memory budget for the discretized model, in MiB.
    #[arg(long, default_value_t = 8192, value_name = "MIB")]
    memory_limit: u64,
}

/// The overrides of the model's values the command line gives, checked by the checker as the
/// values they replace.
fn overrides(args: &ModelArgs) -> Result<Vec<Override>, String> {
    use hybridc_compiler::check::OverrideTarget;
    let mut out = Vec::new();
    let pairs = [
        ("--set", "NAME=VALUE", &args.set, OverrideTarget::Const),
        ("--grid", "VAR=N", &args.grid, OverrideTarget::Grid),
        ("--control", "U=N", &args.control, OverrideTarget::Control),
    ];
    for (flag, form, list, target) in pairs {
        for s in list {
            match s.split_once('=') {
                Some((n, v)) if !n.trim().is_empty() => out.push(Override {
                    target,
                    name: n.trim().to_string(),
                    value: v.to_string(),
                }),
                _ => return Err(format!("{flag} expects {form}, got `{s}`")),
            }
        }
    }
    let scalars = [
        ("dt", &args.solve_dt),
        ("scheme", &args.scheme),
        ("max_steps", &args.solve_max_steps),
    ];
    for (setting, value) in scalars {
        if let Some(v) = value {
            out.push(Override::solve(setting, v.as_str()));
        }
    }
    Ok(out)
}

impl ModelArgs {
    /// These arguments with the `solve` block's `dt` and `max_steps` also overridden (by
    /// `run --dt` and `run --max-steps`, the short forms of `--solve-dt` and
    /// `--solve-max-steps` where no other option of the command has those names).
    pub fn with_solve(&self, dt: Option<&str>, max_steps: Option<&str>) -> ModelArgs {
        let mut args = self.clone();
        if let Some(dt) = dt {
            args.solve_dt = Some(dt.to_string());
        }
        if let Some(n) = max_steps {
            args.solve_max_steps = Some(n.to_string());
        }
        args
    }
}

/// What the planner (or the learner) may choose from: `--use` of `run` and `learn`.
#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum UseArg {
    Actions,
    Behaviors,
    All,
}

impl UseArg {
    /// The choice set asked for, or the model's `use` setting when none is.
    pub fn or_model(arg: Option<UseArg>, model: &Model) -> Use {
        match arg {
            Some(UseArg::Actions) => Use::Actions,
            Some(UseArg::Behaviors) => Use::Behaviors,
            Some(UseArg::All) => Use::All,
            None => model.solve.use_,
        }
    }
}

/// The pipeline of one command, writing each stage's new diagnostics to stderr.
pub struct Session {
    pipeline: Pipeline,
    color: bool,
}

impl Session {
    /// The model file's name as given on the command line.
    pub fn name(&self) -> &str {
        self.pipeline.name()
    }

    /// How many warnings the stages so far found.
    pub fn warnings(&self) -> usize {
        self.pipeline.warnings()
    }

    /// Every diagnostic so far, rendered without colour (for a report).
    pub fn diagnostics_text(&self) -> String {
        let all = self.pipeline.diagnostics();
        if all.is_empty() {
            return String::new();
        }
        hybridc_compiler::render::render(all, self.pipeline.name(), self.pipeline.text(), false)
    }

    /// Seconds spent in each stage so far.
    pub fn seconds(&self) -> Seconds {
        self.pipeline.seconds()
    }

    /// Lowers the model for planning with `use_` (H0039 when this version cannot).
    pub fn lower(&mut self, model: &Model, use_: Use) -> Result<KernelIr, Failure> {
        let lowered = self.pipeline.lower(model, use_);
        self.reported(lowered)
    }

    /// Compiles the IR into native kernels.
    pub fn compile(&mut self, ir: KernelIr) -> Result<CompiledKernel, Failure> {
        let compiled = self.pipeline.compile(ir);
        self.reported(compiled)
    }

    /// Compiles the IR into native kernels, keeping their CLIF text.
    pub fn compile_with_clif(&mut self, ir: KernelIr) -> Result<CompiledKernel, Failure> {
        let compiled = self.pipeline.compile_with_clif(ir);
        self.reported(compiled)
    }

    /// The failure of a solve: a model error that points at the source is rendered as a
    /// diagnostic there (H0040); any other is its message.
    pub fn solve_failure(&mut self, e: &hybridc_runtime::SolveError) -> Failure {
        if let hybridc_runtime::SolveError::Model(me) = e
            && self.pipeline.runtime_error(me)
        {
            output::stderr(&self.pipeline.render_new(self.color));
            return Failure::Diagnosed;
        }
        Failure::Model(e.to_string())
    }

    /// Writes the diagnostics found since the last stage and maps a halt to its failure.
    fn reported<T>(&mut self, result: Result<T, Halt>) -> Result<T, Failure> {
        output::stderr(&self.pipeline.render_new(self.color));
        result.map_err(|halt| match halt {
            Halt::Diagnosed => Failure::Diagnosed,
            Halt::Codegen(e) => Failure::Model(e.to_string()),
        })
    }
}

/// Reads the model file and runs the front end (parse, check, mode graph, size estimate).
pub fn open(args: &ModelArgs) -> Result<(Session, Checked), Failure> {
    let sets = overrides(args).map_err(Failure::Usage)?;
    let bytes = std::fs::read(&args.file)
        .map_err(|e| Failure::Io(format!("cannot read {}: {e}", args.file.display())))?;
    let mut session = Session {
        pipeline: Pipeline::new(args.file.display().to_string(), &bytes),
        color: output::stderr_is_terminal(),
    };
    let budget = u128::from(args.memory_limit) << 20;
    let checked = session.pipeline.front_end(&sets, budget);
    let checked = session.reported(checked)?;
    Ok((session, checked))
}

/// The mode and the point `--from` names (`x=1.5,v=0[,mode=NAME]`, `simulate` and `shoot`):
/// every state variable (a missing or unknown one is a usage error), and the mode when it
/// names one (`None` when it does not and the model has several).
pub fn start_point(model: &model::Model, from: &str) -> Result<(Option<usize>, Vec<f64>), Failure> {
    let mut x = vec![f64::NAN; model.states.len()];
    let mut mode = if model.modes.len() == 1 {
        Some(0)
    } else {
        None
    };
    for part in from.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((name, value)) = part.split_once('=') else {
            return Err(Failure::Usage(format!(
                "--from expects NAME=VALUE pairs, got `{part}`"
            )));
        };
        let (name, value) = (name.trim(), value.trim());
        if name == "mode" {
            mode = Some(mode_index(model, value)?);
            continue;
        }
        let Some(i) = model.states.iter().position(|s| s.name == name) else {
            return Err(Failure::Usage(format!(
                "`{name}` is not a state variable of {}",
                model.name
            )));
        };
        match value.parse::<f64>() {
            Ok(v) if v.is_finite() => x[i] = v,
            _ => {
                return Err(Failure::Usage(format!(
                    "`{value}` is not a number (in `{part}`)"
                )));
            }
        }
    }
    let missing: Vec<&str> = model
        .states
        .iter()
        .zip(&x)
        .filter(|(_, v)| v.is_nan())
        .map(|(s, _)| s.name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(Failure::Usage(format!(
            "--from must give every state variable; missing: {}",
            missing.join(", ")
        )));
    }
    Ok((mode, x))
}

/// Refuses a start point (of `--from`) outside the state box or outside its mode's invariant (exit 1): the
/// value function is not defined there, and a trajectory from it would report `NaN`.
pub fn inside(model: &model::Model, mode: usize, x: &[f64]) -> Result<(), Failure> {
    for (s, &v) in model.states.iter().zip(x) {
        let (ok, range) = match s.domain {
            model::Domain::Real { lo, hi, .. } => (lo <= v && v <= hi, format!("[{lo}, {hi}]")),
            model::Domain::Int { lo, hi } => (
                v.fract() == 0.0 && lo as f64 <= v && v <= hi as f64,
                format!("the integers {lo}..{hi}"),
            ),
        };
        if !ok {
            return Err(Failure::Model(format!(
                "--from: {} = {v} is outside the state space of {}: `{}` ranges over {range}",
                s.name, model.name, s.name
            )));
        }
    }
    let m = &model.modes[mode];
    if let Some(inv) = &m.invariant {
        let u = vec![0.0; model.controls.len()];
        if let Ok(Value::Bool(false)) = eval_at(model, inv, x, &u) {
            return Err(Failure::Model(format!(
                "--from: the point is outside the invariant of mode `{}`: `{}` is false there",
                m.name,
                model::print_texpr(model, inv)
            )));
        }
    }
    Ok(())
}

/// The mode named `name` (a usage error naming the modes when there is none).
fn mode_index(model: &model::Model, name: &str) -> Result<usize, Failure> {
    model.mode_index(name).ok_or_else(|| {
        let names: Vec<&str> = model.modes.iter().map(|m| m.name.as_str()).collect();
        Failure::Usage(format!(
            "no mode `{name}`; the modes are {}",
            names.join(", ")
        ))
    })
}

/// The bounds of the command line's numbers, checked as the command line is parsed (a value
/// outside them is a usage error, exit 2, before any work): `docs/language.md`, "Command-line
/// bounds".
pub mod bounds {
    /// Most worker threads of `run --threads` (0 means all cores).
    pub const MAX_THREADS: usize = hybridc_runtime::MAX_THREADS;
    /// Most episodes of `learn --episodes`.
    pub const MAX_EPISODES: u64 = hybridc_compiler::check::MAX_EPISODES;
    /// Largest decision interval of `simulate --dt`.
    pub const MAX_SIM_DT: f64 = 1e6;
    /// Most decisions of `simulate --steps`.
    pub const MAX_SIM_STEPS: u64 = 1_000_000;
    /// Most fine integration steps per decision of `simulate --fine`.
    pub const MAX_FINE: u32 = 10_000;
    /// Largest decay rate of `learn --alpha-decay` and `--epsilon-decay`.
    pub const MAX_DECAY: f64 = 1e12;

    /// A real number: finite, else the error clap reports with the flag's name.
    fn real(s: &str) -> Result<f64, String> {
        match s.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err("must be a finite number".into()),
            Err(_) => Err("not a number".into()),
        }
    }

    /// An integer in `lo..=hi`.
    fn int<T>(s: &str, lo: T, hi: T) -> Result<T, String>
    where
        T: std::str::FromStr + PartialOrd + std::fmt::Display + Copy,
    {
        match s.trim().parse::<T>() {
            Ok(v) if v >= lo && v <= hi => Ok(v),
            _ => Err(format!("must be an integer in {lo}..={hi}")),
        }
    }

    /// `run --threads`: 0 (all cores) to [`MAX_THREADS`].
    pub fn threads(s: &str) -> Result<usize, String> {
        int(s, 0, MAX_THREADS)
    }

    /// `run --max-iterations`: at least 1.
    pub fn max_iterations(s: &str) -> Result<u64, String> {
        int(s, 1, u64::MAX)
    }

    /// `learn --episodes`: 1 to [`MAX_EPISODES`].
    pub fn episodes(s: &str) -> Result<u64, String> {
        int(s, 1, MAX_EPISODES)
    }

    /// `learn --max-steps`: at least 1.
    pub fn max_steps(s: &str) -> Result<u64, String> {
        int(s, 1, u64::MAX)
    }

    /// `simulate --steps`: 1 to [`MAX_SIM_STEPS`].
    pub fn sim_steps(s: &str) -> Result<u64, String> {
        int(s, 1, MAX_SIM_STEPS)
    }

    /// `simulate --fine`: 1 to [`MAX_FINE`].
    pub fn fine(s: &str) -> Result<u32, String> {
        int(s, 1, MAX_FINE)
    }

    /// `shoot --intervals`: 1 to [`hybridc_compiler::shoot::MAX_INTERVALS`].
    pub fn intervals(s: &str) -> Result<usize, String> {
        int(s, 1, hybridc_compiler::shoot::MAX_INTERVALS)
    }

    /// `run --tolerance`: in (0, 1].
    pub fn tolerance(s: &str) -> Result<f64, String> {
        let v = real(s)?;
        if v > 0.0 && v <= 1.0 {
            Ok(v)
        } else {
            Err("must be in (0, 1]".into())
        }
    }

    /// `learn --alpha`: a finite number above 0 (above 1 is warned about).
    pub fn alpha(s: &str) -> Result<f64, String> {
        let v = real(s)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err("must be a finite number above 0".into())
        }
    }

    /// `learn --epsilon`: in [0, 1].
    pub fn epsilon(s: &str) -> Result<f64, String> {
        let v = real(s)?;
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err("must be in [0, 1]".into())
        }
    }

    /// `learn --alpha-decay` and `--epsilon-decay`: in [0, [`MAX_DECAY`]] (a negative rate
    /// would drive the denominator `1 + D * n` through zero).
    pub fn decay(s: &str) -> Result<f64, String> {
        let v = real(s)?;
        if (0.0..=MAX_DECAY).contains(&v) {
            Ok(v)
        } else {
            Err(format!("must be in [0, {MAX_DECAY:e}]"))
        }
    }

    /// `simulate --dt`: in (0, [`MAX_SIM_DT`]].
    pub fn sim_dt(s: &str) -> Result<f64, String> {
        let v = real(s)?;
        if v > 0.0 && v <= MAX_SIM_DT {
            Ok(v)
        } else {
            Err(format!("must be in (0, {MAX_SIM_DT:e}]"))
        }
    }
}
