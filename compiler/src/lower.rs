//! Lowering: the checked model to the kernel IR — a state-space layout plus, per choice, the
//! guard, cost, discount and branches that the Bellman kernels evaluate.
//!
//! Input: a checked [`Model`]. Output: a [`KernelIr`], or a [`LowerError`] for a model that this
//! version cannot discretize yet (said plainly, never approximated silently).
//! Invariants: state index = mode * per_mode + mixed-radix index of the variables, the last
//! variable varying fastest; `choices` are grouped by mode (each mode's actions in declaration
//! order, then its switches); every branch's `updates` gives the new value of every variable
//! (unchanged ones read themselves); a branch leaving a variable's range or landing in a state
//! that does not exist (forbidden, outside the invariant) is blocked and stays put.

use crate::ast::{BinOp, Sense};
use crate::model::{
    BehaviorBody, Discount, Domain, Model, TExpr, TExprKind, Type, Update, Use, print_texpr,
};
use crate::span::Span;
use std::fmt::Write;

/// One axis of the layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The variable's name.
    pub name: String,
    /// Its lowest value.
    pub lo: i64,
    /// Its number of values.
    pub count: u64,
    /// Index distance between neighbouring values.
    pub stride: u64,
}

/// The mixed-radix layout of the state space.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Mode names (index = mode number).
    pub modes: Vec<String>,
    /// One axis per state variable, in declaration order.
    pub axes: Vec<Axis>,
    /// States per mode.
    pub per_mode: u64,
    /// All states (modes x per_mode).
    pub num_states: u64,
}

impl Layout {
    /// Decodes a state index into (mode, variable values).
    pub fn decode(&self, s: u64) -> (usize, Vec<i64>) {
        let mode = (s / self.per_mode) as usize;
        let r = s % self.per_mode;
        let vals = self
            .axes
            .iter()
            .map(|a| a.lo + ((r / a.stride) % a.count) as i64)
            .collect();
        (mode, vals)
    }

    /// Encodes (mode, values) as a state index; `None` when a value is out of range.
    pub fn encode(&self, mode: usize, vals: &[i64]) -> Option<u64> {
        let mut s = mode as u64 * self.per_mode;
        for (a, v) in self.axes.iter().zip(vals) {
            let off = v.checked_sub(a.lo)?;
            if off < 0 || off as u64 >= a.count {
                return None;
            }
            s += off as u64 * a.stride;
        }
        Some(s)
    }

    /// The state's display name, `(x=3, z=2)` with the mode first when there are several.
    pub fn state_name(&self, s: u64) -> String {
        let (m, vals) = self.decode(s);
        let mut parts: Vec<String> = Vec::new();
        if self.modes.len() > 1 {
            parts.push(format!("mode={}", self.modes[m]));
        }
        parts.extend(
            self.axes
                .iter()
                .zip(&vals)
                .map(|(a, v)| format!("{}={v}", a.name)),
        );
        format!("({})", parts.join(", "))
    }
}

/// One branch of a choice.
#[derive(Clone, Debug, PartialEq)]
pub struct BranchIr {
    /// Its probability (real).
    pub probability: TExpr,
    /// The mode it lands in.
    pub to_mode: usize,
    /// The new value of every variable (int), evaluated on the old state.
    pub updates: Vec<TExpr>,
}

/// What kind of model element a choice comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChoiceKind {
    /// A discrete action.
    Action,
    /// A controlled switch.
    Switch,
}

/// One choice: allowed in one mode where its guard holds.
#[derive(Clone, Debug, PartialEq)]
pub struct ChoiceIr {
    /// Display name (`up`, `switch:to_on`).
    pub name: String,
    /// Action or switch.
    pub kind: ChoiceKind,
    /// The mode it belongs to.
    pub mode: usize,
    /// Where it is allowed (bool).
    pub guard: TExpr,
    /// Immediate cost (real): the action's cost plus the mode's running cost.
    pub cost: TExpr,
    /// Discount of its successors' values.
    pub discount: f64,
    /// Its branches.
    pub branches: Vec<BranchIr>,
    /// True when some probability is not a constant (checked to sum to 1 at run time).
    pub dynamic_probabilities: bool,
}

/// Per mode: which states exist and which are targets.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeIr {
    /// The state exists (not forbidden, inside the invariant) (bool).
    pub exists: TExpr,
    /// The state is a target (bool).
    pub target: TExpr,
    /// The terminal value at a target (real).
    pub terminal: TExpr,
    /// Indices into `choices` of this mode's choices.
    pub choices: std::ops::Range<usize>,
}

