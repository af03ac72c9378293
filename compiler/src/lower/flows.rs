//! Flow steps: per combination of control levels (or under a `hold` behavior's law), one
//! step of length `dt` integrated by the model's scheme from each grid point and
//! interpolated, one choice per sequence of jumps at the step's end; and the choice of `dt`.

use super::jumps;
use super::*;

pub(super) use crate::chains::{combinations, mode_controls};

/// One choice per combination of control levels: a flow step of length `dt`, interpolated.
pub(super) fn flow_choices(
    model: &Model,
    mi: usize,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: f64,
    choices: &mut Vec<ChoiceIr>,
) -> Result<(), LowerError> {
    let controls = mode_controls(model, mi);
    for levels in combinations(&controls, model.controls.len()) {
        let name = if controls.is_empty() {
            "flow".to_string()
        } else {
            controls
                .iter()
                .map(|(j, _)| {
                    let c = &model.controls[*j];
                    format!("{}={}", c.name, c.domain.show(levels[*j].unwrap_or(0.0)))
                })
                .collect::<Vec<_>>()
                .join(",")
        };
        let setting = ControlSetting {
            levels,
            laws: Vec::new(),
            name,
            first_jump_only: false,
        };
        choices.extend(flow_step(model, mi, reals, values, dt, &setting)?);
    }
    Ok(())
}

/// The controls of one flow step: fixed levels, and the controls set by a feedback law (each an
/// expression over the grid indices of the step's start, held over the step).
pub(super) struct ControlSetting {
    /// The level of each control (`None`: not read, or set by the law).
    pub(super) levels: Vec<Option<f64>>,
    /// `(control, law)` of each held control (none for the planner's own flow steps).
    pub(super) laws: Vec<(usize, GExpr)>,
    /// The choices' name (before any `:jump:` suffix).
    pub(super) name: String,
    /// Where several jumps hold at once, take the first declared (a behavior's fixed law)
    /// instead of offering each as a choice.
    pub(super) first_jump_only: bool,
}

