//! Certified bounds on the value of the *continuous* problem (`hybridc bound`).
//!
//! Input: a checked [`Model`] whose state variables are all real, with flows, and the
//! options ([`BoundOptions`]). Output: [`Bounds`]: at every grid point `x_i` (per mode), a
//! `lower` and an `upper` such that `lower <= V(x) <= upper` for every `x` of the grid
//! point's cell `[x_i - h/2, x_i + h/2]` (clipped to the box), where `V` is the optimal value
//! of the continuous hybrid problem the model states (first hitting of a target, the box and
//! the invariants as state constraints, autonomous jumps at their guards, controlled
//! switches, measurable controls with values in the controls' intervals), not of its grid
//! discretization.
//!
//! Method (an abstraction over cells, as symbolic controller synthesis tools build for
//! reachability, with costs): one step of length `dt` from a cell is enclosed by interval
//! arithmetic ([`enclose::tube`]: a Picard-Lindelof box of every trajectory, then the box of
//! the end points).
//! - The *optimistic* abstraction lets every control in the hull of the control set act
//!   and lets the best cell that the end box meets continue, with the running cost at its
//!   lowest over the tube; a target, jump or switch guard that the tube may meet can end or
//!   redirect the step at no cost before it. Its value, by value iteration from 0, is a lower
//!   bound at every iterate (each is the dynamic programming principle applied to a lower
//!   bound).
//! - The *pessimistic* abstraction applies one control level for the whole step (a sampled
//!   controller, which is admissible), requires the tube to stay in the box and the
//!   invariant, and takes the worst cell the end box meets, with the running cost at its
//!   highest; every outcome a point of the cell may be forced into (a target or jump guard
//!   that may hold) is included. Its value, by value iteration from `inf`, bounds from above
//!   the cost of the controller it defines, so `V`, at every iterate.
//!
//! Invariants: both bounds are sound at any sweep, so stopping at the iteration limit loses
//! only tightness; the assumptions are the ones [`enclose`] states (IEEE arithmetic, libm
//! within two ulps) and a locally Lipschitz flow. Supported: minimization with non-negative
//! running, jump, switch and terminal costs, `discount rate` or none, `constrained` and
//! `periodic` axes; anything else is refused with a message naming it ([`unsupported`]).

pub mod abstraction;
pub mod enclose;
mod iterate;

use crate::model::{Discount, Domain, Model, Sense};
use hybridc_ir::kernel::Boundary;

/// Options of a bound computation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundOptions {
    /// The step length; `None`: [`default_dt`].
    pub dt: Option<f64>,
    /// Sweeps stop when no value changed by more than this (relative); the bounds hold at
    /// any sweep.
    pub tolerance: f64,
    /// Most sweeps of each abstraction.
    pub max_sweeps: u64,
}

impl Default for BoundOptions {
    fn default() -> Self {
        BoundOptions {
            dt: None,
            tolerance: 1e-9,
            max_sweeps: 100_000,
        }
    }
}

/// One real axis of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The state variable's name.
    pub name: String,
    /// Low end of the interval.
    pub lo: f64,
    /// High end of the interval.
    pub hi: f64,
    /// Grid points.
    pub points: usize,
    /// Distance between neighbouring points.
    pub step: f64,
    /// Whether the axis wraps around (`periodic`: `hi` is `lo`).
    pub periodic: bool,
}

impl Axis {
    /// Grid point `i`.
    pub fn point(&self, i: usize) -> f64 {
        self.lo + self.step * i as f64
    }
}

/// The certified bounds at every grid point of every mode.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    /// The axes, in declaration order (the first varies slowest).
    pub axes: Vec<Axis>,
    /// The modes' names.
    pub modes: Vec<String>,
    /// Lower bounds, mode by mode, each mode's cells in row-major order.
    pub lower: Vec<f64>,
    /// Upper bounds, in the same order (`inf`: no controller was certified there).
    pub upper: Vec<f64>,
    /// The step length given, or (without `--dt`) the step of the fastest flow; elsewhere
    /// steps are longer, so that each crosses [`cells_per_step`] cells.
    pub dt: f64,
    /// Whether each grid point is a state of the model (its mode's invariant holds there and
    /// no `forbid` does); the others are `inf` in both bounds.
    pub exists: Vec<bool>,
    /// Sweeps of the optimistic and of the pessimistic abstraction.
    pub sweeps: (u64, u64),
    /// Whether each abstraction's iteration met the tolerance (else it stopped at the
    /// limit, and its bounds, still sound, are looser than its fixed point).
    pub converged: (bool, bool),
}

impl Bounds {
    /// Cells per mode.
    pub fn cells(&self) -> usize {
        self.axes.iter().map(|a| a.points).product()
    }
}

