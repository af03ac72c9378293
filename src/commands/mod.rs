//! The subcommands of `hybridc`: the command line as clap parses it, and the dispatch to the
//! one module of each command.
//!
//! Input: the process arguments. Output: the command's result, which `failure::exit_code`
//! turns into the exit code. Invariant: the command modules import only the shared modules
//! (`cli`, `output`, `results`, `failure`, `plot`), never one another.

mod bound;
mod check;
mod emit;
mod export;
mod fmt;
mod learn;
mod plot;
mod run;
mod shoot;
mod simulate;
mod table;

use crate::cli::ModelArgs;
use crate::failure::Failure;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "hybridc",
    version,
    about = "Compiler and solver for optimal control of hybrid systems"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// How values are written: `readable` (12 significant digits, the default) or `full` (the
    /// shortest text that reads back as the exact binary value). Grid coordinates are always
    /// their grid's decimals.
    #[arg(long, global = true, value_enum, default_value = "readable")]
    precision: PrecisionArg,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum PrecisionArg {
    Readable,
    Full,
}

#[derive(Subcommand)]
enum Command {
    /// Check a model: print its diagnostics (exit 0 when clean or warnings only, 1 on errors).
    Check {
        #[command(flatten)]
        model: ModelArgs,
    },
    /// Rewrite models in the canonical layout (comments kept; `--check` for CI).
    Fmt(fmt::FmtArgs),
    /// Compile and solve a model; print a summary.
    Run {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        solve: run::SolveArgs,
    },
    /// Learn values and a policy from simulated experience on the compiled model.
    Learn {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        learn: learn::LearnArgs,
    },
    /// Roll the computed policy through the true continuous dynamics from a point.
    Simulate {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        simulate: simulate::SimulateArgs,
    },
    /// Optimize the switching times and controls over a mode sequence (`--modes A,B`) on the
    /// continuous dynamics, from the grid policy's trajectory: cost, switch times, arcs.
    Shoot {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        shoot: shoot::ShootArgs,
    },
    /// Export the discretized model (PRISM language) for a model checker.
    Export {
        /// The format (`prism`).
        format: export::ExportFormat,
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        output: export::ExportArgs,
    },
    /// Print a two-variable discrete model's values (or policy) as a grid: rows from the
    /// highest value of the second variable down, `*` forbidden, `G` target.
    Table {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        table: table::TableArgs,
    },
    /// Draw the value and the policy (per mode, PNG and SVG), a trajectory over the value map,
    /// learning curves.
    Plot {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        plot: plot::PlotArgs,
    },
    /// Certified lower and upper bounds on the continuous problem's value at every grid
    /// point (values.csv with --out).
    Bound {
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        bound: bound::BoundArgs,
    },
    /// Print one stage's output as stable text.
    Emit {
        /// The stage.
        stage: emit::Stage,
        #[command(flatten)]
        model: ModelArgs,
    },
}

/// Parses the command line and runs the command.
pub fn main() -> Result<(), Failure> {
    let cli = Cli::try_parse().map_err(Failure::Args)?;
    hybridc_ir::ops::set_exact_reals(matches!(cli.precision, PrecisionArg::Full));
    crate::results::set_precision(match cli.precision {
        PrecisionArg::Readable => crate::results::Precision::Readable,
        PrecisionArg::Full => crate::results::Precision::Full,
    });
    match cli.command {
        Command::Check { model } => check::check(&model),
        Command::Fmt(args) => fmt::fmt(&args),
        Command::Emit { stage, model } => emit::emit(stage, &model),
        Command::Run { model, solve } => run::run(&model, &solve),
        Command::Learn { model, learn } => learn::learn(&model, &learn),
        Command::Simulate { model, simulate } => simulate::simulate(&model, &simulate),
        Command::Shoot { model, shoot } => shoot::shoot(&model, &shoot),
        Command::Table { model, table } => table::table(&model, &table),
        Command::Bound { model, bound } => bound::bound(&model, &bound),
        Command::Plot { model, plot } => plot::plot(&model, &plot),
        Command::Export {
            format,
            model,
            output,
        } => export::export(format, &model, &output),
    }
}
