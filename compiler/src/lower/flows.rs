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
    for path in jumps::sequences(model, reals, mi, dt, first_only, end, moved)? {
        let mut guard = path.guard;
        for (v, a) in reals
            .iter()
            .enumerate()
            .filter_map(|(v, a)| a.map(|a| (v, a)))
        {
            if path.moved[v] {
                guard = and(guard, exprs::in_interval(&path.point[v], a));
            }
        }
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
            cost: add(grid::mul(real(dt), running.clone()), path.cost),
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
