//! Warnings about a lowered model, as diagnostics: W0003 (a `dt` under a cell), W0004 (a
//! flow step that leaps over a jump set), W0005 (a feedback law that may leave its control's
//! values), W0007 (a per-step discount on flows whose step the grid chooses).

use super::*;
use crate::chains::flow_speeds;
use crate::diagnostic::{Diagnostic, codes};

/// The warnings about a lowered model: a `dt` that moves less than a cell (at the model's
/// name: the setting has no span of its own), a flow step that leaps over a jump set (at the
/// jump), a feedback law that may leave its control's values (at the behavior).
pub fn warnings(model: &Model, ir: &KernelIr) -> Vec<Diagnostic> {
    let mut out: Vec<Diagnostic> = dt_warnings(model, ir)
        .into_iter()
        .map(|m| {
            Diagnostic::warning(codes::SMALL_STEP, m, Span::default())
                .with_help("leave `dt` out of the solve block, or make it larger")
        })
        .collect();
    for (span, m) in crate::dynamics::leap_warnings(model, ir) {
        out.push(
            Diagnostic::warning(codes::JUMP_LEAP, m, span).with_label("this jump can be missed"),
        );
    }
    for (m, span) in law_warnings(model, ir) {
        out.push(Diagnostic::warning(codes::LAW_RANGE, m, span).with_label("this law"));
    }
    if let Some((m, help)) = step_discount_warning(model, ir) {
        out.push(
            Diagnostic::warning(codes::STEP_DISCOUNT, m, model.discount_span)
                .with_label("a discount per flow step")
                .with_help(help),
        );
    }
    out
}

/// A warning about `discount FACTOR` on flows whose `dt` the grid chooses: the factor applies
/// per flow step, so refining the grid shortens the step and weakens the discount per unit
/// time (a newcomer's `discount 0.9` gave V(1) = 0.666 on 41 points and 0.123 on 321).
fn step_discount_warning(model: &Model, ir: &KernelIr) -> Option<(String, String)> {
    let Discount::Factor(f) = model.discount else {
        return None;
    };
    let dt = ir
        .dt
        .filter(|_| model.solve.dt.is_none() && f < 1.0 && model.has_flows())?;
    let rate = -f.ln() / dt;
    let show = |x: f64| hybridc_ir::num::Precision::Readable.show(x);
    Some((
        format!(
            "`discount {}` discounts each flow step, and the grid chooses the step (dt = {} \
             here): that is a rate of {} per unit time, which changes when the grid does",
            show(f),
            show(dt),
            show(rate)
        ),
        format!(
            "for a discount per unit time write `discount rate {}` (the same discount at this \
             grid); or set `dt` in the solve block to fix the step",
            show(rate)
        ),
    ))
}

/// Warnings about a `hold` behavior whose law may leave its control's range over the state
/// box (by interval arithmetic, so possibly where it does not): where it does, the behavior
/// takes no step.
fn law_warnings(model: &Model, ir: &KernelIr) -> Vec<(String, Span)> {
    if ir.behaviors.is_empty() {
        return Vec::new();
    }
    let domain = crate::interval::domain_box(model);
    let mut out = Vec::new();
    for b in &model.behaviors {
        let BehaviorBody::Hold { controls, laws, .. } = &b.body else {
            continue;
        };
        for (control, law) in controls.iter().zip(laws) {
            let c = &model.controls[*control];
            let range = crate::interval::eval(law, &domain);
            let (lo, hi) = match &c.domain {
                crate::model::ControlDomain::Real { lo, hi, .. } => (*lo, *hi),
                crate::model::ControlDomain::Set(vs) => (
                    vs.iter().copied().fold(f64::INFINITY, f64::min),
                    vs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                ),
            };
            if range.lo < lo || range.hi > hi {
                let m = format!(
                    "the law of behavior `{}` may set `{}` outside [{lo}, {hi}] (it ranges over [{}, {}] on the state box); where it does, the behavior takes no step: clamp the law, as in `clamp(..., {lo}, {hi})`",
                    b.name, c.name, range.lo, range.hi
                );
                out.push((m, law.span));
            }
        }
    }
    out
}

/// Warnings about a `dt` setting whose fastest step moves less than one cell along an axis
/// (interpolation then smears the value: on minimum-time problems a one-cell step can cost
/// over 10% of accuracy).
fn dt_warnings(model: &Model, ir: &KernelIr) -> Vec<String> {
    let (Some(dt), Some(_)) = (ir.dt, model.solve.dt) else {
        return Vec::new();
    };
    flow_speeds(model)
        .iter()
        .zip(&ir.layout.axes)
        .filter_map(|(speed, a)| {
            let r = a.real?;
            let cells = dt * speed / r.step;
            let dt = hybridc_ir::num::Precision::Readable.show(dt);
            (speed.is_finite() && *speed > 0.0 && cells < 1.0).then(|| {
                format!(
                    "dt {dt} moves the fastest flow of `{}` only {cells:.2} cells per step; a step of under a cell smears the value by interpolation (without `dt` the step crosses two cells)",
                    a.name
                )
            })
        })
        .collect()
}
