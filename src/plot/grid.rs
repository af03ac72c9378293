//! A two-dimensional view of a solved model: the cells of one mode over two state variables
//! (or one, for a one-variable model), every other variable held at a slice (`--slice th=0`).
//!
//! Input: a [`View`] of a solved model and the view's choices (mode, axes, slices). Output: a [`Grid`] of
//! [`Cell`]s with the coordinates as text and as numbers, and the policy's choice per cell.
//! Invariants: a slice names a state variable and a grid point of it exactly (an off-grid value
//! is refused with the nearest points); every variable that is not an axis has a slice (a
//! variable of one value needs none); cells are stored row by row from the lowest value of the
//! second axis up.

use super::solved::View;
use crate::failure::Failure;
use hybridc_compiler::lower::KernelIr;
use hybridc_ir::kernel::Axis;

/// What one state of the view holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// The state does not exist (forbidden, or outside its mode's invariant).
    Missing,
    /// The state exists but cannot reach a target under any policy: its value, `inf` or
    /// `-inf`.
    Infinite(f64),
    /// A target state, with its terminal value.
    Target(f64),
    /// A state with a finite value.
    Value(f64),
}

/// One axis of a view: which state variable, and its coordinates.
#[derive(Clone, Debug)]
pub struct ViewAxis {
    /// Its name.
    pub name: String,
    /// Each coordinate as the grid's decimal (`0.3`).
    pub labels: Vec<String>,
    /// Each coordinate's value.
    pub values: Vec<f64>,
}

/// The cells of one mode over one or two axes.
#[derive(Clone, Debug)]
pub struct Grid {
    /// The mode's name.
    pub mode_name: String,
    /// The first axis (columns of a table, the horizontal axis of a plot).
    pub x: ViewAxis,
    /// The second axis (rows, the vertical axis); `None` for a one-variable model.
    pub y: Option<ViewAxis>,
    /// The slices of the other variables, as `name=value` texts.
    pub slices: Vec<String>,
    /// Cells row by row: `cells[j * x.len + i]`, `j` from the lowest value of `y` up.
    pub cells: Vec<Cell>,
    /// The policy's choice (the planner's choice index) per cell, where there is one.
    pub choices: Vec<Option<u32>>,
}

impl Grid {
    /// Number of columns.
    pub fn width(&self) -> usize {
        self.x.values.len()
    }

    /// Number of rows (1 for a one-variable view).
    pub fn height(&self) -> usize {
        self.y.as_ref().map_or(1, |y| y.values.len())
    }
}

/// The choices of a view.
#[derive(Clone, Debug, Default)]
pub struct ViewSpec {
    /// The mode (by name); needed when the model has several.
    pub mode: Option<String>,
    /// The two axes (state variable names); default the first two state variables.
    pub axes: Option<(String, Option<String>)>,
    /// `NAME=VALUE` slices of the other variables.
    pub slices: Vec<String>,
    /// Whether a variable without a slice is held at its middle grid point (the report)
    /// rather than refused.
    pub middle: bool,
}

/// The mode a view shows among `modes`: the one named, or the only one.
pub fn mode_index(modes: &[String], mode: Option<&str>) -> Result<usize, Failure> {
    match mode {
        Some(name) => modes.iter().position(|m| m == name).ok_or_else(|| {
            Failure::Usage(format!(
                "no mode `{name}`; the modes are {}",
                modes.join(", ")
            ))
        }),
        None if modes.len() == 1 => Ok(0),
        None => Err(Failure::Usage(format!(
            "the model has {} modes ({}): name one with --mode",
            modes.len(),
            modes.join(", ")
        ))),
    }
}

fn axis_index(ir: &KernelIr, name: &str, what: &str) -> Result<usize, Failure> {
    let axes = &ir.layout.axes;
    axes.iter().position(|a| a.name == name).ok_or_else(|| {
        let names: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
        Failure::Usage(format!(
            "{what}: `{name}` is not a state variable; the state variables are {}",
            names.join(", ")
        ))
    })
}

/// The value of coordinate `v` of an axis (a real axis holds grid indices).
pub fn coordinate_value(a: &Axis, v: i64) -> f64 {
    match &a.real {
        Some(r) => r.lo + r.step * v as f64,
        None => v as f64,
    }
}

/// The coordinate of `value` on the axis, or the reason it has none.
fn grid_coordinate(a: &Axis, value: f64) -> Result<i64, String> {
    let last = a.lo + a.count as i64 - 1;
    let pos = match &a.real {
        Some(r) => (value - r.lo) / r.step,
        None => value - a.lo as f64,
    };
    let nearest = pos.round();
    let on_grid = (pos - nearest).abs() <= 1e-6;
    let inside = nearest >= 0.0 && nearest <= (a.count - 1) as f64;
    if on_grid && inside {
        return Ok(a.lo + nearest as i64);
    }
    if !inside || pos < -0.5 || pos > a.count as f64 - 0.5 {
        return Err(format!(
            "outside the grid of `{}`, which runs from {} to {}",
            a.name,
            a.show(a.lo),
            a.show(last)
        ));
    }
    let below = a.lo + pos.floor().max(0.0) as i64;
    let above = (below + 1).min(last);
    Err(format!(
        "not a grid point of `{}`; the nearest are {} and {}",
        a.name,
        a.show(below),
        a.show(above)
    ))
}

