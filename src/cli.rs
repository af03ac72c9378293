//! Subcommands of `hybridc`.

use clap::{Parser, Subcommand, ValueEnum};
use hybridc_compiler::{self as compiler, check::Override, diagnostic::has_errors, render};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "hybridc",
    version,
    about = "Compiler and solver for optimal control of hybrid systems"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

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

#[derive(Subcommand)]
enum Command {
    /// Check a model: print its diagnostics (exit 0 when clean or warnings only, 1 on errors).
    Check {
        #[command(flatten)]
        model: ModelArgs,
    },
    /// Compile and solve a model; print a summary.
    Run {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        solve: crate::run::SolveArgs,
    },
    /// Learn values and a policy from simulated experience on the compiled model.
    Learn {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        learn: crate::learn::LearnArgs,
    },
    /// Roll the computed policy through the true continuous dynamics from a point.
    Simulate {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        simulate: crate::simulate::SimulateArgs,
    },
    /// Export the discretized model (PRISM language) for a model checker.
    Export {
        /// The format (`prism`).
        format: ExportFormat,
        #[command(flatten)]
        model: ModelArgs,
        /// Output file; the properties go beside it with the extension `.props`.
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
    },
    /// Print one stage's output as stable text.
    Emit {
        /// The stage.
        stage: Stage,
        #[command(flatten)]
        model: ModelArgs,
    },
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum ExportFormat {
    /// The PRISM language (Storm, PRISM).
    Prism,
}

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
enum Stage {
    /// The syntax tree.
    Ast,
    /// The checked model.
    Model,
    /// The mode graph as DOT.
    Graph,
    /// The kernel IR.
    Kernel,
    /// The CLIF of the compiled kernels (checked by cranelift's verifier).
    Clif,
}

/// Runs the command line; returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match cli.command {
        Command::Check { model } => check(&model),
        Command::Emit { stage, model } => emit(stage, &model),
        Command::Run { model, solve } => crate::run::run(&model, &solve),
        Command::Learn { model, learn } => crate::learn::learn(&model, &learn),
        Command::Simulate { model, simulate } => crate::simulate::run(&model, &simulate),
        Command::Export {
            format: ExportFormat::Prism,
            model,
            output,
        } => export_prism(&model, output),
    }
}

/// A loaded source file.
pub struct Loaded {
    /// The path as given.
    pub name: String,
    /// The text (lossy when the file is not UTF-8, only for rendering).
    pub text: String,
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

/// Reads the file and runs the front end, printing diagnostics to stderr. Returns the exit
/// code on failure.
pub fn front(args: &ModelArgs) -> Result<(Loaded, compiler::Front), i32> {
    let sets = overrides(args).map_err(|e| {
        eprintln!("error: {e}");
        2
    })?;
    let bytes = match std::fs::read(&args.file) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: cannot read {}: {e}", args.file.display());
            return Err(2);
        }
    };
    let name = display_name(&args.file);
    let color = std::io::stderr().is_terminal();
    let text = match compiler::decode(&bytes) {
        Ok(t) => t.to_string(),
        Err(d) => {
            let lossy = String::from_utf8_lossy(&bytes).into_owned();
            eprint!("{}", render::render(&[d], &name, &lossy, color));
            return Err(1);
        }
    };
    let budget = u128::from(args.memory_limit) << 20;
    let front = compiler::front_end(&text, &sets, budget);
    if !front.diagnostics.is_empty() {
        eprint!(
            "{}",
            render::render(&front.diagnostics, &name, &text, color)
        );
    }
    if has_errors(&front.diagnostics) {
        return Err(1);
    }
    Ok((Loaded { name, text }, front))
}

fn display_name(p: &Path) -> String {
    p.display().to_string()
}

fn check(args: &ModelArgs) -> i32 {
    match front(args) {
        Ok((loaded, f)) => {
            let warnings = f.diagnostics.len();
            if warnings == 0 {
                println!("{}: ok", loaded.name);
            } else {
                println!(
                    "{}: ok, {warnings} warning{}",
                    loaded.name,
                    if warnings == 1 { "" } else { "s" }
                );
            }
            0
        }
        Err(code) => code,
    }
}

fn emit(stage: Stage, args: &ModelArgs) -> i32 {
    let (loaded, f) = match front(args) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let (Some(ast), Some(model)) = (&f.ast, &f.model) else {
        return 1;
    };
    let text = match stage {
        Stage::Ast => compiler::ast::print_file(ast),
        Stage::Model => compiler::model::print_model(model),
        Stage::Graph => compiler::graph::ModeGraph::new(model).to_dot(model),
        Stage::Kernel | Stage::Clif => {
            let ir = match crate::run::lower(model, model.solve.use_, &loaded) {
                Ok(ir) => ir,
                Err(code) => return code,
            };
            if matches!(stage, Stage::Kernel) {
                hybridc_ir::print::print_kernel(&ir)
            } else {
                match hybridc_jit::CompiledKernel::compile(ir) {
                    Ok(k) => k.clif().to_string(),
                    Err(e) => {
                        eprintln!("error: {e}");
                        return 1;
                    }
                }
            }
        }
    };
    print!("{text}");
    0
}

fn export_prism(args: &ModelArgs, output: Option<PathBuf>) -> i32 {
    let (loaded, f) = match front(args) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let Some(model) = &f.model else { return 1 };
    let use_ = if model.behaviors.is_empty() {
        model.solve.use_
    } else {
        compiler::model::Use::Actions
    };
    let ir = match crate::run::lower(model, use_, &loaded) {
        Ok(ir) => ir,
        Err(code) => return code,
    };
    let export = match compiler::prism::export(&ir) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot export {} to PRISM: {e}", loaded.name);
            return 1;
        }
    };
    match output {
        None => {
            print!("{}", export.model);
            print!("// properties\n// {}", export.properties);
            0
        }
        Some(path) => {
            let props = path.with_extension("props");
            let written = std::fs::write(&path, &export.model)
                .and_then(|()| std::fs::write(&props, &export.properties));
            match written {
                Ok(()) => {
                    println!("wrote {} and {}", path.display(), props.display());
                    0
                }
                Err(e) => {
                    eprintln!("error: cannot write {}: {e}", path.display());
                    2
                }
            }
        }
    }
}
