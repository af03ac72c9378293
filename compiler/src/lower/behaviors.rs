//! Behaviors: `repeat ACTION until COND` steps with the action's choice; `hold CONTROL = LAW
//! until COND` gets flow steps of its own under the law (ids after the choices').

use super::flows::{ControlSetting, flow_step, mode_controls};
use super::*;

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
                    for c in flow_step(model, mi, reals, values, dt, &setting)? {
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
