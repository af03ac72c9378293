//! `hybridc simulate`: the computed policy rolled through the true continuous dynamics.

use crate::cli::{self, ModelArgs, UseArg, bounds};
use crate::failure::Failure;
use crate::output::{Out, outln};
use crate::plot;
use crate::results::{self, fmt_value};
use hybridc_compiler::simulate::simulate as roll;
use hybridc_runtime::{self as runtime, SolveOptions};
use std::path::PathBuf;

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
    if let Some(dir) = &opts.out {
        crate::output::writable_dir(dir)?;
    }
    let model = &checked.model;
    let (mode, x) = cli::start_point(model, &opts.from)?;
    let Some(mode) = mode else {
        return Err(Failure::Usage(
            "the model has several modes: add `mode=NAME` to --from".into(),
        ));
    };
    cli::inside(model, mode, &x)?;
    let use_ = UseArg::or_model(opts.use_, model);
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
    reporter.close();
    let solution = solution.map_err(|e| Failure::Model(e.to_string()))?;
    let traj = roll(
        model,
        ir,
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
        let existing = results::existing_states(ir);
        let report = plot::report::Report {
            command: command_line(),
            summary: out.as_str().to_string(),
            warnings: Vec::new(),
            diagnostics: session.diagnostics_text(),
            view: plot::solved::View {
                name: &model.name,
                ir,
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
        results::write_trajectory(dir, model, &traj.rows)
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