/// The kernel IR of a whole model.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelIr {
    /// The model's name.
    pub name: String,
    /// Minimize or maximize.
    pub sense: Sense,
    /// The layout.
    pub layout: Layout,
    /// Per mode.
    pub modes: Vec<ModeIr>,
    /// All choices, grouped by mode.
    pub choices: Vec<ChoiceIr>,
    /// The behaviors the planner may use (empty under `use actions`).
    pub behaviors: Vec<BehaviorIr>,
    /// Whether the planner may use the primitive choices (not under `use behaviors`).
    pub primitives: bool,
    /// The checked model's state names, for printing expressions.
    pub model: Model,
}

/// A `repeat ACTION until COND` behavior, lowered.
#[derive(Clone, Debug, PartialEq)]
pub struct BehaviorIr {
    /// Its name.
    pub name: String,
    /// Initiation set (bool).
    pub guard: TExpr,
    /// Per mode, the index in `choices` of the repeated action (none where the mode has no
    /// action of that name: the behavior cannot start or continue there).
    pub action: Vec<Option<usize>>,
    /// Termination condition, evaluated after each step (may use condition terms).
    pub until: TExpr,
}

/// Why a model cannot be lowered by this version.
#[derive(Clone, Debug, PartialEq)]
pub struct LowerError {
    /// What is not supported, and what to do.
    pub message: String,
    /// Where in the source.
    pub span: Span,
}

fn boolean(v: bool) -> TExpr {
    TExpr {
        kind: TExprKind::Bool(v),
        ty: Type::Bool,
        span: Span::default(),
    }
}

fn real(v: f64) -> TExpr {
    TExpr {
        kind: TExprKind::Real(v),
        ty: Type::Real,
        span: Span::default(),
    }
}

fn and(a: TExpr, b: TExpr) -> TExpr {
    match (&a.kind, &b.kind) {
        (TExprKind::Bool(true), _) => b,
        (_, TExprKind::Bool(true)) => a,
        _ => TExpr {
            span: a.span,
            kind: TExprKind::Binary(BinOp::And, Box::new(a), Box::new(b)),
            ty: Type::Bool,
        },
    }
}

fn or(a: TExpr, b: TExpr) -> TExpr {
    match (&a.kind, &b.kind) {
        (TExprKind::Bool(false), _) => b,
        (_, TExprKind::Bool(false)) => a,
        _ => TExpr {
            span: a.span,
            kind: TExprKind::Binary(BinOp::Or, Box::new(a), Box::new(b)),
            ty: Type::Bool,
        },
    }
}

fn not(a: TExpr) -> TExpr {
    match a.kind {
        TExprKind::Bool(v) => boolean(!v),
        _ => TExpr {
            span: a.span,
            kind: TExprKind::Unary(crate::ast::UnOp::Not, Box::new(a)),
            ty: Type::Bool,
        },
    }
}

fn add(a: TExpr, b: TExpr) -> TExpr {
    match (&a.kind, &b.kind) {
        (TExprKind::Real(x), _) if *x == 0.0 => b,
        (_, TExprKind::Real(y)) if *y == 0.0 => a,
        _ => TExpr {
            span: a.span,
            kind: TExprKind::Binary(BinOp::Add, Box::new(a), Box::new(b)),
            ty: Type::Real,
        },
    }
}

