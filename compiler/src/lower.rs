//! Lowering: the checked model to the kernel IR — a state-space layout plus, per choice, the
//! guard, cost, discount and branches that the Bellman kernels evaluate.
//!
//! Input: a checked [`Model`]. Output: a [`KernelIr`], or a [`LowerError`] for a model that this
//! version cannot discretize yet (said plainly, never approximated silently).
//! Invariants: state index = mode * per_mode + mixed-radix index of the variables, the last
//! variable varying fastest; a real variable's coordinate is its grid index; `choices` are
//! grouped by mode (each mode's actions in declaration order, then its flow steps — one per
//! control combination and sequence of jumps at the step's end — then its switches, then, in
//! a mode without a flow, its urgent jumps); the flow steps of `hold` behaviors follow in
//! `behavior_steps`, with ids after every choice's; every branch's `updates` gives the new
//! value of every variable (unchanged ones read themselves); a branch leaving a variable's
//! range or landing in a state that does not exist (forbidden, outside the invariant) is
//! blocked and stays put.

use crate::ast::BinOp;
use crate::flow::{self, RealAxis};
use crate::model::{BehaviorBody, Discount, Domain, Model, TExpr, TExprKind, Type, Update, Use};
use crate::span::Span;
use hybridc_ir::build::{add, and, boolean, compare, not, or, real, sub, to_real};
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
                real: None,
            }),
            Domain::Real { lo, hi, points } => axes.push(Axis {
                name: s.name.clone(),
                lo: 0,
                count: points,
                stride: 0,
                real: Some(RealAxis {
                    lo,
                    step: (hi - lo) / (points - 1) as f64,
                    points,
                }),
            }),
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
    // A discrete step takes one unit of time under `discount rate`.
    let beta = match model.discount {
        Discount::None => 1.0,
        Discount::Factor(f) => f,
        Discount::Rate(l) => (-l).exp(),
    };
    let reals: Vec<Option<RealAxis>> = layout.axes.iter().map(|a| a.real).collect();
    // Expressions over state values become expressions over grid indices.
    // Each variable's value over grid coordinates: its coordinate on an int axis, its grid
    // point on a real one.
    let values: Vec<GExpr> = (0..reals.len())
        .map(|i| match reals[i] {
            Some(a) => flow::coordinate(i, a),
            None => flow::index(i),
        })
        .collect();
    let rw = |e: &TExpr| flow::at_point(e, &values, &[]);
    let dt = if model.has_flows() {
        Some(flow_dt(model, &reals)?)
    } else {
        None
    };
    let forbidden = rw(&model.forbids.iter().cloned().fold(boolean(false), or));
    let mut modes = Vec::new();
    let mut choices = Vec::new();
    for (mi, mode) in model.modes.iter().enumerate() {
        let exists = and(
            not(forbidden.clone()),
            rw(&mode.invariant.clone().unwrap_or(boolean(true))),
        );
        let target = rw(&model
            .targets
            .iter()
            .map(|t| t.guard.clone())
            .fold(boolean(false), or));
        // The first target that holds gives the terminal value.
        let terminal = rw(
            &model.targets.iter().rev().fold(real(0.0), |rest, t| TExpr {
                span: t.span,
                ty: Type::Real,
                kind: TExprKind::If(
                    Box::new(t.guard.clone()),
                    Box::new(t.terminal.clone().unwrap_or(real(0.0))),
                    Box::new(rest),
                ),
            }),
        );
        let start = choices.len();
        let running = rw(&mode.running.clone().unwrap_or(real(0.0)));
        for a in &mode.actions {
            let branches = a
                .branches
                .iter()
                .map(|b| {
                    if let Some((v, _)) = b.updates.iter().find(|(v, _)| reals[*v].is_some()) {
                        return Err(LowerError {
                            message: format!(
                                "action `{}` assigns the real variable `{}`: real state changes through flows and resets of jumps and switches",
                                a.name, model.states[*v].name
                            ),
                            span: a.span,
                        });
                    }
                    Ok(BranchIr {
                        probability: rw(&b.probability),
                        to_mode: mi,
                        // A real variable keeps its grid index (actions cannot assign
                        // one); the int updates read real variables as their points.
                        updates: full_updates(model, b.updates.iter().map(|(v, u)| (*v, u)))?
                            .iter()
                            .enumerate()
                            .map(|(i, u)| match u {
                                Some(u) => rw(u),
                                None => flow::index(i),
                            })
                            .collect(),
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            choices.push(ChoiceIr {
                name: a.name.clone(),
                kind: crate::lower::ChoiceKind::Action,
                mode: mi,
                guard: rw(&a.guard.clone().unwrap_or(boolean(true))),
                cost: add(rw(&a.cost.clone().unwrap_or(real(0.0))), running.clone()),
                discount: beta,
                dynamic_probabilities: a
                    .branches
                    .iter()
                    .any(|b| b.probability.constant().is_none()),
                jumped: false,
                branches,
            });
        }
        if !mode.flow.is_empty() {
            flow_choices(model, mi, &reals, &values, dt.unwrap_or(1.0), &mut choices);
        }
        for sw in &mode.switches {
            lower_switch(model, mi, sw, "switch", &reals, &values, &rw, &mut choices)?;
        }
        if mode.flow.is_empty() && !mode.jumps.is_empty() {
            // Without a flow, an autonomous jump is urgent: where its guard holds it must be
            // taken at once, so there the enabled jumps are the only choices.
            let urgent = mode
                .jumps
                .iter()
                .map(|j| rw(&j.guard.clone().unwrap_or(boolean(true))))
                .fold(boolean(false), or);
            for c in &mut choices[start..] {
                c.guard = and(c.guard.clone(), not(urgent.clone()));
            }
            for j in &mode.jumps {
                lower_switch(model, mi, j, "jump", &reals, &values, &rw, &mut choices)?;
            }
        }
        modes.push(ModeIr {
            start: start_set(model, mi, &values, &reals),
            exists,
            target,
            terminal,
            choices: start..choices.len(),
        });
    }
    let (behaviors, mut behavior_steps) = if use_ == Use::Actions {
        (Vec::new(), Vec::new())
    } else {
        lower_behaviors(model, &choices, &reals, &values, dt)?
    };
    for m in &mut modes {
        for e in [&mut m.exists, &mut m.target, &mut m.terminal] {
            *e = small_powers(e);
        }
    }
    for c in choices.iter_mut().chain(behavior_steps.iter_mut()) {
        c.guard = small_powers(&c.guard);
        c.cost = small_powers(&c.cost);
        for b in &mut c.branches {
            b.probability = small_powers(&b.probability);
            for u in &mut b.updates {
                *u = small_powers(u);
            }
        }
    }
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

/// Rewrites `x ^ 2` and `x ^ 3` (constant exponents) as products, in the IR that both the
/// compiled kernels and the interpreter evaluate: a multiplication instead of a call to `pow`
/// in the inner loop (a flow's `v^2` drag made `pow` 60% of a solve).
fn small_powers(e: &GExpr) -> GExpr {
    let rec = |x: &GExpr| Box::new(small_powers(x));
    let kind = match &e.kind {
        GExprKind::Binary(BinOp::Pow, a, b) if matches!(b.kind, GExprKind::Real(n) if n == 2.0 || n == 3.0) =>
        {
            let base = small_powers(a);
            let square =
                GExprKind::Binary(BinOp::Mul, Box::new(base.clone()), Box::new(base.clone()));
            if matches!(b.kind, GExprKind::Real(n) if n == 2.0) {
                square
            } else {
                let sq = GExpr {
                    kind: square,
                    ty: Type::Real,
                    span: e.span,
                };
                GExprKind::Binary(BinOp::Mul, Box::new(sq), Box::new(base))
            }
        }
        GExprKind::ToReal(a) => GExprKind::ToReal(rec(a)),
        GExprKind::Unary(op, a) => GExprKind::Unary(*op, rec(a)),
        GExprKind::Binary(op, a, b) => GExprKind::Binary(*op, rec(a), rec(b)),
        GExprKind::If(c, a, b) => GExprKind::If(rec(c), rec(a), rec(b)),
        GExprKind::Call(f, args) => GExprKind::Call(*f, args.iter().map(small_powers).collect()),
        other => other.clone(),
    };
    GExpr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// Where mode `mi` starts: where one of the `start` lines that apply to it holds (every
/// state when the model has none). A comparison that reads a real variable holds within a
/// billionth of that axis's cell, so that `start x == 0.3` finds the grid point whose
/// coordinate rounds to 0.30000000000000004.
fn start_set(model: &Model, mi: usize, values: &[GExpr], reals: &[Option<RealAxis>]) -> GExpr {
    if model.starts.is_empty() {
        return boolean(true);
    }
    model
        .starts
        .iter()
        .filter(|s| s.mode.is_none_or(|m| m == mi))
        .map(|s| flow::at_point(&tolerant(&s.guard, reals), values, &[]))
        .fold(boolean(false), or)
}

/// `e` with each comparison of reals that reads a real variable widened by a billionth of
/// the finest cell among the real variables it reads.
fn tolerant(e: &TExpr, reals: &[Option<RealAxis>]) -> TExpr {
    e.rewrite(&mut |x| {
        let TExprKind::Binary(op, a, b) = &x.kind else {
            return None;
        };
        if !op.is_comparison() || a.ty != Type::Real || b.ty != Type::Real {
            return None;
        }
        let mut cell = f64::INFINITY;
        x.visit(&mut |y| {
            if let TExprKind::State(i) = y.kind
                && let Some(r) = reals[i]
            {
                cell = cell.min(r.step);
            }
        });
        if !cell.is_finite() {
            return None;
        }
        let (a, b) = (tolerant(a, reals), tolerant(b, reals));
        let eps = real(cell * 1e-9);
        let abs = |d: TExpr| {
            TExpr::new(
                TExprKind::Call(crate::model::Func::Abs, vec![d]),
                Type::Real,
            )
        };
        Some(match op {
            BinOp::Eq => compare(BinOp::Le, abs(sub(a, b)), eps),
            BinOp::Ne => compare(BinOp::Gt, abs(sub(a, b)), eps),
            BinOp::Le | BinOp::Lt => {
                let eps = if *op == BinOp::Le {
                    eps
                } else {
                    real(-cell * 1e-9)
                };
                compare(*op, a, add(b, eps))
            }
            _ => {
                let eps = if *op == BinOp::Ge {
                    eps
                } else {
                    real(-cell * 1e-9)
                };
                compare(*op, add(a, eps), b)
            }
        })
    })
}

/// Most choices one switch with destination sets may expand into.
pub const MAX_DESTINATIONS: usize = 4096;

/// One destination of a reset: a value (interpolated on the grid when real), or a grid point
/// of a real axis chosen from `any in [A, B]` with its membership condition.
#[derive(Clone)]
enum Dest {
    Value(GExpr),
    GridPoint(u64, GExpr),
}

/// A controlled switch (or an urgent jump of a mode without a flow, `prefix` naming which):
/// one choice, or one per combination of the destinations its sets (`any in [A, B]`,
/// `one of {...}`) offer; the landing point is interpolated where real.
#[allow(clippy::too_many_arguments)]
fn lower_switch(
    model: &Model,
    mi: usize,
    sw: &crate::model::Jump,
    prefix: &str,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    rw: &dyn Fn(&TExpr) -> GExpr,
    choices: &mut Vec<ChoiceIr>,
) -> Result<(), LowerError> {
    let n = reals.len();
    // The destinations of each variable (a variable not reset keeps its value).
    let mut options: Vec<Vec<Dest>> = (0..n)
        .map(|i| vec![Dest::Value(values[i].clone())])
        .collect();
    let mut set_vars = Vec::new();
    for (v, u) in &sw.resets {
        options[*v] = match u {
            Update::Expr(e) => vec![Dest::Value(rw(e))],
            Update::OneOf(es) => {
                set_vars.push(*v);
                es.iter().map(|e| Dest::Value(rw(e))).collect()
            }
            Update::Any(a, b) => {
                set_vars.push(*v);
                match reals[*v] {
                    Some(ax) => (0..ax.points)
                        .map(|k| {
                            let c = real(ax.lo + ax.step * k as f64);
                            let le = |x: GExpr, y: GExpr| GExpr {
                                kind: GExprKind::Binary(BinOp::Le, Box::new(x), Box::new(y)),
                                ty: Type::Bool,
                                span: Span::default(),
                            };
                            // A grid point counts as inside when it is within a billionth
                            // of a cell of the interval: `x + 0.6` and the grid point 4.6
                            // must not part over the last bit of their roundings.
                            let eps = ax.step * 1e-9;
                            let lo = flow::add(to_real(rw(a)), real(-eps));
                            let hi = flow::add(to_real(rw(b)), real(eps));
                            let member = and(le(lo, c.clone()), le(c, hi));
                            Dest::GridPoint(k, member)
                        })
                        .collect(),
                    None => {
                        let ax = &model.states[*v];
                        let (lo, hi) = match ax.domain {
                            Domain::Int { lo, hi } => (lo, hi),
                            Domain::Real { lo, hi, .. } => (lo as i64, hi as i64),
                        };
                        if (hi - lo) as usize >= MAX_DESTINATIONS {
                            return Err(LowerError {
                                message: format!(
                                    "`{} := any in [..]` would offer {} values; at most {MAX_DESTINATIONS} are supported",
                                    ax.name,
                                    hi - lo + 1
                                ),
                                span: sw.span,
                            });
                        }
                        (lo..=hi)
                            .map(|k| {
                                let c = GExpr {
                                    kind: GExprKind::Int(k),
                                    ty: Type::Int,
                                    span: Span::default(),
                                };
                                let le = |x: GExpr, y: GExpr| GExpr {
                                    kind: GExprKind::Binary(BinOp::Le, Box::new(x), Box::new(y)),
                                    ty: Type::Bool,
                                    span: Span::default(),
                                };
                                let member = and(le(rw(a), c.clone()), le(c.clone(), rw(b)));
                                Dest::GridPoint((k - lo) as u64, member)
                            })
                            .collect()
                    }
                }
            }
        };
    }
    let total: usize = options.iter().map(Vec::len).product();
    if total > MAX_DESTINATIONS {
        return Err(LowerError {
            message: format!(
                "switch `{}` offers {total} destinations; at most {MAX_DESTINATIONS} are supported",
                sw.name
            ),
            span: sw.span,
        });
    }
    let mut combo = vec![0usize; n];
    for _ in 0..total {
        let mut guard = rw(&sw.guard.clone().unwrap_or(boolean(true)));
        let mut at: Vec<GExpr> = values.to_vec();
        let mut exact: Vec<Option<u64>> = vec![None; n];
        let mut moved: Vec<(usize, RealAxis)> = Vec::new();
        let mut label = Vec::new();
        for i in 0..n {
            match &options[i][combo[i]] {
                Dest::Value(e) => {
                    at[i] = e.clone();
                    let reset = sw.resets.iter().any(|(v, _)| *v == i);
                    if let (true, Some(ax)) = (reset, reals[i]) {
                        guard = and(guard, in_interval(&at[i], ax));
                        moved.push((i, ax));
                    }
                    if set_vars.contains(&i) {
                        label.push(format!("{}#{}", model.states[i].name, combo[i] + 1));
                    }
                }
                Dest::GridPoint(k, member) => {
                    guard = and(guard, member.clone());
                    exact[i] = Some(*k);
                    let shown = match reals[i] {
                        Some(ax) => format!("{}", ax.lo + ax.step * *k as f64),
                        None => format!("{}", model.states[i].domain_lo() + *k as i64),
                    };
                    label.push(format!("{}={shown}", model.states[i].name));
                }
            }
        }
        let branches = flow::corners(&moved, &at)
            .into_iter()
            .map(|c| {
                let mut updates: Vec<GExpr> = (0..n)
                    .map(|i| match (exact[i], reals[i]) {
                        (Some(k), _) => GExpr {
                            kind: GExprKind::Int(
                                k as i64
                                    + if reals[i].is_some() {
                                        0
                                    } else {
                                        model.states[i].domain_lo()
                                    },
                            ),
                            ty: Type::Int,
                            span: Span::default(),
                        },
                        (None, Some(_)) => flow::index(i),
                        (None, None) => at[i].clone(),
                    })
                    .collect();
                for (i, idx) in c.indices {
                    updates[i] = idx;
                }
                BranchIr {
                    probability: c.weight,
                    to_mode: sw.target,
                    updates,
                }
            })
            .collect();
        let name = if label.is_empty() {
            format!("{prefix}:{}", sw.name)
        } else {
            format!("{prefix}:{}[{}]", sw.name, label.join(","))
        };
        choices.push(ChoiceIr {
            name,
            kind: ChoiceKind::Switch,
            mode: mi,
            guard,
            cost: rw(&sw.cost.clone().unwrap_or(real(0.0))),
            discount: 1.0,
            dynamic_probabilities: false,
            jumped: false,
            branches,
        });
        // The next combination (the last variable varying fastest).
        for i in (0..n).rev() {
            combo[i] += 1;
            if combo[i] < options[i].len() {
                break;
            }
            combo[i] = 0;
        }
    }
    Ok(())
}

/// `!(abs(x) < inf)`: true when `x` is NaN or infinite.
fn not_finite(x: &GExpr) -> GExpr {
    let abs = GExpr {
        kind: GExprKind::Call(crate::model::Func::Abs, vec![x.clone()]),
        ty: Type::Real,
        span: Span::default(),
    };
    let lt = GExpr {
        kind: GExprKind::Binary(BinOp::Lt, Box::new(abs), Box::new(real(f64::INFINITY))),
        ty: Type::Bool,
        span: Span::default(),
    };
    not(lt)
}

/// `lo <= x && x <= hi` of a real axis.
fn in_interval(x: &GExpr, a: RealAxis) -> GExpr {
    let hi = a.lo + a.step * (a.points - 1) as f64;
    let ge = GExpr {
        kind: GExprKind::Binary(BinOp::Ge, Box::new(x.clone()), Box::new(real(a.lo))),
        ty: Type::Bool,
        span: Span::default(),
    };
    let le = GExpr {
        kind: GExprKind::Binary(BinOp::Le, Box::new(x.clone()), Box::new(real(hi))),
        ty: Type::Bool,
        span: Span::default(),
    };
    and(ge, le)
}

/// The controls a mode's flow and running cost read, with their values.
fn mode_controls(model: &Model, mi: usize) -> Vec<(usize, Vec<f64>)> {
    let mode = &model.modes[mi];
    let mut used = vec![false; model.controls.len()];
    let mut mark = |e: &TExpr| {
        e.visit(&mut |x| {
            if let TExprKind::Control(j) = x.kind {
                used[j] = true
            }
        })
    };
    for (_, e) in &mode.flow {
        mark(e);
    }
    if let Some(r) = &mode.running {
        mark(r);
    }
    (0..model.controls.len())
        .filter(|&j| used[j])
        .map(|j| (j, model.controls[j].domain.values()))
        .collect()
}

/// Every combination of the values of `controls` (the first varying slowest).
fn combinations(controls: &[(usize, Vec<f64>)], n: usize) -> Vec<Vec<Option<f64>>> {
    let mut out = vec![vec![None; n]];
    for (j, vals) in controls {
        out = out
            .into_iter()
            .flat_map(|c| {
                vals.iter().map(move |v| {
                    let mut c = c.clone();
                    c[*j] = Some(*v);
                    c
                })
            })
            .collect();
    }
    out
}

/// Most jumps one instant may chain (the Zeno check rules out cycles at no cost; this bounds
/// the rest).
pub const MAX_JUMP_CHAIN: usize = 4;

/// A sequence of autonomous jumps from the end of a flow step.
struct JumpPath {
    /// `:jump:NAME...` for the choice's name (empty: no jump).
    suffix: String,
    /// When this sequence happens (bool, over the grid indices of the start state).
    guard: GExpr,
    /// The mode it lands in.
    mode: usize,
    /// The landing point: each variable's value.
    point: Vec<GExpr>,
    /// Which variables may be off the grid there (flowed or reset).
    moved: Vec<bool>,
    /// The jumps' costs.
    cost: GExpr,
}

/// Every sequence of jumps from `point` in mode `mi`: none (when no jump guard holds there) or
/// a jump whose guard holds followed by the sequences from its landing point.
fn jump_paths(
    model: &Model,
    mi: usize,
    point: Vec<GExpr>,
    moved: Vec<bool>,
    depth: usize,
    first_only: bool,
) -> Vec<JumpPath> {
    let at = |e: &TExpr, p: &[GExpr]| flow::at_point(e, p, &[]);
    let mode = &model.modes[mi];
    let holds: Vec<GExpr> = mode
        .jumps
        .iter()
        .map(|j| at(j.guard.as_ref().unwrap_or(&boolean(true)), &point))
        .collect();
    let none = holds
        .iter()
        .cloned()
        .fold(boolean(true), |acc, h| and(acc, not(h)));
    let mut out = vec![JumpPath {
        suffix: String::new(),
        guard: none,
        mode: mi,
        point: point.clone(),
        moved: moved.clone(),
        cost: real(0.0),
    }];
    if depth >= MAX_JUMP_CHAIN {
        return out;
    }
    // Under `first_only`, a jump happens only where no jump declared before it holds.
    let mut earlier_hold = boolean(false);
    for (j, h) in mode.jumps.iter().zip(holds) {
        let first = if first_only {
            and(not(earlier_hold.clone()), h.clone())
        } else {
            h.clone()
        };
        earlier_hold = or(earlier_hold, h.clone());
        let mut landing = point.clone();
        let mut landed_moved = moved.clone();
        for (v, u) in &j.resets {
            if let Update::Expr(e) = u {
                landing[*v] = at(e, &point);
                landed_moved[*v] = true;
            }
        }
        let cost = j.cost.as_ref().map_or(real(0.0), |c| at(c, &point));
        for sub in jump_paths(
            model,
            j.target,
            landing,
            landed_moved,
            depth + 1,
            first_only,
        ) {
            out.push(JumpPath {
                suffix: format!(":jump:{}{}", j.name, sub.suffix),
                guard: and(first.clone(), sub.guard),
                mode: sub.mode,
                point: sub.point,
                moved: sub.moved,
                cost: add(cost.clone(), sub.cost),
            });
        }
    }
    out
}

/// One choice per combination of control levels: a flow step of length `dt`, interpolated.
fn flow_choices(
    model: &Model,
    mi: usize,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: f64,
    choices: &mut Vec<ChoiceIr>,
) {
    let controls = mode_controls(model, mi);
    for levels in combinations(&controls, model.controls.len()) {
        let name = if controls.is_empty() {
            "flow".to_string()
        } else {
            controls
                .iter()
                .map(|(j, _)| format!("{}={}", model.controls[*j].name, levels[*j].unwrap_or(0.0)))
                .collect::<Vec<_>>()
                .join(",")
        };
        let setting = ControlSetting {
            levels,
            law: None,
            name,
            first_jump_only: false,
        };
        choices.extend(flow_step(model, mi, reals, values, dt, &setting));
    }
}

/// The controls of one flow step: fixed levels, and at most one control set by a feedback law
/// (an expression over the grid indices of the step's start, held over the step).
struct ControlSetting {
    /// The level of each control (`None`: not read, or set by the law).
    levels: Vec<Option<f64>>,
    /// `(control, law)`.
    law: Option<(usize, GExpr)>,
    /// The choices' name (before any `:jump:` suffix).
    name: String,
    /// Where several jumps hold at once, take the first declared (a behavior's fixed law)
    /// instead of offering each as a choice.
    first_jump_only: bool,
}

/// The choices of one flow step of length `dt` under `setting`: one per sequence of jumps
/// that can happen at its end.
fn flow_step(
    model: &Model,
    mi: usize,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: f64,
    setting: &ControlSetting,
) -> Vec<ChoiceIr> {
    let mode = &model.modes[mi];
    let ctl = &setting.levels;
    let held = |e: GExpr| match &setting.law {
        Some((j, law)) => flow::replace_control(&e, *j, law),
        None => e,
    };
    let coords = |e: &TExpr| held(flow::at_point(e, values, ctl));
    let discount = match model.discount {
        Discount::None => 1.0,
        Discount::Factor(f) => f,
        Discount::Rate(l) => (-l * dt).exp(),
    };
    let flowing: Vec<(usize, RealAxis)> = mode
        .flow
        .iter()
        .filter_map(|(v, _)| reals[*v].map(|a| (*v, a)))
        .collect();
    let rhs: Vec<Option<TExpr>> = (0..reals.len())
        .map(|v| {
            mode.flow
                .iter()
                .find(|(w, _)| *w == v)
                .map(|(_, e)| flow::with_controls(e, ctl))
        })
        .collect();
    // A held control keeps the law's value at the start over the whole step.
    let end: Vec<GExpr> = flow::integrate(model.solve.scheme, values, &rhs, dt)
        .into_iter()
        .map(held)
        .collect();
    let running = mode.running.as_ref().map_or(real(0.0), coords);
    let moved: Vec<bool> = (0..reals.len())
        .map(|i| flowing.iter().any(|(v, _)| *v == i))
        .collect();
    // A law outside its control's values does not give a step.
    let law_ok = match &setting.law {
        Some((j, law)) => law_allowed(&model.controls[*j].domain, law),
        None => boolean(true),
    };
    // Where the step ends, the jumps whose guards hold there happen (each sequence of
    // them is a choice of its own); without one, the end must stay in the mode's domain.
    // A step whose end is not a finite number stays allowed, so that the kernels evaluate
    // it and report the expression that failed instead of hiding it as infeasible.
    let broken = flowing
        .iter()
        .fold(boolean(false), |acc, &(v, _)| or(acc, not_finite(&end[v])));
    let mut out = Vec::new();
    for path in jump_paths(model, mi, end, moved, 0, setting.first_jump_only) {
        let mut guard = path.guard;
        for (v, a) in reals
            .iter()
            .enumerate()
            .filter_map(|(v, a)| a.map(|a| (v, a)))
        {
            if path.moved[v] {
                guard = and(guard, in_interval(&path.point[v], a));
            }
        }
        if let Some(inv) = &model.modes[path.mode].invariant {
            guard = and(guard, flow::at_point(inv, &path.point, &[]));
        }
        if path.suffix.is_empty() {
            guard = or(guard, broken.clone());
        }
        guard = and(law_ok.clone(), guard);
        let axes: Vec<(usize, RealAxis)> = (0..reals.len())
            .filter(|&i| path.moved[i])
            .filter_map(|i| reals[i].map(|a| (i, a)))
            .collect();
        let branches = flow::corners(&axes, &path.point)
            .into_iter()
            .map(|c| {
                let mut updates: Vec<GExpr> = (0..reals.len())
                    .map(|i| match reals[i] {
                        Some(_) => flow::index(i),
                        None => path.point[i].clone(),
                    })
                    .collect();
                for (i, idx) in c.indices {
                    updates[i] = idx;
                }
                BranchIr {
                    probability: c.weight,
                    to_mode: path.mode,
                    updates,
                }
            })
            .collect();
        out.push(ChoiceIr {
            name: format!("{}{}", setting.name, path.suffix),
            kind: ChoiceKind::Flow,
            mode: mi,
            guard,
            cost: add(flow::mul(real(dt), running.clone()), path.cost),
            discount,
            // Interpolation weights are non-negative and sum to 1 by construction.
            dynamic_probabilities: false,
            jumped: !path.suffix.is_empty(),
            branches,
        });
    }
    out
}

/// Where a feedback law's value is one of its control's values: inside `[lo, hi]` for a real
/// control, equal to a member for a finite set (false where the law is not a finite number).
fn law_allowed(domain: &crate::model::ControlDomain, law: &GExpr) -> GExpr {
    let cmp = |op: BinOp, x: &GExpr, v: f64| GExpr {
        kind: GExprKind::Binary(op, Box::new(x.clone()), Box::new(real(v))),
        ty: Type::Bool,
        span: Span::default(),
    };
    match domain {
        crate::model::ControlDomain::Real { lo, hi, .. } => {
            and(cmp(BinOp::Ge, law, *lo), cmp(BinOp::Le, law, *hi))
        }
        crate::model::ControlDomain::Set(vs) => vs
            .iter()
            .fold(boolean(false), |acc, v| or(acc, cmp(BinOp::Eq, law, *v))),
    }
}

/// The time step: the `dt` setting, or one that lets the fastest flow cross two cells per
/// step (bounded over the state box for every control level).
/// The fastest speed of each real axis's flow over the state box, at any control level
/// (infinite where interval arithmetic cannot bound it).
fn flow_speeds(model: &Model, reals: &[Option<RealAxis>]) -> Vec<f64> {
    let domain = crate::interval::domain_box(model);
    let mut fastest = vec![0.0f64; reals.len()];
    for (mi, mode) in model.modes.iter().enumerate() {
        for ctl in combinations(&mode_controls(model, mi), model.controls.len()) {
            for (v, e) in &mode.flow {
                let rate = crate::interval::eval(&flow::with_controls(e, &ctl), &domain);
                fastest[*v] = fastest[*v].max(rate.lo.abs().max(rate.hi.abs()));
            }
        }
    }
    fastest
}

/// The time step: the `dt` setting, or one that lets the fastest flow cross two cells per
/// step (bounded over the state box for every control level).
fn flow_dt(model: &Model, reals: &[Option<RealAxis>]) -> Result<f64, LowerError> {
    if let Some(dt) = model.solve.dt {
        return Ok(dt);
    }
    let best = flow_speeds(model, reals)
        .iter()
        .zip(reals)
        .filter_map(|(speed, a)| a.map(|a| (speed, a)))
        .filter(|(speed, _)| speed.is_finite() && **speed > 0.0)
        .map(|(speed, a)| 2.0 * a.step / speed)
        .fold(f64::INFINITY, f64::min);
    if best.is_finite() {
        Ok(best)
    } else {
        Err(LowerError {
            message: "cannot bound the speed of the flows to choose a time step: set `dt` in the solve block".into(),
            span: Span::default(),
        })
    }
}

/// The warnings about a lowered model: a `dt` that moves less than a cell, a flow step that
/// leaps over a jump set, a feedback law that may leave its control's values.
pub fn warnings(model: &Model, ir: &KernelIr) -> Vec<String> {
    let mut out = dt_warnings(model, ir);
    out.extend(crate::dynamics::leap_warnings(model, ir));
    out.extend(law_warnings(model, ir));
    out
}

/// Warnings about a `hold` behavior whose law may leave its control's range over the state
/// box (by interval arithmetic, so possibly where it does not): where it does, the behavior
/// takes no step.
fn law_warnings(model: &Model, ir: &KernelIr) -> Vec<String> {
    if ir.behaviors.is_empty() {
        return Vec::new();
    }
    let domain = crate::interval::domain_box(model);
    model
        .behaviors
        .iter()
        .filter_map(|b| {
            let BehaviorBody::Hold { control, law, .. } = &b.body else {
                return None;
            };
            let c = &model.controls[*control];
            let range = crate::interval::eval(law, &domain);
            let (lo, hi) = match &c.domain {
                crate::model::ControlDomain::Real { lo, hi, .. } => (*lo, *hi),
                crate::model::ControlDomain::Set(vs) => (
                    vs.iter().copied().fold(f64::INFINITY, f64::min),
                    vs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                ),
            };
            (range.lo < lo || range.hi > hi).then(|| {
                format!(
                    "the law of behavior `{}` may set `{}` outside [{lo}, {hi}] (it ranges over [{}, {}] on the state box); where it does, the behavior takes no step: clamp the law, as in `clamp(..., {lo}, {hi})`",
                    b.name, c.name, range.lo, range.hi
                )
            })
        })
        .collect()
}

/// Warnings about a `dt` setting whose fastest step moves less than one cell along an axis
/// (interpolation then smears the value: on minimum-time problems a one-cell step can cost
/// over 10% of accuracy).
fn dt_warnings(model: &Model, ir: &KernelIr) -> Vec<String> {
    let (Some(dt), Some(_)) = (ir.dt, model.solve.dt) else {
        return Vec::new();
    };
    let reals: Vec<Option<RealAxis>> = ir.layout.axes.iter().map(|a| a.real).collect();
    flow_speeds(model, &reals)
        .iter()
        .zip(&ir.layout.axes)
        .filter_map(|(speed, a)| {
            let r = a.real?;
            let cells = dt * speed / r.step;
            (speed.is_finite() && *speed > 0.0 && cells < 1.0).then(|| {
                format!(
                    "dt {dt} moves the fastest flow of `{}` only {cells:.2} cells per step; a step of under a cell smears the value by interpolation (without `dt` the step crosses two cells)",
                    a.name
                )
            })
        })
        .collect()
}

/// The behaviors, and the flow steps of the `hold` ones (ids after `choices`).
fn lower_behaviors(
    model: &Model,
    choices: &[ChoiceIr],
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: Option<f64>,
) -> Result<(Vec<BehaviorIr>, Vec<ChoiceIr>), LowerError> {
    let mut steps_out: Vec<ChoiceIr> = Vec::new();
    let mut behaviors = Vec::new();
    // Guards and conditions over state values become expressions over grid indices.
    let rw = |e: &TExpr| flow::at_point(e, values, &[]);
    for b in &model.behaviors {
        let guard = rw(&b.guard.clone().unwrap_or(boolean(true)));
        match &b.body {
            BehaviorBody::Repeat { action, until } => behaviors.push(BehaviorIr {
                name: b.name.clone(),
                guard,
                steps: (0..model.modes.len())
                    .map(|m| {
                        choices
                            .iter()
                            .position(|c| {
                                c.mode == m && c.kind == ChoiceKind::Action && c.name == *action
                            })
                            .into_iter()
                            .collect()
                    })
                    .collect(),
                step_time: 1.0,
                until: rw(until),
            }),
            BehaviorBody::Hold {
                control,
                law,
                mode,
                until,
            } => {
                let dt = dt.ok_or_else(|| LowerError {
                    message: format!(
                        "behavior `{}` holds a control, but the model has no flow to run it under",
                        b.name
                    ),
                    span: b.span,
                })?;
                if let Some(m) = mode.filter(|m| model.modes[*m].flow.is_empty()) {
                    return Err(LowerError {
                        message: format!(
                            "behavior `{}` holds `{}` in mode `{}`, which has no flow",
                            b.name, model.controls[*control].name, model.modes[m].name
                        ),
                        span: b.span,
                    });
                }
                let law = rw(law);
                let mut per_mode = Vec::new();
                for mi in 0..model.modes.len() {
                    let runs_here =
                        mode.is_none_or(|m| m == mi) && !model.modes[mi].flow.is_empty();
                    if !runs_here {
                        per_mode.push(Vec::new());
                        continue;
                    }
                    if let Some((other, _)) = mode_controls(model, mi)
                        .into_iter()
                        .find(|(j, _)| j != control)
                    {
                        return Err(LowerError {
                            message: format!(
                                "behavior `{}` holds `{}`, but the flow or running cost of mode `{}` also reads the control `{}`, which the behavior does not set: a `hold` behavior sets one control, so run it only in modes that read no other (`in MODE`)",
                                b.name,
                                model.controls[*control].name,
                                model.modes[mi].name,
                                model.controls[other].name
                            ),
                            span: b.span,
                        });
                    }
                    let setting = ControlSetting {
                        levels: vec![None; model.controls.len()],
                        law: Some((*control, law.clone())),
                        name: format!("{}:step", b.name),
                        first_jump_only: true,
                    };
                    let mut ids = Vec::new();
                    for c in flow_step(model, mi, reals, values, dt, &setting) {
                        ids.push(choices.len() + steps_out.len());
                        steps_out.push(c);
                    }
                    per_mode.push(ids);
                }
                behaviors.push(BehaviorIr {
                    name: b.name.clone(),
                    guard,
                    steps: per_mode,
                    step_time: dt,
                    until: rw(until),
                });
            }
        }
    }
    Ok((behaviors, steps_out))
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
) -> Result<Vec<Option<TExpr>>, LowerError> {
    let mut out: Vec<Option<TExpr>> = vec![None; model.states.len()];
    for (v, u) in given {
        match u {
            Update::Expr(e) => out[v] = Some(e.clone()),
            Update::Any(a, _) => return Err(set_error(a.span)),
            Update::OneOf(vs) => {
                return Err(set_error(vs.first().map_or(Span::default(), |e| e.span)));
            }
        }
    }
    Ok(out)
}
