//! `hybridc table`: a two-variable model's values (or policy) as a grid in the seed's layout.
//!
//! Input: the model arguments, `--use`, `--mode`, `--policy`, `--markdown`. Output: the table
//! on stdout (text or Markdown). Invariants: the model has exactly two state variables, both
//! integer (a discrete model), and one mode or a `--mode`; anything else is a usage error
//! (exit 2) that says why; a solve stopped by its iteration limit prints its last iterate and
//! exits 3, like `run`.

use crate::cli::{ModelArgs, UseArg};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::plot::grid::{self, ViewSpec};
use crate::plot::solved;
use crate::plot::table::{self, Show};
use hybridc_compiler::model;

/// Options of `hybridc table`.
#[derive(clap::Args, Clone)]
pub struct TableArgs {
    /// What the planner may choose from (default: the model's `use` setting).
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// The mode to show (needed when the model has several).
    #[arg(long)]
    mode: Option<String>,
    /// Show the policy's choice in each cell instead of the value.
    #[arg(long)]
    policy: bool,
    /// Write the table as Markdown (a pipe table) instead of aligned text.
    #[arg(long)]
    markdown: bool,
    #[command(flatten)]
    progress: crate::progress::ProgressArgs,
}

/// Runs `hybridc table`.
pub fn table(args: &ModelArgs, opts: &TableArgs) -> Result<(), Failure> {
    let solved = solved::solve(
        args,
        opts.use_,
        &|m, _| tabular(m, opts.mode.as_deref()),
        opts.progress,
    )?;
    let spec = ViewSpec {
        mode: opts.mode.clone(),
        ..ViewSpec::default()
    };
    let grid = grid::grid(&solved.view(), &spec)?;
    let show = if opts.policy {
        Show::Policy
    } else {
        Show::Value
    };
    let planner = solved.planner();
    let texts = table::texts(&grid, show, &|c| planner.choice_name(c));
    let mut out = Out::new();
    let what = match show {
        Show::Value => "values",
        Show::Policy => "policy",
    };
    let mut mode = if solved.ir.layout.modes.len() > 1 {
        format!(" in mode {}", grid.mode_name)
    } else {
        String::new()
    };
    if !grid.slices.is_empty() {
        mode.push_str(&format!(" at {}", grid.slices.join(", ")));
    }
    let y = grid.y.as_ref().map_or("", |y| y.name.as_str());
    let heading = format!(
        "{}: {what} over {}{mode}; rows {y} from the highest down, columns {}; {} forbidden, {} target",
        solved.model.name,
        solved.use_.name(),
        grid.x.name,
        table::FORBIDDEN,
        table::TARGET
    );
    if opts.markdown {
        outln!(out, "{heading}\n");
        out.text(&table::markdown(&texts));
    } else {
        outln!(out, "{heading}");
        out.text(&table::text(&texts));
    }
    out.print()?;
    match solved.unconverged {
        Some(m) => Err(Failure::Unconverged(m)),
        None => Ok(()),
    }
}

/// Refuses a model that is not a two-variable discrete model, and a missing or unknown mode.
fn tabular(model: &model::Model, mode: Option<&str>) -> Result<(), Failure> {
    let states = &model.states;
    if states.len() != 2 {
        let names: Vec<&str> = states.iter().map(|s| s.name.as_str()).collect();
        return Err(Failure::Usage(format!(
            "`table` shows a model of two state variables; {} has {} ({}): use `hybridc plot` (with --slice for the others) or `run --out` for values.csv",
            model.name,
            states.len(),
            names.join(", ")
        )));
    }
    if let Some(s) = states
        .iter()
        .find(|s| matches!(s.domain, model::Domain::Real { .. }))
    {
        return Err(Failure::Usage(format!(
            "`table` shows a discrete model; `{}` is a real variable: use `hybridc plot` for a heatmap",
            s.name
        )));
    }
    let modes: Vec<String> = model.modes.iter().map(|m| m.name.clone()).collect();
    grid::mode_index(&modes, mode).map(|_| ())
}
