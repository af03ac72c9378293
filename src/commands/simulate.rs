//! `hybridc simulate`: the computed policy rolled through the true continuous dynamics.

use crate::cli::{self, ModelArgs, UseArg, bounds};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::plot;
use crate::results::{self, fmt_value};
use hybridc_compiler::dynamics::eval_at;
use hybridc_compiler::model;
use hybridc_compiler::model::Value;
use hybridc_compiler::simulate::{Trajectory, simulate as roll};
use hybridc_runtime::{self as runtime, SolveOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Options of `hybridc simulate`.
#[derive(clap::Args, Clone)]
pub struct SimulateArgs {
    /// The start point: `x=1.5,v=0[,mode=NAME]` (every state variable; the mode may be left
    /// out when there is one).
    #[arg(long)]
    from: String,
    /// Most decisions (each of the discretization's time step), 1 to 1000000.
    #[arg(long, default_value_t = 10_000, value_parser = bounds::sim_steps, allow_negative_numbers = true)]
    steps: u64,
    /// Decision interval (default: the discretization's time step), in (0, 1e6].
    #[arg(long, value_parser = bounds::sim_dt, allow_negative_numbers = true)]
    dt: Option<f64>,
    /// Fine integration steps per decision, 1 to 10000.
    #[arg(long, default_value_t = 20, value_parser = bounds::fine, allow_negative_numbers = true)]
    fine: u32,
    /// What the planner may choose from (default: the model's `use` setting); with
    /// behaviors, a chosen behavior runs its law until its condition holds.
    #[arg(long = "use", value_enum)]
    use_: Option<UseArg>,
    /// Write trajectory.csv here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write a self-contained report.html here: the summary, the warnings, the trajectory
    /// over the value map and the policy (the figures of `hybridc plot`, inline SVG).
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    #[command(flatten)]
    progress: crate::progress::ProgressArgs,
}

/// Runs `hybridc simulate`: the summary on stdout, `trajectory.csv` under `--out`.
pub fn simulate(args: &ModelArgs, opts: &SimulateArgs) -> Result<(), Failure> {
    let (mut session, checked) = cli::open(args)?;
    let model = &checked.model;
    let (mode, x) = start_point(model, &opts.from)?;
    inside(model, mode, &x)?;
    let use_ = UseArg::or_model(opts.use_, model);
    let reporter = opts.progress.reporter();
    let ir = reporter.stage("lowering", || session.lower(model, use_))?;
    let kernel = reporter.stage("compilation", || session.compile(ir.clone()))?;
    let planning =
        reporter.stage_when(!ir.behaviors.is_empty(), "behavior macro models", || {
            results::planning_model(&kernel, &ir, model.solve.max_steps)
        })?;
    let planner: &dyn runtime::Model = match &planning {
        Some(m) => m,
        None => &kernel,
    };
    let options = SolveOptions {
        tolerance: model.solve.tolerance,
        max_iterations: model.solve.max_iterations,
        progress: reporter.solve_callback(),
        ..SolveOptions::default()
    };
    let solution = runtime::solve(planner, &options);
    reporter.close();
    let solution = solution.map_err(|e| Failure::Model(e.to_string()))?;
    let traj = roll(
        model,
        &ir,
        &solution.values,
        mode,
        x,
        opts.steps,
        opts.dt,
        opts.fine,
    )
    .map_err(|e| Failure::Model(format!("simulation failed: {e}")))?;
    let last = traj.rows.last().map(|r| r.event.as_str()).unwrap_or("end");
    let mut out = Out::new();
    outln!(out, "model        {} ({})", model.name, session.name());
    outln!(out, "rows         {} (ended by `{last}`)", traj.rows.len());
    outln!(
        out,
        "total cost   {} (simulated through the continuous dynamics)",
        fmt_value(traj.total)
    );
    outln!(
        out,
        "value        {} (the value function interpolated at the start)",
        fmt_value(traj.value_at_start)
    );
    if let Some(dir) = &opts.report {
        let existing = results::existing_states(&ir);
        let report = plot::report::Report {
            command: command_line(),
            summary: out.as_str().to_string(),
            warnings: Vec::new(),
            diagnostics: session.diagnostics_text(),
            view: plot::solved::View {
                name: &model.name,
                ir: &ir,
                use_,
                planner,
                values: &solution.values,
                policy: &solution.policy,
                existing: &existing,
                learned: false,
            },
            extras: plot::Extras {
                trajectory: Some(
                    traj.rows
                        .iter()
                        .map(|r| plot::csv::TrajectoryRow {
                            t: r.t,
                            mode: r.mode,
                            x: r.x.clone(),
                        })
                        .collect(),
                ),
                curves: Vec::new(),
            },
        };
        plot::report::write(dir, &report)?;
    }
    // The file is written even when the reader of stdout has gone.
    let printed = out.print();
    if let Some(dir) = &opts.out {
        write_trajectory(dir, model, &traj)
            .map_err(|e| Failure::Io(format!("cannot write {}: {e}", dir.display())))?;
    }
    printed
}

/// The command line as typed (for a report's heading).
fn command_line() -> String {
    let mut words = vec!["hybridc".to_string()];
    words.extend(std::env::args().skip(1));
    words.join(" ")
}

/// The mode and the point `--from` names: every state variable, and the mode unless there is
/// only one.
fn start_point(model: &model::Model, from: &str) -> Result<(usize, Vec<f64>), Failure> {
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
    let Some(mode) = mode else {
        return Err(Failure::Usage(
            "the model has several modes: add `mode=NAME` to --from".into(),
        ));
    };
    Ok((mode, x))
}

/// Refuses a start point outside the state box or outside its mode's invariant (exit 1): the
/// value function is not defined there, and a trajectory from it would report `NaN`.
fn inside(model: &model::Model, mode: usize, x: &[f64]) -> Result<(), Failure> {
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

fn mode_index(model: &model::Model, name: &str) -> Result<usize, Failure> {
    model.mode_index(name).ok_or_else(|| {
        let names: Vec<&str> = model.modes.iter().map(|m| m.name.as_str()).collect();
        Failure::Usage(format!(
            "no mode `{name}`; the modes are {}",
            names.join(", ")
        ))
    })
}

/// Writes `trajectory.csv` (`t,mode,<state>,<controls>,event,cost`) into `dir`.
fn write_trajectory(dir: &Path, model: &model::Model, traj: &Trajectory) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join("trajectory.csv"))?);
    let states: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
    let controls: Vec<&str> = model.controls.iter().map(|c| c.name.as_str()).collect();
    let mut header = vec!["t", "mode"];
    header.extend(&states);
    header.extend(&controls);
    header.extend(["event", "cost"]);
    writeln!(w, "{}", header.join(","))?;
    for r in &traj.rows {
        // Off-grid points of the continuous trajectory: values to the process's precision.
        let mut cells = vec![fmt_value(r.t), model.modes[r.mode].name.clone()];
        cells.extend(r.x.iter().map(|&v| fmt_value(v)));
        cells.extend(r.u.iter().map(|&v| fmt_value(v)));
        cells.push(r.event.clone());
        cells.push(fmt_value(r.cost));
        writeln!(w, "{}", cells.join(","))?;
    }
    w.flush()
}