/// Computes the bounds, or says why the model is outside what this method supports.
pub fn bound(model: &Model, options: &BoundOptions) -> Result<Bounds, String> {
    unsupported(model)?;
    let axes = axes(model);
    let cells = cells_per_step(&axes);
    let dt = match options.dt {
        Some(dt) => dt,
        None => cells * default_dt(model, &axes),
    };
    if !(dt.is_finite() && dt > 0.0) {
        return Err(format!(
            "the step length {dt} is not a positive number: give `--dt`"
        ));
    }
    let step = match options.dt {
        Some(dt) => abstraction::Step::Fixed(dt),
        // The longest step: where the flow is 64 times slower than its fastest.
        None => abstraction::Step::Cells {
            cells,
            cap: 64.0 * dt,
        },
    };
    let abs = abstraction::build(model, &axes, step);
    let (mut lower, sweeps_lo, conv_lo) = iterate::lower(&abs, options);
    let (mut upper, sweeps_up, conv_up) = iterate::upper(&abs, options);
    // A cell's bounds cover its allowed points; a grid point that is not allowed is `inf`.
    for (i, ok) in abs.allowed_points.iter().enumerate() {
        if !ok {
            lower[i] = f64::INFINITY;
            upper[i] = f64::INFINITY;
        }
    }
    Ok(Bounds {
        axes,
        modes: model.modes.iter().map(|m| m.name.clone()).collect(),
        lower,
        upper,
        exists: abs.allowed_points.clone(),
        dt,
        sweeps: (sweeps_lo, sweeps_up),
        converged: (conv_lo, conv_up),
    })
}

/// Refuses what the method does not support, naming it.
pub fn unsupported(model: &Model) -> Result<(), String> {
    if model.sense == Sense::Maximize {
        return Err("`bound` bounds a cost to minimize; this model maximizes a reward".into());
    }
    if !model.has_flows() {
        return Err(
            "`bound` bounds the value of a continuous problem; this model has no flow: its grid is the problem, which `hybridc run --method interval_iteration` solves with bounds".into(),
        );
    }
    if let Discount::Factor(_) = model.discount {
        return Err(
            "`bound` supports `discount rate` (or none), not a per-step `discount FACTOR`".into(),
        );
    }
    for s in &model.states {
        match s.domain {
            Domain::Int { .. } => {
                return Err(format!(
                    "`bound` needs every state variable real; `{}` is an int",
                    s.name
                ));
            }
            Domain::Real {
                boundary: Boundary::Clamp,
                ..
            } => {
                return Err(format!(
                    "`bound` supports constrained and periodic axes; `{}` is `clamp`",
                    s.name
                ));
            }
            Domain::Real { .. } => {}
        }
    }
    for mode in &model.modes {
        if let Some(a) = mode.actions.first() {
            return Err(format!(
                "`bound` supports flows, jumps and switches; mode `{}` has the discrete action `{}`",
                mode.name, a.name
            ));
        }
    }
    abstraction::nonnegative_costs(model)
}

fn axes(model: &Model) -> Vec<Axis> {
    model
        .states
        .iter()
        .filter_map(|s| match s.domain {
            Domain::Real {
                lo,
                hi,
                points,
                boundary,
            } => {
                let periodic = boundary == Boundary::Periodic;
                let points = points as usize;
                let step = if periodic {
                    (hi - lo) / points as f64
                } else {
                    (hi - lo) / (points - 1) as f64
                };
                Some(Axis {
                    name: s.name.clone(),
                    lo,
                    hi,
                    points,
                    step,
                    periodic,
                })
            }
            Domain::Int { .. } => None,
        })
        .collect()
}

/// Cells the fastest variable crosses in one step (without `--dt`): `max(3, sqrt(points))`,
/// `points` the most of any axis. The gap between the bounds has two parts, one shrinking
/// with the step (sampled controls) and one growing like `h / dt` (a cell's width lost per
/// step), so the step must shrink more slowly than the cell: `dt ~ sqrt(h)` balances them.
pub fn cells_per_step(axes: &[Axis]) -> f64 {
    (axes.iter().map(|a| a.points).max().unwrap_or(2) as f64)
        .sqrt()
        .max(3.0)
}

/// The time the fastest flow of the model takes to cross one cell (over the whole box, every
/// control and mode); 0.1 where nothing moves.
pub fn default_dt(model: &Model, axes: &[Axis]) -> f64 {
    let speeds = abstraction::speeds(model, axes);
    let per_cell = axes
        .iter()
        .zip(&speeds)
        .filter(|(_, s)| **s > 0.0 && s.is_finite())
        .map(|(a, s)| a.step / s)
        .fold(f64::INFINITY, f64::min);
    if per_cell.is_finite() { per_cell } else { 0.1 }
}
