//! Behaviors: `repeat ACTION until COND` steps with the action's choice; `hold CONTROLS = LAW
//! until COND` gets flow steps of its own under the law (ids after the choices'), and a law
//! over `time` one set of them per step of its run (the law at that step's start time).

use super::flows::{ControlSetting, flow_step, mode_controls};
use super::*;
use crate::model::Behavior;
use hybridc_ir::expr::ValueSpace;

/// The behaviors, and the flow steps of the `hold` ones (ids after `choices`).
pub(super) fn lower_behaviors(
    model: &Model,
    choices: &[ChoiceIr],
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: Option<f64>,
) -> Result<(Vec<BehaviorIr>, Vec<ChoiceIr>), LowerError> {
    let mut steps_out: Vec<ChoiceIr> = Vec::new();
    let mut behaviors = Vec::new();
    // Guards and conditions over state values become expressions over grid indices.
    let rw = |e: &TExpr| grid::at_point(e, values, &[]);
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
                schedule: Vec::new(),
                step_time: 1.0,
                until: rw(until),
            }),
            BehaviorBody::Hold {
                controls,
                laws,
                mode,
                until,
                horizon,
                ..
            } => {
                let hold = Hold {
                    controls,
                    laws,
                    mode: *mode,
                    horizon: *horizon,
                };
                let (steps, schedule, dt) = hold_steps(
                    model,
                    b,
                    &hold,
                    reals,
                    values,
                    dt,
                    choices.len(),
                    &mut steps_out,
                )?;
                behaviors.push(BehaviorIr {
                    name: b.name.clone(),
                    guard,
                    steps,
                    schedule,
                    step_time: dt,
                    until: rw(until),
                });
            }
        }
    }
    Ok((behaviors, steps_out))
}

/// The parts of a `hold` behavior that lowering reads.
struct Hold<'a> {
    controls: &'a [usize],
    laws: &'a [TExpr],
    mode: Option<usize>,
    horizon: Option<(f64, bool)>,
}

/// The flow steps of `hold` behavior `b` (appended to `steps_out`, ids from `first_id`): per
/// mode its step choices, the schedule of a law over `time` (per step of the run, per mode)
/// and the step's length.
#[allow(clippy::too_many_arguments)]
fn hold_steps(
    model: &Model,
    b: &Behavior,
    hold: &Hold<'_>,
    reals: &[Option<RealAxis>],
    values: &[GExpr],
    dt: Option<f64>,
    first_id: usize,
    steps_out: &mut Vec<ChoiceIr>,
) -> Result<StepSets, LowerError> {
    let fail = |message: String| LowerError {
        message,
        span: b.span,
    };
    let names = || {
        let n: Vec<&str> = hold
            .controls
            .iter()
            .map(|c| model.controls[*c].name.as_str())
            .collect();
        n.join("`, `")
    };
    let (dt, phases) = step_and_phases(model, b, hold, dt)?;
    let runs_in: Vec<bool> = (0..model.modes.len())
        .map(|mi| hold.mode.is_none_or(|m| m == mi) && !model.modes[mi].flow.is_empty())
        .collect();
    for mi in (0..model.modes.len()).filter(|&mi| runs_in[mi]) {
        if let Some((other, _)) = mode_controls(model, mi)
            .into_iter()
            .find(|(j, _)| !hold.controls.contains(j))
        {
            return Err(fail(format!(
                "behavior `{}` holds `{}`, but the flow or running cost of mode `{}` also reads the control `{}`, which the behavior does not set: hold it too (`hold ({}, {}) = (..., ...)`), or run the behavior only in modes that read no other (`in MODE`)",
                b.name,
                names(),
                model.modes[mi].name,
                model.controls[other].name,
                names().replace('`', ""),
                model.controls[other].name
            )));
        }
    }
    let mut schedule = Vec::new();
    for k in 0..phases {
        let laws = laws_at(hold, values, k as f64 * dt);
        let mut per_mode = Vec::new();
        for (mi, &runs) in runs_in.iter().enumerate() {
            let mut ids = Vec::new();
            if runs {
                let setting = ControlSetting {
                    levels: vec![None; model.controls.len()],
                    laws: laws.clone(),
                    name: match phases {
                        1 => format!("{}:step", b.name),
                        _ => format!("{}:step{k}", b.name),
                    },
                    first_jump_only: true,
                };
                for c in flow_step(model, mi, reals, values, dt, &setting)? {
                    ids.push(first_id + steps_out.len());
                    steps_out.push(c);
                }
            }
            per_mode.push(ids);
        }
        schedule.push(per_mode);
    }
    let steps = schedule[0].clone();
    if hold.horizon.is_none() {
        schedule.clear();
    }
    Ok((steps, schedule, dt))
}

/// The step length of `hold` behavior `b` and the number of its schedule's steps (1 for a
/// law that does not read `time`): the model must have a flow, `in MODE` one, and the laws
/// must be derived.
fn step_and_phases(
    model: &Model,
    b: &Behavior,
    hold: &Hold<'_>,
    dt: Option<f64>,
) -> Result<(f64, u64), LowerError> {
    let fail = |message: String| LowerError {
        message,
        span: b.span,
    };
    let names = || {
        let n: Vec<&str> = hold
            .controls
            .iter()
            .map(|c| model.controls[*c].name.as_str())
            .collect();
        n.join("`, `")
    };
    let dt = dt.ok_or_else(|| {
        fail(format!(
            "behavior `{}` holds a control, but the model has no flow to run it under",
            b.name
        ))
    })?;
    if let Some(m) = hold.mode.filter(|m| model.modes[*m].flow.is_empty()) {
        return Err(fail(format!(
            "behavior `{}` holds `{}` in mode `{}`, which has no flow",
            b.name,
            names(),
            model.modes[m].name
        )));
    }
    if hold.laws.len() != hold.controls.len() {
        return Err(fail(format!(
            "the law of behavior `{}` was not derived (an `lqr` law is derived by the front end)",
            b.name
        )));
    }
    let phases = match hold.horizon {
        None => 1,
        Some(h) => crate::chains::schedule_len(h, dt).ok_or_else(|| {
            fail(format!(
                "the law of behavior `{}` reads `time`, and its run of {} time units takes more than {} steps of dt {}, one flow step each: shorten the run or raise `dt`",
                b.name,
                h.0,
                crate::chains::MAX_SCHEDULE,
                dt
            ))
        })?,
    };
    Ok((dt, phases))
}

/// The held controls' laws at `time = t`, over grid coordinates.
fn laws_at(hold: &Hold<'_>, values: &[GExpr], t: f64) -> Vec<(usize, GExpr)> {
    hold.controls
        .iter()
        .zip(hold.laws)
        .map(|(c, law)| {
            let at_t = law
                .rewrite(&mut |x| matches!(x.kind, TExprKind::Time).then(|| real::<ValueSpace>(t)));
            (*c, grid::at_point(&at_t, values, &[]))
        })
        .collect()
}

/// A `hold` behavior's step choices per mode, its schedule and the step's length.
type StepSets = (Vec<Vec<usize>>, Vec<Vec<Vec<usize>>>, f64);