/// Lowers a checked model for planning with `use_` (this version plans over primitive
/// actions and switches of discrete models).
pub fn lower(model: &Model, use_: Use) -> Result<KernelIr, LowerError> {
    if use_ == Use::Behaviors && model.behaviors.is_empty() {
        return Err(LowerError {
            message: "`use behaviors` but the model declares no behavior".into(),
            span: Span::default(),
        });
    }
    let mut axes = Vec::new();
    for s in &model.states {
        match s.domain {
            Domain::Int { lo, hi } => axes.push(Axis {
                name: s.name.clone(),
                lo,
                count: (hi - lo + 1) as u64,
                stride: 0,
            }),
            Domain::Real { .. } => {
                return Err(LowerError {
                    message: format!(
                        "`{}` is a real state variable: continuous dynamics on grids are not implemented yet in this version",
                        s.name
                    ),
                    span: s.span,
                });
            }
        }
    }
    let mut stride = 1u64;
    for a in axes.iter_mut().rev() {
        a.stride = stride;
        stride = stride.saturating_mul(a.count);
    }
    let per_mode = stride;
    let layout = Layout {
        modes: model.modes.iter().map(|m| m.name.clone()).collect(),
        axes,
        per_mode,
        num_states: per_mode.saturating_mul(model.modes.len() as u64),
    };
    let beta = match model.discount {
        Discount::None => 1.0,
        Discount::Factor(f) => f,
        Discount::Rate(_) => {
            return Err(LowerError {
                message: "`discount rate` applies to flows, which are not implemented yet in this version; use `discount FACTOR`".into(),
                span: Span::default(),
            });
        }
    };
    let forbidden = model.forbids.iter().cloned().fold(boolean(false), or);
    let mut modes = Vec::new();
    let mut choices = Vec::new();
    for (mi, mode) in model.modes.iter().enumerate() {
        if let Some((_, f)) = mode.flow.first() {
            return Err(LowerError {
                message: format!(
                    "mode `{}` has a flow: continuous dynamics are not implemented yet in this version",
                    mode.name
                ),
                span: f.span,
            });
        }
        if let Some(j) = mode.jumps.first() {
            return Err(LowerError {
                message: format!(
                    "mode `{}` has an autonomous jump: jumps are not implemented yet in this version",
                    mode.name
                ),
                span: j.span,
            });
        }
        let exists = and(
            not(forbidden.clone()),
            mode.invariant.clone().unwrap_or(boolean(true)),
        );
        let target = model
            .targets
            .iter()
            .map(|t| t.guard.clone())
            .fold(boolean(false), or);
        // The first target that holds gives the terminal value.
        let terminal = model.targets.iter().rev().fold(real(0.0), |rest, t| TExpr {
            span: t.span,
            ty: Type::Real,
            kind: TExprKind::If(
                Box::new(t.guard.clone()),
                Box::new(t.terminal.clone().unwrap_or(real(0.0))),
                Box::new(rest),
            ),
        });
        let start = choices.len();
        let running = mode.running.clone().unwrap_or(real(0.0));
        for a in &mode.actions {
            let branches = a
                .branches
                .iter()
                .map(|b| {
                    Ok(BranchIr {
                        probability: b.probability.clone(),
                        to_mode: mi,
                        updates: full_updates(model, b.updates.iter().map(|(v, u)| (*v, u)))?,
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            choices.push(ChoiceIr {
                name: a.name.clone(),
                kind: crate::lower::ChoiceKind::Action,
                mode: mi,
                guard: a.guard.clone().unwrap_or(boolean(true)),
                cost: add(a.cost.clone().unwrap_or(real(0.0)), running.clone()),
                discount: beta,
                dynamic_probabilities: a
                    .branches
                    .iter()
                    .any(|b| b.probability.constant().is_none()),
                branches,
            });
        }
        for sw in &mode.switches {
            let updates = full_updates(model, sw.resets.iter().map(|(v, u)| (*v, u)))?;
            choices.push(ChoiceIr {
                name: format!("switch:{}", sw.name),
                kind: ChoiceKind::Switch,
                mode: mi,
                guard: sw.guard.clone().unwrap_or(boolean(true)),
                cost: sw.cost.clone().unwrap_or(real(0.0)),
                discount: 1.0,
                dynamic_probabilities: false,
                branches: vec![BranchIr {
                    probability: real(1.0),
                    to_mode: sw.target,
                    updates,
                }],
            });
        }
        modes.push(ModeIr {
            exists,
            target,
            terminal,
            choices: start..choices.len(),
        });
    }
    let behaviors = if use_ == Use::Actions {
        Vec::new()
    } else {
        lower_behaviors(model, &choices)?
    };
    Ok(KernelIr {
        name: model.name.clone(),
        sense: model.sense,
        layout,
        modes,
        choices,
        behaviors,
        primitives: use_ != Use::Behaviors,
        model: model.clone(),
    })
}

fn lower_behaviors(model: &Model, choices: &[ChoiceIr]) -> Result<Vec<BehaviorIr>, LowerError> {
    model
        .behaviors
        .iter()
        .map(|b| match &b.body {
            BehaviorBody::Repeat { action, until } => Ok(BehaviorIr {
                name: b.name.clone(),
                guard: b.guard.clone().unwrap_or(boolean(true)),
                action: (0..model.modes.len())
                    .map(|m| {
                        choices
                            .iter()
                            .position(|c| c.mode == m && c.kind == ChoiceKind::Action && c.name == *action)
                    })
                    .collect(),
                until: until.clone(),
            }),
            BehaviorBody::Hold { .. } => Err(LowerError {
                message: format!(
                    "behavior `{}` holds a control under a flow: feedback behaviors need continuous dynamics, which are not implemented yet in this version",
                    b.name
                ),
                span: b.span,
            }),
        })
        .collect()
}

fn set_error(span: Span) -> LowerError {
    LowerError {
        message: "destination sets (`any in`, `one of`) are not implemented yet in this version"
            .into(),
        span,
    }
}

fn full_updates<'a>(
    model: &Model,
    given: impl Iterator<Item = (usize, &'a Update)>,
) -> Result<Vec<TExpr>, LowerError> {
    let mut out: Vec<TExpr> = (0..model.states.len())
        .map(|i| TExpr {
            kind: TExprKind::State(i),
            ty: Type::Int,
            span: Span::default(),
        })
        .collect();
    for (v, u) in given {
        match u {
            Update::Expr(e) => out[v] = e.clone(),
            Update::Any(a, _) => return Err(set_error(a.span)),
            Update::OneOf(vs) => {
                return Err(set_error(vs.first().map_or(Span::default(), |e| e.span)));
            }
        }
    }
    Ok(out)
}

/// Prints the kernel IR (`hybridc emit kernel`).
pub fn print_kernel(ir: &KernelIr) -> String {
    let m = &ir.model;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "kernel {} ({})",
        ir.name,
        if ir.sense == Sense::Minimize {
            "minimize"
        } else {
            "maximize"
        }
    );
    let l = &ir.layout;
    let _ = writeln!(
        o,
        "layout: {} states = {} modes x {} per mode",
        l.num_states,
        l.modes.len(),
        l.per_mode
    );
    for a in &l.axes {
        let _ = writeln!(
            o,
            "  axis {}: {}..{} ({} values, stride {})",
            a.name,
            a.lo,
            a.lo + a.count as i64 - 1,
            a.count,
            a.stride
        );
    }
    for (mi, mode) in ir.modes.iter().enumerate() {
        let _ = writeln!(
            o,
            "mode #{mi} {} (states {}..{})",
            l.modes[mi],
            mi as u64 * l.per_mode,
            (mi as u64 + 1) * l.per_mode
        );
        let _ = writeln!(o, "  exists: {}", print_texpr(m, &mode.exists));
        let _ = writeln!(o, "  target: {}", print_texpr(m, &mode.target));
        let _ = writeln!(o, "  terminal: {}", print_texpr(m, &mode.terminal));
        for ci in mode.choices.clone() {
            let c = &ir.choices[ci];
            let _ = writeln!(
                o,
                "  choice #{ci} {} when {}",
                c.name,
                print_texpr(m, &c.guard)
            );
            let _ = writeln!(
                o,
                "    cost {} discount {}",
                print_texpr(m, &c.cost),
                crate::ast::format_real(c.discount)
            );
            for b in &c.branches {
                let ups: Vec<String> = b
                    .updates
                    .iter()
                    .enumerate()
                    .filter(|(i, e)| !matches!(e.kind, TExprKind::State(j) if j == *i))
                    .map(|(i, e)| format!("{} := {}", m.states[i].name, print_texpr(m, e)))
                    .collect();
                let to = if b.to_mode == c.mode {
                    String::new()
                } else {
                    format!(" -> {}", l.modes[b.to_mode])
                };
                let ups = if ups.is_empty() {
                    "stay".to_string()
                } else {
                    ups.join("; ")
                };
                let _ = writeln!(
                    o,
                    "    | p = {}: {ups}{to} (blocked unless in range and existing)",
                    print_texpr(m, &b.probability)
                );
            }
        }
    }
    for b in &ir.behaviors {
        let actions: Vec<String> = b
            .action
            .iter()
            .enumerate()
            .map(|(mi, a)| match a {
                Some(c) => format!("{}: choice #{c}", l.modes[mi]),
                None => format!("{}: -", l.modes[mi]),
            })
            .collect();
        let _ = writeln!(o, "behavior {} when {}", b.name, print_texpr(m, &b.guard));
        let _ = writeln!(o, "  repeats [{}]", actions.join(", "));
        let _ = writeln!(
            o,
            "  until {} (or a target is reached)",
            print_texpr(m, &b.until)
        );
        o.push_str("  macro-step: accumulated discounted cost, discount of its duration, end distribution\n");
    }
    o
}
