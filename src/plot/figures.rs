//! The figures of a solved model, built from its [`Grid`]s: per mode a value heatmap with a
//! colour bar and a policy map with a legend naming the choices (for a one-variable model, the
//! value of every mode as lines and the policy with the modes as rows), a trajectory over the
//! value map, learning curves.
//!
//! Input: a [`View`] of a solved model, grids of it, trajectories and curves read from CSV. Output:
//! [`Figure`]s for [`super::draw`]. Invariants: a value cell's colour is its place between the
//! least and the greatest finite value of the figure; an infinite value is
//! [`colours::INFINITE`], a grid point that is not a state [`colours::MISSING`], each named in
//! the legend when the figure has one; a policy map gives each choice name one colour, the same
//! in every map of the model, and its legend lists the names present in the order of the
//! planner's choice indices.

use super::colours;
use super::draw::{Band, Chart, Entry, Figure, Line, Raster, Rgb, Side};
use super::grid::{Cell, Grid};
use super::solved::View;
use crate::results::fmt_value;

/// The legend's name of the infinite cells, with their value (`inf` or `-inf`).
fn infinite_entry(v: f64) -> Entry {
    Entry {
        colour: colours::INFINITE,
        name: format!("{}: no target reachable", fmt_value(v)),
    }
}

fn missing_entry() -> Entry {
    Entry {
        colour: colours::MISSING,
        name: "not a state".into(),
    }
}

/// The title of a figure of `what` in `grid`'s mode and slices.
fn title(view: &View, what: &str, grid: &Grid) -> String {
    let mut t = format!("{}: {what}", view.name);
    if view.ir.layout.modes.len() > 1 {
        t.push_str(&format!(", mode {}", grid.mode_name));
    }
    if !grid.slices.is_empty() {
        t.push_str(&format!(" at {}", grid.slices.join(", ")));
    }
    t
}

/// Whether each axis of the grid is an int variable.
fn integer_axes(view: &View, grid: &Grid) -> (bool, bool) {
    let axes = &view.ir.layout.axes;
    let int = |name: &str| axes.iter().any(|a| a.name == name && a.real.is_none());
    (
        int(&grid.x.name),
        grid.y.as_ref().is_some_and(|y| int(&y.name)),
    )
}

/// The least and the greatest finite value (targets included) of the cells.
fn value_range<'a>(cells: impl Iterator<Item = &'a Cell>) -> Option<(f64, f64)> {
    cells
        .filter_map(|c| match c {
            Cell::Value(v) | Cell::Target(v) if v.is_finite() => Some(*v),
            _ => None,
        })
        .fold(None, |r, v| match r {
            None => Some((v, v)),
            Some((lo, hi)) => Some((f64::min(lo, v), f64::max(hi, v))),
        })
}

/// The value heatmap of a two-axis grid, with `path` drawn over it.
pub fn value_map(view: &View, grid: &Grid, path: Vec<Vec<(f64, f64)>>) -> Figure {
    let (lo, hi) = value_range(grid.cells.iter()).unwrap_or((0.0, 1.0));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut infinite = None;
    let mut missing = false;
    let cells = grid
        .cells
        .iter()
        .map(|c| match c {
            Cell::Value(v) | Cell::Target(v) => colours::value((v - lo) / span),
            Cell::Infinite(v) => {
                infinite = Some(*v);
                colours::INFINITE
            }
            Cell::Missing => {
                missing = true;
                colours::MISSING
            }
        })
        .collect();
    let mut extra: Vec<Entry> = infinite.map(infinite_entry).into_iter().collect();
    if missing {
        extra.push(missing_entry());
    }
    let y = grid.y.as_ref().expect("a value map has two axes");
    let labels = grid
        .cells
        .iter()
        .map(|c| match c {
            Cell::Value(v) | Cell::Target(v) | Cell::Infinite(v) => fmt_value(*v),
            Cell::Missing => String::new(),
        })
        .collect();
    Figure::Raster(Raster {
        title: title(
            view,
            &format!("{} (use {})", view.value_word(), view.use_.name()),
            grid,
        ),
        x_name: grid.x.name.clone(),
        xs: grid.x.values.clone(),
        y_name: y.name.clone(),
        ys: y.values.clone(),
        y_labels: None,
        integer: integer_axes(view, grid),
        cells,
        labels: Some(labels),
        side: Side::ColourBar {
            lo,
            hi,
            label: "value".into(),
            extra,
        },
        path,
    })
}

/// The names of the planner's choices, each once, in the order of the choice indices: a
/// name's place is its colour in every policy map of the model (`u=1` has one colour in every
/// mode).
fn choice_names(view: &View) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for c in 0..view.planner.num_choices() as u32 {
        let name = view.planner.choice_name(c);
        if !names.contains(&name) {
            names.push(name);
        }
    }
    names
}