/// The choices of one flow step of length `dt` under `setting`: one per sequence of jumps
/// that can happen at its end.
pub(super) fn flow_step(
    model: &Model,
    mi: usize,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: f64,
    setting: &ControlSetting,
) -> Result<Vec<ChoiceIr>, LowerError> {
    let mode = &model.modes[mi];
    let ctl = &setting.levels;
    let held = |e: GExpr| {
        setting
            .laws
            .iter()
            .fold(e, |e, (j, law)| grid::replace_control(&e, *j, law))
    };
    let coords = |e: &TExpr| held(grid::at_point(e, values, ctl));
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
                .map(|(_, e)| grid::with_controls(e, ctl))
        })
        .collect();
    // A held control keeps the law's value at the start over the whole step.
    let end: Vec<GExpr> = grid::integrate(model.solve.scheme, values, &rhs, dt)
        .into_iter()
        .map(held)
        .collect();
    let running = mode.running.as_ref().map_or(real(0.0), coords);
    let moved: Vec<bool> = (0..reals.len())
        .map(|i| flowing.iter().any(|(v, _)| *v == i))
        .collect();
    // A law outside its control's values does not give a step.
    let law_ok = setting.laws.iter().fold(boolean(true), |acc, (j, law)| {
        and(acc, law_allowed(&model.controls[*j].domain, law))
    });
    // Where the step ends, the jumps whose guards hold there happen (each sequence of
    // them is a choice of its own); without one, the end must stay in the mode's domain.
    // A step whose end is not a finite number stays allowed, so that the kernels evaluate
    // it and report the expression that failed instead of hiding it as infeasible.
    let broken = flowing.iter().fold(boolean(false), |acc, &(v, _)| {
        or(acc, exprs::not_finite(&end[v]))
    });
    let mut out = Vec::new();
    // The end on a `clamp` or `periodic` axis is brought back onto it before anything reads it.
    let end = grid::bound_point(end, reals, &moved);
    let first_only = setting.first_jump_only;
    for mut path in jumps::sequences(model, reals, mi, dt, first_only, end, moved)? {
        let mut guard = path.guard;
        let mut inside = boolean(true);
        for (v, a) in reals
            .iter()
            .enumerate()
            .filter_map(|(v, a)| a.map(|a| (v, a)))
        {
            if path.moved[v] {
                inside = and(inside, exprs::in_interval(&path.point[v], a));
            }
        }
        // The share of the step taken: all of it, or where a step leaves the box through the
        // target, the part up to where it leaves.
        let mut share = None;
        if path.suffix.is_empty() && exits_the_box(model, reals, &path.moved) {
            // A step that would leave the box through the target ends where it leaves it (the
            // first constrained axis it crosses, at the share `theta` of the step), if the
            // target holds there; it costs that share of the step. Without this, `x' = 1` on
            // [0, 1] with `target x >= 1` could never reach the target from the last cell.
            let theta = exit_share(values, &path.point, reals, &path.moved);
            let exit = exit_point(values, &path.point, reals, &path.moved, &theta);
            let target = model
                .targets
                .iter()
                .map(|t| t.guard.clone())
                .fold(boolean(false), or);
            let reached = grid::at_point(
                &hybridc_ir::kernel::within_cells(&target, reals),
                &exit,
                &[],
            );
            // The step lands at its end clamped onto the box: the exit point itself where one
            // axis is left (and the end itself where none is), on the target's face of the
            // box near it otherwise. (The exit point's own expression, through `theta`, is
            // several times the end's: the PRISM export, which has no shared values, grew
            // twentyfold with it.)
            path.point = clamp_onto_box(path.point, reals, &path.moved);
            share = Some(GExpr::new(
                GExprKind::if_(inside.clone(), real(1.0), theta),
                Type::Real,
            ));
            inside = or(inside, reached);
        }
        guard = and(guard, inside);
        if let Some(inv) = &model.modes[path.mode].invariant {
            guard = and(guard, grid::at_point(inv, &path.point, &[]));
        }
        if path.suffix.is_empty() {
            guard = or(guard, broken.clone());
        }
        guard = and(law_ok.clone(), guard);
        let axes: Vec<(usize, RealAxis)> = (0..reals.len())
            .filter(|&i| path.moved[i])
            .filter_map(|i| reals[i].map(|a| (i, a)))
            .collect();
        let branches = grid::corners(&axes, &path.point)
            .into_iter()
            .map(|c| {
                let mut updates: Vec<GExpr> = (0..reals.len())
                    .map(|i| match reals[i] {
                        Some(_) => grid::index(i),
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
            cost: add(
                match &share {
                    Some(share) => grid::mul(real(dt), grid::mul(share.clone(), running.clone())),
                    None => grid::mul(real(dt), running.clone()),
                },
                path.cost,
            ),
            discount,
            // Interpolation weights are non-negative and sum to 1 by construction.
            dynamic_probabilities: false,
            jumped: !path.suffix.is_empty(),
            renormalized: true,
            branches,
        });
    }
    Ok(out)
}

/// Whether a flow step moving the variables `moved` can leave the state box on a
/// constrained axis in a model with a target (where it may end in the target instead).
fn exits_the_box(model: &Model, reals: &[Option<RealAxis>], moved: &[bool]) -> bool {
    !model.targets.is_empty()
        && reals
            .iter()
            .zip(moved)
            .any(|(a, &m)| m && a.is_some_and(|a| a.boundary == grid::Boundary::Constrained))
}

/// The point `p` with each moved variable of a constrained axis clamped onto its interval
/// (the same point where it lies inside; a NaN stays NaN, for the kernels to report).
fn clamp_onto_box(p: Vec<GExpr>, reals: &[Option<RealAxis>], moved: &[bool]) -> Vec<GExpr> {
    p.into_iter()
        .enumerate()
        .map(|(v, x)| match reals[v] {
            Some(a) if moved[v] && a.boundary == grid::Boundary::Constrained => {
                let clamp = grid::RealAxis {
                    boundary: grid::Boundary::Clamp,
                    ..a
                };
                grid::bound(x, clamp)
            }
            _ => x,
        })
        .collect()
}

/// The share of a flow step from the grid point `start` to `end` taken before it first leaves
/// the box on a constrained axis of a moved variable: `min_v (bound_v - x0_v) / (x1_v - x0_v)`
/// over the axes it leaves, 1 where it leaves none (a NaN end gives NaN, for the kernels to
/// report).
fn exit_share(start: &[GExpr], end: &[GExpr], reals: &[Option<RealAxis>], moved: &[bool]) -> GExpr {
    let cmp = |op, a: &GExpr, b: f64| hybridc_ir::build::binary(op, a.clone(), real(b), Type::Bool);
    let div = |a, b| hybridc_ir::build::binary(BinOp::Div, a, b, Type::Real);
    let mut theta: Option<GExpr> = None;
    for (v, a) in reals.iter().enumerate() {
        let Some(a) = a.filter(|a| moved[v] && a.boundary == grid::Boundary::Constrained) else {
            continue;
        };
        let (x0, x1) = (&start[v], &end[v]);
        let to = |bound: f64| {
            div(
                grid::sub(real(bound), x0.clone()),
                grid::sub(x1.clone(), x0.clone()),
            )
        };
        let below = GExpr::new(
            GExprKind::if_(cmp(BinOp::Lt, x1, a.lo), to(a.lo), real(1.0)),
            Type::Real,
        );
        let t = GExpr::new(
            GExprKind::if_(cmp(BinOp::Gt, x1, a.hi()), to(a.hi()), below),
            Type::Real,
        );
        theta = Some(match theta {
            Some(m) => GExpr::new(GExprKind::call(crate::model::Func::Min, [m, t]), Type::Real),
            None => t,
        });
    }
    theta.unwrap_or_else(|| real(1.0))
}

/// The point at the share `theta` of the step from `start` to `end` for each moved variable
/// (`end` itself on a `periodic` axis, whose end may have wrapped), kept inside the interval
/// of a constrained axis (the crossing of its bound can round just past it); the other
/// variables as in `end`.
fn exit_point(
    start: &[GExpr],
    end: &[GExpr],
    reals: &[Option<RealAxis>],
    moved: &[bool],
    theta: &GExpr,
) -> Vec<GExpr> {
    end.iter()
        .enumerate()
        .map(|(v, x1)| match reals[v] {
            Some(a) if moved[v] && a.boundary != grid::Boundary::Periodic => {
                let x0 = &start[v];
                let at = add(
                    x0.clone(),
                    grid::mul(theta.clone(), grid::sub(x1.clone(), x0.clone())),
                );
                let inside = grid::RealAxis {
                    boundary: grid::Boundary::Clamp,
                    ..a
                };
                grid::bound(at, inside)
            }
            _ => x1.clone(),
        })
        .collect()
}

/// Where a feedback law's value is one of its control's values: inside `[lo, hi]` for a real
/// control, equal to a member for a finite set (false where the law is not a finite number).
pub(super) fn law_allowed(domain: &crate::model::ControlDomain, law: &GExpr) -> GExpr {
    let cmp = |op: BinOp, x: &GExpr, v: f64| GExpr {
        kind: GExprKind::binary(op, x.clone(), real(v)),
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
/// step (bounded over the state box for every control level; see [`crate::chains::time_step`]).
pub(super) fn flow_dt(model: &Model) -> Result<f64, LowerError> {
    crate::chains::time_step(model).ok_or_else(|| {
        // No bound found: either some speed is unbounded, or every flow stands still (a
        // speed of 0 sets no time step either).
        let still = crate::chains::flow_speeds(model)
            .iter()
            .all(|speed| *speed == 0.0);
        let message = if still {
            "the flows never move (every speed is 0 at every grid point and control level), so \
             no speed sets the time step: set `dt` in the solve block"
        } else {
            "cannot bound the speed of the flows to choose a time step: set `dt` in the solve block"
        };
        LowerError {
            message: message.into(),
            span: Span::default(),
        }
    })
}
