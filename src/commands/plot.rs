//! `hybridc plot`: the value and the policy of a solved model as pictures (PNG and SVG), with a
//! trajectory over the value map and learning curves.
//!
//! Input: the model arguments, the view (`--mode`, `--axes`, `--slice`), `--trajectory
//! FILE.csv` (from `simulate --out`), `--curve [NAME=]FILE.csv` (from `learn --out`, repeatable),
//! `--format`, `--out DIR`. Output: the figures under DIR, their paths on stdout. Invariants:
//! the view and the CSV files are checked before the model is compiled and solved, and a bad
//! one is a usage error (exit 2) that names the option; a solve stopped by its iteration limit
//! still draws its last iterate and exits 3.

use crate::cli::{ModelArgs, UseArg};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::plot::grid::{self, ViewSpec};
use crate::plot::{self, Extras, csv, draw, solved};
use clap::ValueEnum;
use std::path::{Path, PathBuf};

/// Options of `hybridc plot`.
#[derive(clap::Args, Clone)]
pub struct PlotArgs {
    /// What the planner may choose from (default: the model's `use` setting).
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Only this mode (default: one figure of each kind per mode).
    #[arg(long)]
    mode: Option<String>,
    /// The two state variables of the axes, `x,v` (default: the first two).
    #[arg(long, value_name = "X,Y")]
    axes: Option<String>,
    /// The value of a state variable that is not an axis: `--slice th=0` (repeatable; a grid
    /// point of the variable).
    #[arg(long = "slice", value_name = "NAME=VALUE")]
    slices: Vec<String>,
    /// A trajectory to draw over the value map (`trajectory.csv` of `simulate --out`).
    #[arg(long, value_name = "FILE.csv")]
    trajectory: Option<PathBuf>,
    /// A learning curve to draw (`curve.csv` of `learn --out`), named NAME or by its folder
    /// (repeatable).
    #[arg(long = "curve", value_name = "[NAME=]FILE.csv")]
    curves: Vec<String>,
    /// The files to write.
    #[arg(long, value_enum, default_value = "both")]
    format: Format,
    /// Write the figures here (created when missing).
    #[arg(long, default_value = "plots")]
    out: PathBuf,
    #[command(flatten)]
    progress: crate::progress::ProgressArgs,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Format {
    Png,
    Svg,
    Both,
}

/// The view the options ask for.
fn spec(opts: &PlotArgs) -> Result<ViewSpec, Failure> {
    let axes = match &opts.axes {
        None => None,
        Some(a) => {
            let mut names = a.split(',').map(|s| s.trim().to_string());
            match (names.next(), names.next(), names.next()) {
                (Some(x), y, None) if !x.is_empty() => Some((x, y.filter(|y| !y.is_empty()))),
                _ => {
                    return Err(Failure::Usage(format!(
                        "--axes expects one or two state variables, `x,v`; got `{a}`"
                    )));
                }
            }
        }
    };
    Ok(ViewSpec {
        mode: opts.mode.clone(),
        axes,
        slices: opts.slices.clone(),
        middle: false,
    })
}

/// The name and the path of a `--curve`: `NAME=FILE`, or the file named by its folder.
fn curve_arg(arg: &str) -> (String, PathBuf) {
    match arg.split_once('=') {
        Some((name, file)) if !name.is_empty() => (name.to_string(), PathBuf::from(file)),
        _ => {
            let path = PathBuf::from(arg);
            let name = path
                .parent()
                .and_then(|p| p.file_name())
                .or_else(|| path.file_stem())
                .map_or("curve".into(), |n| n.to_string_lossy().into_owned());
            (name, path)
        }
    }
}

/// Runs `hybridc plot`.
pub fn plot(args: &ModelArgs, opts: &PlotArgs) -> Result<(), Failure> {
    let spec = spec(opts)?;
    let curves = opts
        .curves
        .iter()
        .map(|c| {
            let (name, path) = curve_arg(c);
            csv::curve(&path)
                .map(|points| (name, points))
                .map_err(Failure::Usage)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let trajectory_rows = std::cell::RefCell::new(None);
    let fits = |model: &hybridc_compiler::model::Model, ir: &hybridc_compiler::lower::KernelIr| {
        grid::check(ir, &spec)?;
        if let Some(path) = &opts.trajectory {
            let states: Vec<String> = model.states.iter().map(|s| s.name.clone()).collect();
            let rows = csv::trajectory(path, &states, &ir.layout.modes).map_err(Failure::Usage)?;
            *trajectory_rows.borrow_mut() = Some(rows);
        }
        Ok(())
    };
    let solved = solved::solve(args, opts.use_, &fits, opts.progress)?;
    let extras = Extras {
        trajectory: trajectory_rows.into_inner(),
        curves,
    };
    let figures = plot::figures(&solved.view(), &spec, &extras)?;
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| Failure::Io(format!("cannot create {}: {e}", opts.out.display())))?;
    let mut out = Out::new();
    for (stem, figure) in &figures {
        for path in write(figure, &opts.out, stem, opts.format)? {
            outln!(out, "wrote {}", path.display());
        }
    }
    out.print()?;
    match solved.unconverged {
        Some(m) => Err(Failure::Unconverged(m)),
        None => Ok(()),
    }
}

/// Writes one figure as `DIR/STEM.png` and (or) `DIR/STEM.svg`.
fn write(
    figure: &draw::Figure,
    dir: &Path,
    stem: &str,
    format: Format,
) -> Result<Vec<PathBuf>, Failure> {
    let mut paths = Vec::new();
    let fail =
        |path: &Path, e: String| Failure::Io(format!("cannot write {}: {e}", path.display()));
    if format != Format::Svg {
        let path = dir.join(format!("{stem}.png"));
        draw::png(figure, &path).map_err(|e| fail(&path, e))?;
        paths.push(path);
    }
    if format != Format::Png {
        let path = dir.join(format!("{stem}.svg"));
        let text = draw::svg(figure).map_err(|e| fail(&path, e))?;
        std::fs::write(&path, text).map_err(|e| fail(&path, e.to_string()))?;
        paths.push(path);
    }
    Ok(paths)
}
