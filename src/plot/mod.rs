//! Views of a solved model for people: the seed's tables (`hybridc table`), plots (`hybridc
//! plot`) and the HTML report (`--report`).
//!
//! Input: the model arguments (a model solved as `run` solves it: [`solved`]), the view's
//! choices (mode, axes, slices: [`grid`]), trajectories and learning curves ([`csv`]). Output:
//! text tables ([`table`]), figures ([`figures`](mod@figures)) drawn as PNG and SVG ([`draw`]),
//! the HTML report ([`report`]).
//! Invariant: every view reads one [`grid::Grid`], so a table and a plot of the same view show
//! the same cells.

pub mod colours;
pub mod csv;
pub mod draw;
pub mod figures;
pub mod grid;
pub mod report;
pub mod solved;
pub mod table;

use crate::failure::Failure;
use draw::Figure;
use grid::{Grid, ViewSpec};
use solved::View;

/// What to draw beside the value and the policy.
#[derive(Default)]
pub struct Extras {
    /// A trajectory (`simulate --out`'s `trajectory.csv`).
    pub trajectory: Option<Vec<csv::TrajectoryRow>>,
    /// Learning curves, each with its name.
    pub curves: Vec<(String, Vec<(f64, f64)>)>,
}

/// The figures of the solved model, each with its file stem: per mode (or only the mode the
/// spec names) `value_MODE` and `policy_MODE` (`value` and `policy` for a model of one mode; a
/// one-variable model has one `value` and one `policy` over all its modes), `trajectory` for a
/// one-variable model's trajectory (a two-axis one is drawn over the value maps), `curve`.
pub fn figures(
    view: &View,
    spec: &ViewSpec,
    extras: &Extras,
) -> Result<Vec<(String, Figure)>, Failure> {
    let modes: Vec<String> = match &spec.mode {
        Some(m) => vec![m.clone()],
        None => view.ir.layout.modes.clone(),
    };
    let grids = modes
        .iter()
        .map(|m| {
            let spec = ViewSpec {
                mode: Some(m.clone()),
                ..spec.clone()
            };
            grid::grid(view, &spec)
        })
        .collect::<Result<Vec<Grid>, Failure>>()?;
    let mut out = Vec::new();
    if grids[0].y.is_none() {
        out.push(("value".to_string(), figures::value_lines(view, &grids)));
        out.push(("policy".to_string(), figures::policy_rows(view, &grids)));
        if let Some(rows) = &extras.trajectory {
            let var = grids[0].x.name.clone();
            let k = view
                .ir
                .layout
                .axes
                .iter()
                .position(|a| a.name == var)
                .unwrap_or(0);
            let points: Vec<(f64, usize, f64)> =
                rows.iter().map(|r| (r.t, r.mode, r.x[k])).collect();
            out.push((
                "trajectory".to_string(),
                figures::trajectory_over_time(view, &var, &points),
            ));
        }
    } else {
        let one = view.ir.layout.modes.len() == 1;
        for g in &grids {
            let suffix = if one {
                String::new()
            } else {
                format!("_{}", g.mode_name)
            };
            let path = extras
                .trajectory
                .as_ref()
                .map(|rows| trajectory_path(view, g, rows))
                .unwrap_or_default();
            out.push((format!("value{suffix}"), figures::value_map(view, g, path)));
            out.push((format!("policy{suffix}"), figures::policy_map(view, g)));
        }
    }
    if !extras.curves.is_empty() {
        out.push(("curve".to_string(), figures::curves(&extras.curves)));
    }
    Ok(out)
}

/// The pieces of a trajectory in the grid's mode, projected on its two axes.
fn trajectory_path(view: &View, g: &Grid, rows: &[csv::TrajectoryRow]) -> Vec<Vec<(f64, f64)>> {
    let axes = &view.ir.layout.axes;
    let k = |name: &str| axes.iter().position(|a| a.name == name).unwrap_or(0);
    let (xk, yk) = (
        k(&g.x.name),
        k(g.y.as_ref().map_or("", |y| y.name.as_str())),
    );
    let mode = view
        .ir
        .layout
        .modes
        .iter()
        .position(|m| *m == g.mode_name)
        .unwrap_or(0);
    let mut pieces: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for r in rows {
        if r.mode == mode {
            pieces
                .last_mut()
                .expect("one piece")
                .push((r.x[xk], r.x[yk]));
        } else if pieces.last().is_some_and(|p| !p.is_empty()) {
            pieces.push(Vec::new());
        }
    }
    pieces.retain(|p| !p.is_empty());
    pieces
}
