//! Lowering: the checked model to the kernel IR — a state-space layout plus, per choice, the
//! guard, cost, discount and branches that the Bellman kernels evaluate.
//!
//! Input: a checked [`Model`]. Output: a [`KernelIr`], or a [`LowerError`] for a model that this
//! version cannot discretize yet (said plainly, never approximated silently); [`warnings`]
//! about a lowered model as diagnostics.
//! Invariants: state index = mode * per_mode + mixed-radix index of the variables, the last
//! variable varying fastest; every model expression (value space) enters the IR through
//! [`grid::at_point`], which replaces each variable by its value over grid coordinates (a
//! real variable's coordinate is its grid index); `choices` are grouped by mode (each mode's
//! actions in declaration order, then its flow steps — one per control combination and
//! sequence of jumps at the step's end — then its switches, then, in a mode without a flow,
//! its urgent jumps); the flow steps of `hold` behaviors follow in `behavior_steps`, with ids
//! after every choice's; every branch's `updates` gives the new coordinate of every variable
//! (unchanged ones read themselves); a branch leaving a variable's range or landing in a
//! state that does not exist (forbidden, outside the invariant) is blocked and stays put.
//!
//! One file per construct: `actions`, `flows` (flow steps, control levels, `dt`), `jumps`
//! (sequences of autonomous jumps, urgent jumps), `switches` (and destination sets),
//! `behaviors`; `exprs` holds the grid expressions they share (start sets, intervals, small
//! powers) and `warnings` the diagnostics about a lowered model ([`warnings()`]).

mod actions;
mod behaviors;
mod exprs;
mod flows;
pub mod grid;
mod jumps;
mod switches;
mod warnings;

pub use jumps::MAX_JUMP_CHAIN;
pub use switches::MAX_DESTINATIONS;
pub use warnings::warnings;

use crate::ast::BinOp;
use crate::model::{
    BehaviorBody, Boundary, Discount, Domain, Model, TExpr, TExprKind, Type, Update, Use,
};
use crate::span::Span;
use grid::RealAxis;
use hybridc_ir::build::{add, and, boolean, compare, not, or, real, to_real};
use hybridc_ir::expr::{GExpr, GExprKind};
pub use hybridc_ir::kernel::{
    Axis, BehaviorIr, BranchIr, ChoiceIr, ChoiceKind, KernelIr, Layout, ModeIr, Names,
};

/// Why a model cannot be lowered by this version.
#[derive(Clone, Debug, PartialEq)]
pub struct LowerError {
    /// What is not supported, and what to do.
    pub message: String,
    /// Where in the source.
    pub span: Span,
}

impl LowerError {
    /// The H0039 diagnostic. An error without a source position is about the model as a
    /// whole (`use behaviors` without behaviors, no time step for flows that never move),
    /// not a construct this version does not support, and is labelled so.
    pub fn diagnostic(self) -> crate::diagnostic::Diagnostic {
        let label = if self.span == Span::default() {
            "in this model"
        } else {
            "not supported yet"
        };
        crate::diagnostic::Diagnostic::error(
            crate::diagnostic::codes::UNSUPPORTED,
            self.message,
            self.span,
        )
        .with_label(label)
    }
}

/// What every construct's lowering reads: the model and how its variables sit on the grid.
struct Lowering<'a> {
    model: &'a Model,
    /// Per variable, its real axis (`None` for an int variable).
    reals: Vec<Option<RealAxis>>,
    /// Per variable, its value over grid coordinates: its coordinate on an int axis, its grid
    /// point `lo + step * index` on a real one.
    values: Vec<GExpr>,
    /// The discount of one discrete step (one unit of time under `discount rate`).
    beta: f64,
    /// The time step of flows (`None` without flows).
    dt: Option<f64>,
}

impl Lowering<'_> {
    /// A model expression over grid coordinates.
    fn rw(&self, e: &TExpr) -> GExpr {
        grid::at_point(e, &self.values, &[])
    }

    /// A condition at the grid points, each comparison that reads a real variable holding
    /// within a billionth of its cell (as a `start` does): the point 0.050000000000000044
    /// of `[-1, 1]` on 41 points is in `x <= 0.05`.
    fn rw_condition(&self, e: &TExpr) -> GExpr {
        self.rw(&hybridc_ir::kernel::within_cells(e, &self.reals))
    }
}

