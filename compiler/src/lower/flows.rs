//! Flow steps: per combination of control levels (or under a `hold` behavior's law), one
//! step of length `dt` integrated by the model's scheme from each grid point and
//! interpolated, one choice per sequence of jumps at the step's end; and the choice of `dt`.

use super::jumps::jump_paths;
use super::*;

/// The controls a mode's flow and running cost read, with their values.
pub(super) fn mode_controls(model: &Model, mi: usize) -> Vec<(usize, Vec<f64>)> {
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
pub(super) fn combinations(controls: &[(usize, Vec<f64>)], n: usize) -> Vec<Vec<Option<f64>>> {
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

/// One choice per combination of control levels: a flow step of length `dt`, interpolated.
pub(super) fn flow_choices(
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
pub(super) struct ControlSetting {
    /// The level of each control (`None`: not read, or set by the law).
    pub(super) levels: Vec<Option<f64>>,
    /// `(control, law)`.
    pub(super) law: Option<(usize, GExpr)>,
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
) -> Vec<ChoiceIr> {
    let mode = &model.modes[mi];
    let ctl = &setting.levels;
    let held = |e: GExpr| match &setting.law {
        Some((j, law)) => grid::replace_control(&e, *j, law),
        None => e,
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
    let law_ok = match &setting.law {
        Some((j, law)) => law_allowed(&model.controls[*j].domain, law),
        None => boolean(true),
    };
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
    for path in jump_paths(model, reals, mi, end, moved, 0, first_only) {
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
    out
}

/// Where a feedback law's value is one of its control's values: inside `[lo, hi]` for a real
/// control, equal to a member for a finite set (false where the law is not a finite number).
pub(super) fn law_allowed(domain: &crate::model::ControlDomain, law: &GExpr) -> GExpr {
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

/// The fastest speed of each real axis's flow over the state box, at any control level
/// (infinite where interval arithmetic cannot bound it).
pub(super) fn flow_speeds(model: &Model, reals: &[Option<RealAxis>]) -> Vec<f64> {
    let domain = crate::interval::domain_box(model);
    let mut fastest = vec![0.0f64; reals.len()];
    for (mi, mode) in model.modes.iter().enumerate() {
        for ctl in combinations(&mode_controls(model, mi), model.controls.len()) {
            for (v, e) in &mode.flow {
                let rate = crate::interval::eval(&grid::with_controls(e, &ctl), &domain);
                fastest[*v] = fastest[*v].max(rate.lo.abs().max(rate.hi.abs()));
            }
        }
    }
    fastest
}

/// The time step: the `dt` setting, or one that lets the fastest flow cross two cells per
/// step (bounded over the state box for every control level).
pub(super) fn flow_dt(model: &Model, reals: &[Option<RealAxis>]) -> Result<f64, LowerError> {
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