/// The colour of one cell of a policy map, noting in `marks` (target, infinite value, missing
/// state) what the legend must name.
fn policy_colour(cell: Cell, rank: Option<usize>, marks: &mut (bool, Option<f64>, bool)) -> Rgb {
    match (cell, rank) {
        (Cell::Value(_), Some(k)) => colours::category(k),
        (Cell::Target(_), _) => {
            marks.0 = true;
            colours::TARGET
        }
        (Cell::Infinite(v), _) | (Cell::Value(v), None) => {
            marks.1 = Some(v);
            colours::INFINITE
        }
        (Cell::Missing, _) => {
            marks.2 = true;
            colours::MISSING
        }
    }
}

/// The colours of the policy's choices in `grids` and the legend: the choices present, in the
/// order of [`choice_names`], then the marks of targets, infinite values and missing states
/// where present.
fn policy_cells(view: &View, grids: &[&Grid]) -> (Vec<Vec<Rgb>>, Vec<Entry>) {
    let names = choice_names(view);
    let rank = |ch: u32| {
        let name = view.planner.choice_name(ch);
        names.iter().position(|n| *n == name).unwrap_or(0)
    };
    let mut present = vec![false; names.len()];
    let mut marks = (false, None, false);
    let cells = grids
        .iter()
        .map(|g| {
            g.cells
                .iter()
                .zip(&g.choices)
                .map(|(c, ch)| {
                    let k = ch.map(rank);
                    if let (Cell::Value(_), Some(k)) = (c, k) {
                        present[k] = true;
                    }
                    policy_colour(*c, k, &mut marks)
                })
                .collect()
        })
        .collect();
    let mut legend: Vec<Entry> = names
        .into_iter()
        .enumerate()
        .filter(|(k, _)| present[*k])
        .map(|(k, name)| Entry {
            colour: colours::category(k),
            name,
        })
        .collect();
    if marks.0 {
        legend.push(Entry {
            colour: colours::TARGET,
            name: "target".into(),
        });
    }
    legend.extend(marks.1.map(infinite_entry));
    if marks.2 {
        legend.push(missing_entry());
    }
    (cells, legend)
}

/// The policy map of a two-axis grid.
pub fn policy_map(view: &View, grid: &Grid) -> Figure {
    let (mut cells, legend) = policy_cells(view, &[grid]);
    let y = grid.y.as_ref().expect("a policy map has two axes");
    Figure::Raster(Raster {
        title: title(
            view,
            &format!("{} (use {})", view.policy_word(), view.use_.name()),
            grid,
        ),
        x_name: grid.x.name.clone(),
        xs: grid.x.values.clone(),
        y_name: y.name.clone(),
        ys: y.values.clone(),
        y_labels: None,
        integer: integer_axes(view, grid),
        cells: cells.remove(0),
        labels: None,
        side: Side::Legend(legend),
        path: Vec::new(),
    })
}

/// The policy of a one-variable model: one row per mode (one grid per mode, in mode order).
pub fn policy_rows(view: &View, grids: &[Grid]) -> Figure {
    let refs: Vec<&Grid> = grids.iter().collect();
    let (cells, legend) = policy_cells(view, &refs);
    let x = &grids[0].x;
    Figure::Raster(Raster {
        title: format!(
            "{}: {} (use {})",
            view.name,
            view.policy_word(),
            view.use_.name()
        ),
        x_name: x.name.clone(),
        xs: x.values.clone(),
        y_name: "mode".into(),
        ys: (0..grids.len()).map(|k| k as f64).collect(),
        y_labels: Some(grids.iter().map(|g| g.mode_name.clone()).collect()),
        integer: (integer_axes(view, &grids[0]).0, true),
        cells: cells.concat(),
        labels: None,
        side: Side::Legend(legend),
        path: Vec::new(),
    })
}

/// Splits points at the non-finite values into the pieces of a line.
fn pieces(points: impl Iterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (x, y) in points {
        match y {
            Some(y) => out.last_mut().expect("one piece at least").push((x, y)),
            None if out.last().is_some_and(|p| !p.is_empty()) => out.push(Vec::new()),
            None => {}
        }
    }
    out.retain(|p| !p.is_empty());
    out
}