/// Lowers a checked model for planning with `use_`.
pub fn lower(model: &Model, use_: Use) -> Result<KernelIr, LowerError> {
    if use_ == Use::Behaviors && model.behaviors.is_empty() {
        return Err(LowerError {
            message: "`use behaviors` but the model declares no behavior".into(),
            span: Span::default(),
        });
    }
    let layout = layout(model);
    let reals: Vec<Option<RealAxis>> = layout.axes.iter().map(|a| a.real).collect();
    let values: Vec<GExpr> = (0..reals.len())
        .map(|i| match reals[i] {
            Some(a) => grid::coordinate(i, a),
            None => grid::index(i),
        })
        .collect();
    let dt = if model.has_flows() {
        Some(flows::flow_dt(model)?)
    } else {
        None
    };
    let beta = match model.discount {
        Discount::None => 1.0,
        Discount::Factor(f) => f,
        Discount::Rate(l) => (-l).exp(),
    };
    let g = Lowering {
        model,
        reals,
        values,
        beta,
        dt,
    };
    let mut modes = Vec::new();
    let mut choices = Vec::new();
    for mi in 0..model.modes.len() {
        modes.push(lower_mode(&g, mi, &mut choices)?);
    }
    let (behaviors, mut behavior_steps) = if use_ == Use::Actions {
        (Vec::new(), Vec::new())
    } else {
        behaviors::lower_behaviors(model, &choices, &g.reals, &g.values, dt)?
    };
    exprs::expand_small_powers(&mut modes, choices.iter_mut().chain(&mut behavior_steps));
    Ok(KernelIr {
        name: model.name.clone(),
        sense: model.sense,
        dt,
        layout,
        modes,
        choices,
        behavior_steps,
        behaviors,
        primitives: use_ != Use::Behaviors,
        names: Names {
            states: model.states.iter().map(|s| s.name.clone()).collect(),
            controls: model.controls.iter().map(|c| c.name.clone()).collect(),
            modes: model.modes.iter().map(|m| m.name.clone()).collect(),
        },
    })
}

/// The mixed-radix layout: one axis per variable (a real one holds grid indices), the last
/// varying fastest.
fn layout(model: &Model) -> Layout {
    let mut axes: Vec<Axis> = model
        .states
        .iter()
        .map(|s| match s.domain {
            Domain::Int { lo, hi } => Axis {
                name: s.name.clone(),
                lo,
                count: (hi - lo + 1) as u64,
                stride: 0,
                real: None,
            },
            Domain::Real {
                lo,
                hi,
                points,
                boundary,
            } => Axis {
                name: s.name.clone(),
                lo: 0,
                count: points,
                stride: 0,
                real: Some(RealAxis {
                    lo,
                    // A periodic axis's `hi` is `lo` again: `points` cells, not one fewer.
                    step: match boundary {
                        Boundary::Periodic => (hi - lo) / points as f64,
                        _ => (hi - lo) / (points - 1) as f64,
                    },
                    points,
                    boundary,
                }),
            },
        })
        .collect();
    let mut stride = 1u64;
    for a in axes.iter_mut().rev() {
        a.stride = stride;
        stride = stride.saturating_mul(a.count);
    }
    Layout {
        modes: model.modes.iter().map(|m| m.name.clone()).collect(),
        axes,
        per_mode: stride,
        num_states: stride.saturating_mul(model.modes.len() as u64),
    }
}

/// Mode `mi`: its start, existence, target and terminal expressions, and its choices
/// (appended to `choices`).
fn lower_mode(g: &Lowering, mi: usize, choices: &mut Vec<ChoiceIr>) -> Result<ModeIr, LowerError> {
    let model = g.model;
    let mode = &model.modes[mi];
    let forbidden = g.rw_condition(&model.forbids.iter().cloned().fold(boolean(false), or));
    let exists = and(
        not(forbidden),
        g.rw_condition(&mode.invariant.clone().unwrap_or(boolean(true))),
    );
    let target = g.rw_condition(
        &model
            .targets
            .iter()
            .map(|t| t.guard.clone())
            .fold(boolean(false), or),
    );
    // The first target that holds gives the terminal value.
    let terminal = g.rw_condition(
        &model.targets.iter().rev().fold(real(0.0), |rest, t| TExpr {
            span: t.span,
            ty: Type::Real,
            kind: TExprKind::if_(
                t.guard.clone(),
                t.terminal.clone().unwrap_or(real(0.0)),
                rest,
            ),
        }),
    );
    let first = choices.len();
    actions::lower_actions(g, mi, choices)?;
    if !mode.flow.is_empty() {
        flows::flow_choices(model, mi, &g.reals, &g.values, g.dt.unwrap_or(1.0), choices)?;
    }
    for sw in &mode.switches {
        switches::lower_switch(g, mi, sw, "switch", choices)?;
    }
    if mode.flow.is_empty() && !mode.jumps.is_empty() {
        jumps::urgent_jumps(g, mi, first, choices)?;
    }
    Ok(ModeIr {
        start: exprs::start_set(model, mi, &g.values, &g.reals),
        exists,
        target,
        terminal,
        choices: first..choices.len(),
    })
}
