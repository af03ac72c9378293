//! Discrete actions: one choice each, its branches updating int variables (a real variable
//! changes only through flows and resets, so it keeps its grid index).

use super::*;

/// The actions of mode `mi`, in declaration order, appended to `choices`.
pub(super) fn lower_actions(
    g: &Lowering,
    mi: usize,
    choices: &mut Vec<ChoiceIr>,
) -> Result<(), LowerError> {
    let model = g.model;
    let mode = &model.modes[mi];
    let running = g.rw(&mode.running.clone().unwrap_or(real(0.0)));
    for a in &mode.actions {
        let branches = a
            .branches
            .iter()
            .map(|b| {
                if let Some((v, _)) = b.updates.iter().find(|(v, _)| g.reals[*v].is_some()) {
                    return Err(LowerError {
                        message: format!(
                            "action `{}` assigns the real variable `{}`: real state changes through flows and resets of jumps and switches",
                            a.name, model.states[*v].name
                        ),
                        span: a.span,
                    });
                }
                Ok(BranchIr {
                    probability: g.rw(&b.probability),
                    to_mode: mi,
                    // A real variable keeps its grid index (actions cannot assign one); the
                    // int updates read real variables as their points.
                    updates: full_updates(model, b.updates.iter().map(|(v, u)| (*v, u)))?
                        .iter()
                        .enumerate()
                        .map(|(i, u)| match u {
                            Some(u) => g.rw(u),
                            None => grid::index(i),
                        })
                        .collect(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        choices.push(ChoiceIr {
            name: a.name.clone(),
            kind: ChoiceKind::Action,
            mode: mi,
            guard: g.rw(&a.guard.clone().unwrap_or(boolean(true))),
            cost: add(g.rw(&a.cost.clone().unwrap_or(real(0.0))), running.clone()),
            discount: g.beta,
            dynamic_probabilities: a
                .branches
                .iter()
                .any(|b| b.probability.constant().is_none()),
            jumped: false,
            renormalized: false,
            branches,
        });
    }
    Ok(())
}

/// A destination set where only a plain update is allowed.
pub(super) fn set_error(span: Span) -> LowerError {
    LowerError {
        message: "destination sets (`any in`, `one of`) are not implemented yet in this version"
            .into(),
        span,
    }
}

/// The update of every variable: `Some` where the branch assigns it, `None` where it stays.
pub(super) fn full_updates<'a>(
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
