//! `hybridc bound`: certified lower and upper bounds on the continuous problem's value at
//! every grid point (`hybridc_compiler::back::bound`).
//!
//! Input: the model arguments, `--dt`, `--tolerance`, `--max-sweeps`, `--out DIR`. Output: a
//! summary on stdout (the step, the sweeps, how many points have a finite upper bound, the
//! gap) and, with `--out`, `DIR/values.csv` with the columns `mode`, the state variables,
//! `lower`, `upper`, one row per state (grid points outside their mode's invariant or
//! forbidden are not states, as in `run`'s `values.csv`). Invariants: a model the method does not
//! support is refused with the reason (exit 1) before any work; a limit on sweeps loses only
//! tightness (both bounds hold at any sweep) and is reported, not an error.

use crate::cli::{self, ModelArgs};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::results::fmt_value;
use hybridc_compiler::back::bound::{self, BoundOptions, Bounds};
use hybridc_compiler::model::Model;
use std::path::{Path, PathBuf};

/// Options of `hybridc bound`.
#[derive(clap::Args, Clone)]
pub struct BoundArgs {
    /// Step length of the abstraction (default: in each cell the fastest flow crosses
    /// max(3, sqrt(points))
    /// cells per step).
    #[arg(long, value_parser = cli::bounds::sim_dt)]
    dt: Option<f64>,
    /// Stop sweeping when no bound changes by more than this (relative; the bounds hold at
    /// any sweep).
    #[arg(long, default_value = "1e-9", value_parser = cli::bounds::tolerance)]
    tolerance: f64,
    /// Most sweeps of each abstraction.
    #[arg(long, default_value = "100000", value_parser = cli::bounds::max_iterations)]
    max_sweeps: u64,
    /// Write `values.csv` (mode, state variables, lower, upper) into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `hybridc bound`.
pub fn bound(args: &ModelArgs, opts: &BoundArgs) -> Result<(), Failure> {
    let (_session, checked) = cli::open(args)?;
    if let Some(dir) = &opts.out {
        crate::output::writable_dir(dir)?;
    }
    let model = &checked.model;
    let options = BoundOptions {
        dt: opts.dt,
        tolerance: opts.tolerance,
        max_sweeps: opts.max_sweeps,
    };
    let b = bound::bound(model, &options).map_err(Failure::Model)?;
    summary(model, &b).print()?;
    if let Some(dir) = &opts.out {
        write(&b, dir).map_err(|e| {
            Failure::Io(format!(
                "cannot write {}: {e}",
                dir.join("values.csv").display()
            ))
        })?;
    }
    Ok(())
}

/// The summary: step, sweeps, certified share, gap.
fn summary(model: &Model, b: &Bounds) -> Out {
    let mut out = Out::new();
    let states: Vec<usize> = (0..b.lower.len()).filter(|&i| b.exists[i]).collect();
    let n = states.len();
    outln!(
        out,
        "bound      {}: {n} states ({} grid points per mode), step {}",
        model.name,
        b.cells(),
        fmt_value(b.dt)
    );
    let state = |c: bool| {
        if c {
            "converged"
        } else {
            "stopped at the limit"
        }
    };
    outln!(
        out,
        "sweeps     lower {} ({}), upper {} ({})",
        b.sweeps.0,
        state(b.converged.0),
        b.sweeps.1,
        state(b.converged.1)
    );
    let finite: Vec<usize> = states
        .iter()
        .copied()
        .filter(|&i| b.upper[i].is_finite())
        .collect();
    let infeasible = states.iter().filter(|&&i| b.lower[i].is_infinite()).count();
    outln!(
        out,
        "certified  {} of {n} states have a finite upper bound; {infeasible} are proven infeasible (lower bound inf)",
        finite.len()
    );
    if !finite.is_empty() {
        let gaps: Vec<f64> = finite.iter().map(|&i| b.upper[i] - b.lower[i]).collect();
        let max = gaps.iter().copied().fold(0.0, f64::max);
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        outln!(
            out,
            "gap        upper - lower where finite: max {}, mean {}",
            fmt_value(max),
            fmt_value(mean)
        );
    }
    out
}

/// Writes `values.csv`.
fn write(b: &Bounds, dir: &Path) -> std::io::Result<()> {
    use std::io::Write;
    std::fs::create_dir_all(dir)?;
    let file = std::fs::File::create(dir.join("values.csv"))?;
    let mut w = std::io::BufWriter::new(file);
    let names: Vec<&str> = b.axes.iter().map(|a| a.name.as_str()).collect();
    writeln!(w, "mode,{},lower,upper", names.join(","))?;
    let cells = b.cells();
    for (m, mode) in b.modes.iter().enumerate() {
        for c in 0..cells {
            let mut rest = c;
            let mut coords = vec![String::new(); b.axes.len()];
            for (k, a) in b.axes.iter().enumerate().rev() {
                let i = rest % a.points;
                rest /= a.points;
                coords[k] = hybridc_ir::num::point_on(a.point(i), a.lo, a.hi, a.step);
            }
            let i = m * cells + c;
            if !b.exists[i] {
                continue;
            }
            writeln!(
                w,
                "{mode},{},{},{}",
                coords.join(","),
                fmt_value(b.lower[i]),
                fmt_value(b.upper[i])
            )?;
        }
    }
    w.flush()
}