/// The coordinate of every state variable that is not an axis, from the slices.
fn slice_coordinates(
    ir: &KernelIr,
    axes: &[usize],
    slices: &[String],
    middle: bool,
) -> Result<Vec<Option<i64>>, Failure> {
    let layout = &ir.layout;
    let mut fixed: Vec<Option<i64>> = vec![None; layout.axes.len()];
    for s in slices {
        let Some((name, value)) = s.split_once('=') else {
            return Err(Failure::Usage(format!(
                "--slice expects NAME=VALUE, got `{s}`"
            )));
        };
        let i = axis_index(ir, name.trim(), "--slice")?;
        if axes.contains(&i) {
            return Err(Failure::Usage(format!(
                "--slice {s}: `{}` is an axis of the view, not a slice",
                name.trim()
            )));
        }
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| Failure::Usage(format!("--slice {s}: `{value}` is not a number")))?;
        let c = grid_coordinate(&layout.axes[i], v)
            .map_err(|why| Failure::Usage(format!("--slice {s}: {why}")))?;
        fixed[i] = Some(c);
    }
    for (i, a) in layout.axes.iter().enumerate() {
        if !axes.contains(&i) && fixed[i].is_none() {
            if a.count == 1 || middle {
                fixed[i] = Some(a.lo + (a.count as i64 - 1) / 2);
            } else {
                return Err(Failure::Usage(format!(
                    "the view shows {}; give the other state variable `{}` a value with --slice {}=VALUE ({} to {})",
                    axes.iter()
                        .map(|k| layout.axes[*k].name.as_str())
                        .collect::<Vec<_>>()
                        .join(" and "),
                    a.name,
                    a.name,
                    a.show(a.lo),
                    a.show(a.lo + a.count as i64 - 1)
                )));
            }
        }
    }
    Ok(fixed)
}

fn view_axis(ir: &KernelIr, var: usize) -> ViewAxis {
    let a = &ir.layout.axes[var];
    let coords = a.lo..a.lo + a.count as i64;
    ViewAxis {
        name: a.name.clone(),
        labels: coords.clone().map(|v| a.show(v)).collect(),
        values: coords.map(|v| coordinate_value(a, v)).collect(),
    }
}

/// The axes of a view: those named, else the first two state variables (one when there is one).
fn axes_of(ir: &KernelIr, spec: &ViewSpec) -> Result<(usize, Option<usize>), Failure> {
    match &spec.axes {
        Some((x, y)) => {
            let xi = axis_index(ir, x, "--axes")?;
            let yi = y
                .as_deref()
                .map(|y| axis_index(ir, y, "--axes"))
                .transpose()?;
            if yi == Some(xi) {
                return Err(Failure::Usage(format!(
                    "--axes names `{x}` twice: give two different state variables"
                )));
            }
            Ok((xi, yi))
        }
        None => Ok((0, (ir.layout.axes.len() > 1).then_some(1))),
    }
}

/// Checks the view's axes and slices against the layout (before a solve).
pub fn check(ir: &KernelIr, spec: &ViewSpec) -> Result<(), Failure> {
    if let Some(m) = &spec.mode {
        mode_index(&ir.layout.modes, Some(m))?;
    }
    let (xi, yi) = axes_of(ir, spec)?;
    let axes: Vec<usize> = std::iter::once(xi).chain(yi).collect();
    slice_coordinates(ir, &axes, &spec.slices, spec.middle).map(|_| ())
}

/// Most cells of one view: a larger grid is refused (a plot or table of it would not be read).
pub const MAX_CELLS: u64 = 1 << 22;

/// The grid of a view of the solved model.
pub fn grid(view: &View, spec: &ViewSpec) -> Result<Grid, Failure> {
    let ir = &view.ir;
    let mode = mode_index(&ir.layout.modes, spec.mode.as_deref())?;
    let (xi, yi) = axes_of(ir, spec)?;
    let axes: Vec<usize> = std::iter::once(xi).chain(yi).collect();
    let fixed = slice_coordinates(ir, &axes, &spec.slices, spec.middle)?;
    let layout = &ir.layout;
    let x = view_axis(ir, xi);
    let y = yi.map(|k| view_axis(ir, k));
    let (w, h) = (x.values.len(), y.as_ref().map_or(1, |y| y.values.len()));
    if (w as u64).saturating_mul(h as u64) > MAX_CELLS {
        return Err(Failure::Usage(format!(
            "the view has {w} x {h} cells, more than {MAX_CELLS}: choose a coarser grid with --grid"
        )));
    }
    let mut coords: Vec<i64> = fixed.iter().map(|c| c.unwrap_or(0)).collect();
    let (mut cells, mut choices) = (Vec::new(), Vec::new());
    for j in 0..h {
        for i in 0..w {
            coords[xi] = layout.axes[xi].lo + i as i64;
            if let Some(yk) = yi {
                coords[yk] = layout.axes[yk].lo + j as i64;
            }
            // Every coordinate is inside its axis, so the state exists in the index space.
            let s = layout.encode(mode, &coords).unwrap_or(0) as usize;
            cells.push(cell(view, s));
            choices.push(match view.policy[s] {
                hybridc_runtime::NO_CHOICE => None,
                c => Some(c),
            });
        }
    }
    let slices = fixed
        .iter()
        .enumerate()
        .filter(|(k, _)| !axes.contains(k))
        .filter_map(|(k, c)| {
            let a = &layout.axes[k];
            c.map(|c| format!("{}={}", a.name, a.show(c)))
        })
        .collect();
    Ok(Grid {
        mode_name: layout.modes[mode].clone(),
        x,
        y,
        slices,
        cells,
        choices,
    })
}

fn cell(view: &View, s: usize) -> Cell {
    if view.existing.binary_search(&s).is_err() {
        return Cell::Missing;
    }
    let v = view.values[s];
    if view.is_target(s) {
        Cell::Target(v)
    } else if v.is_finite() {
        Cell::Value(v)
    } else {
        Cell::Infinite(v)
    }
}
