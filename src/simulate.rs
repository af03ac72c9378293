//! `hybridc simulate`: the computed policy rolled through the true continuous dynamics.

use crate::cli::{ModelArgs, front};
use crate::run::{fmt_value, lower};
use hybridc_compiler::model::Use;
use hybridc_compiler::simulate::simulate;
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{self as runtime, SolveOptions};
use std::io::Write;
use std::path::PathBuf;

/// Options of `hybridc simulate`.
#[derive(clap::Args, Clone)]
pub struct SimulateArgs {
    /// The start point: `x=1.5,v=0[,mode=NAME]` (every state variable; the mode may be left
    /// out when there is one).
    #[arg(long)]
    from: String,
    /// Most decisions (each of the discretization's time step).
    #[arg(long, default_value_t = 10_000)]
    steps: u64,
    /// Decision interval (default: the discretization's time step).
    #[arg(long)]
    dt: Option<f64>,
    /// Fine integration steps per decision.
    #[arg(long, default_value_t = 20)]
    fine: u32,
    /// Write trajectory.csv here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `hybridc simulate`; returns the exit code.
pub fn run(args: &ModelArgs, opts: &SimulateArgs) -> i32 {
    let (loaded, f) = match front(args) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let Some(model) = f.model.clone() else {
        return 1;
    };
    // The start point.
    let mut x = vec![f64::NAN; model.states.len()];
    let mut mode = if model.modes.len() == 1 {
        Some(0)
    } else {
        None
    };
    for part in opts
        .from
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
    {
        let Some((name, value)) = part.split_once('=') else {
            eprintln!("error: --from expects NAME=VALUE pairs, got `{part}`");
            return 2;
        };
        let (name, value) = (name.trim(), value.trim());
        if name == "mode" {
            match model.mode_index(value) {
                Some(m) => mode = Some(m),
                None => {
                    let names: Vec<&str> = model.modes.iter().map(|m| m.name.as_str()).collect();
                    eprintln!(
                        "error: no mode `{value}`; the modes are {}",
                        names.join(", ")
                    );
                    return 2;
                }
            }
            continue;
        }
        let Some(i) = model.states.iter().position(|s| s.name == name) else {
            eprintln!("error: `{name}` is not a state variable of {}", model.name);
            return 2;
        };
        match value.parse::<f64>() {
            Ok(v) if v.is_finite() => x[i] = v,
            _ => {
                eprintln!("error: `{value}` is not a number (in `{part}`)");
                return 2;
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
        eprintln!(
            "error: --from must give every state variable; missing: {}",
            missing.join(", ")
        );
        return 2;
    }
    let Some(mode) = mode else {
        eprintln!("error: the model has several modes: add `mode=NAME` to --from");
        return 2;
    };
    let ir = match lower(&model, Use::Actions, &loaded) {
        Ok(ir) => ir,
        Err(code) => return code,
    };
    let kernel = match CompiledKernel::compile(ir.clone()) {
        Ok(k) => k,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let options = SolveOptions {
        tolerance: model.solve.tolerance,
        max_iterations: model.solve.max_iterations,
        ..SolveOptions::default()
    };
    let solution = match runtime::solve(&kernel, &options) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let traj = match simulate(
        &model,
        &ir,
        &solution.values,
        mode,
        x,
        opts.steps,
        opts.dt,
        opts.fine,
    ) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: simulation failed: {e}");
            return 1;
        }
    };
    let last = traj.rows.last().map(|r| r.event.as_str()).unwrap_or("end");
    println!("model        {} ({})", model.name, loaded.name);
    println!("rows         {} (ended by `{last}`)", traj.rows.len());
    println!(
        "total cost   {} (simulated through the continuous dynamics)",
        fmt_value(traj.total)
    );
    println!(
        "value        {} (the value function interpolated at the start)",
        fmt_value(traj.value_at_start)
    );
    if let Some(dir) = &opts.out {
        let written = std::fs::create_dir_all(dir).and_then(|()| {
            let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join("trajectory.csv"))?);
            let states: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
            let controls: Vec<&str> = model.controls.iter().map(|c| c.name.as_str()).collect();
            let mut header = vec!["t", "mode"];
            header.extend(&states);
            header.extend(&controls);
            header.extend(["event", "cost"]);
            writeln!(w, "{}", header.join(","))?;
            for r in &traj.rows {
                let mut cells = vec![format!("{}", r.t), model.modes[r.mode].name.clone()];
                cells.extend(r.x.iter().map(|v| format!("{v}")));
                cells.extend(r.u.iter().map(|v| format!("{v}")));
                cells.push(r.event.clone());
                cells.push(format!("{}", r.cost));
                writeln!(w, "{}", cells.join(","))?;
            }
            w.flush()
        });
        if let Err(e) = written {
            eprintln!("error: cannot write {}: {e}", dir.display());
            return 2;
        }
    }
    0
}