/// The value of a one-variable model: one line per mode; infinite values marked on the axis.
pub fn value_lines(view: &View, grids: &[Grid]) -> Figure {
    let mut marks = Vec::new();
    let lines = grids
        .iter()
        .enumerate()
        .map(|(m, g)| {
            for (x, c) in g.x.values.iter().zip(&g.cells) {
                if let Cell::Infinite(v) = c {
                    marks.push((*x, infinite_entry(*v)));
                }
            }
            let points = g.x.values.iter().zip(&g.cells).map(|(x, c)| match c {
                Cell::Value(v) | Cell::Target(v) => (*x, Some(*v)),
                _ => (*x, None),
            });
            Line {
                name: format!("mode {}", g.mode_name),
                colour: colours::category(m),
                pieces: pieces(points),
            }
        })
        .collect();
    Figure::Chart(Chart {
        title: format!(
            "{}: {} (use {})",
            view.name,
            view.value_word(),
            view.use_.name()
        ),
        x_name: grids[0].x.name.clone(),
        x_integer: integer_axes(view, &grids[0]).0,
        y_name: "value".into(),
        log_y: false,
        lines,
        bands: Vec::new(),
        marks,
    })
}

/// A trajectory of a one-variable model: the variable over time, one colour per mode.
pub fn trajectory_over_time(view: &View, var: &str, rows: &[(f64, usize, f64)]) -> Figure {
    let modes = &view.ir.layout.modes;
    let mut lines: Vec<Line> = Vec::new();
    let mut k = 0;
    while k < rows.len() {
        let mode = rows[k].1;
        let mut piece = Vec::new();
        // A piece runs through the rows of one mode; it ends at the first row of the next.
        while k < rows.len() && rows[k].1 == mode {
            piece.push((rows[k].0, rows[k].2));
            k += 1;
        }
        let name = format!("mode {}", modes[mode]);
        match lines.iter_mut().find(|l| l.name == name) {
            Some(l) => l.pieces.push(piece),
            None => lines.push(Line {
                name,
                colour: colours::category(mode),
                pieces: vec![piece],
            }),
        }
    }
    Figure::Chart(Chart {
        title: format!("{}: trajectory", view.name),
        x_name: "t".into(),
        x_integer: false,
        y_name: var.into(),
        log_y: false,
        lines,
        bands: Vec::new(),
        marks: Vec::new(),
    })
}

/// Learning curves: each curve's rms error against the episode (a logarithmic axis when every
/// error is positive and they span more than a factor of 20).
pub fn curves(curves: &[(String, Vec<(f64, f64)>)]) -> Figure {
    let errors = || {
        curves
            .iter()
            .flat_map(|c| &c.1)
            .map(|p| p.1)
            .filter(|e| e.is_finite())
    };
    let (lo, hi) = errors().fold((f64::INFINITY, 0.0f64), |(lo, hi), e| {
        (lo.min(e), hi.max(e))
    });
    let log_y = lo > 0.0 && hi / lo > 20.0;
    let lines = curves
        .iter()
        .enumerate()
        .map(|(k, (name, points))| Line {
            name: name.clone(),
            colour: colours::category(k),
            pieces: pieces(
                points
                    .iter()
                    .map(|(x, y)| (*x, y.is_finite().then_some(*y))),
            ),
        })
        .collect();
    Figure::Chart(Chart {
        title: "learning curve".into(),
        x_name: "episode".into(),
        x_integer: true,
        y_name: "rms error (relative to the planner's values)".into(),
        log_y,
        lines,
        bands: Vec::new(),
        marks: Vec::new(),
    })
}

/// The smallest error a comparison figure draws: smaller errors (an exact 0 included) sit on
/// this floor of its logarithmic axis.
pub const COMPARE_FLOOR: f64 = 1e-6;

/// One choice set's curve of a comparison: its name and, per measured episode, `(episode,
/// mean, low, high)` of the error over the seeds.
pub type SpreadCurve = (String, Vec<(f64, f64, f64, f64)>);

/// Figure 3 of the seed: each choice set's error against the optimal values over the
/// episodes, the mean over the seeds as a line and the band from the least to the greatest
/// seed, on a logarithmic axis whose floor is [`COMPARE_FLOOR`] (the title says so).
pub fn compare_curves(title: &str, curves: &[SpreadCurve]) -> Figure {
    let floor = |v: f64| v.max(COMPARE_FLOOR);
    let mut lines = Vec::new();
    let mut bands = Vec::new();
    for (k, (name, points)) in curves.iter().enumerate() {
        let colour = colours::category(k);
        lines.push(Line {
            name: name.clone(),
            colour,
            pieces: vec![points.iter().map(|p| (p.0, floor(p.1))).collect()],
        });
        bands.push(Band {
            colour,
            points: points
                .iter()
                .map(|p| (p.0, floor(p.2), floor(p.3)))
                .collect(),
        });
    }
    Figure::Chart(Chart {
        title: title.into(),
        x_name: "episode".into(),
        x_integer: true,
        y_name: "rms relative error vs the optimal values".into(),
        log_y: true,
        lines,
        bands,
        marks: Vec::new(),
    })
}
