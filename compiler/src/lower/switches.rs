//! Controlled switches (and the urgent jumps of modes without a flow, lowered the same way):
//! one choice per combination of the destinations their resets offer; a real landing point
//! is interpolated on the grid.

use super::*;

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
pub(super) fn lower_switch(
    g: &Lowering,
    mi: usize,
    sw: &crate::model::Jump,
    prefix: &str,
    choices: &mut Vec<ChoiceIr>,
) -> Result<(), LowerError> {
    let n = g.reals.len();
    let (options, set_vars) = destinations(g, sw)?;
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
        choices.push(switch_choice(
            g, mi, sw, prefix, &options, &set_vars, &combo,
        ));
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

/// The destinations of each variable (a variable not reset keeps its value), and the
/// variables reset to a set.
fn destinations(
    g: &Lowering,
    sw: &crate::model::Jump,
) -> Result<(Vec<Vec<Dest>>, Vec<usize>), LowerError> {
    let mut options: Vec<Vec<Dest>> = (0..g.reals.len())
        .map(|i| vec![Dest::Value(g.values[i].clone())])
        .collect();
    let mut set_vars = Vec::new();
    for (v, u) in &sw.resets {
        options[*v] = match u {
            Update::Expr(e) => vec![Dest::Value(g.rw(e))],
            Update::OneOf(es) => {
                set_vars.push(*v);
                es.iter().map(|e| Dest::Value(g.rw(e))).collect()
            }
            Update::Any(a, b) => {
                set_vars.push(*v);
                match g.reals[*v] {
                    Some(ax) => any_on_real_axis(g, ax, a, b),
                    None => any_on_int_axis(g, *v, a, b, sw)?,
                }
            }
        };
    }
    Ok((options, set_vars))
}

/// The grid points of a real axis in `[a, b]`: a grid point counts as inside when it is within
/// a billionth of a cell of the interval (`x + 0.6` and the grid point 4.6 must not part over
/// the last bit of their roundings).
fn any_on_real_axis(g: &Lowering, ax: RealAxis, a: &TExpr, b: &TExpr) -> Vec<Dest> {
    let eps = ax.step * 1e-9;
    let lo = add(to_real(g.rw(a)), real(-eps));
    let hi = add(to_real(g.rw(b)), real(eps));
    (0..ax.points)
        .map(|k| {
            let c = real(ax.lo + ax.step * k as f64);
            let member = and(
                compare(BinOp::Le, lo.clone(), c.clone()),
                compare(BinOp::Le, c, hi.clone()),
            );
            Dest::GridPoint(k, member)
        })
        .collect()
}

/// The values of int variable `v` in `[a, b]`.
fn any_on_int_axis(
    g: &Lowering,
    v: usize,
    a: &TExpr,
    b: &TExpr,
    sw: &crate::model::Jump,
) -> Result<Vec<Dest>, LowerError> {
    let ax = &g.model.states[v];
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
    Ok((lo..=hi)
        .map(|k| {
            let c = hybridc_ir::build::int(k);
            let member = and(
                compare(BinOp::Le, g.rw(a), c.clone()),
                compare(BinOp::Le, c, g.rw(b)),
            );
            Dest::GridPoint((k - lo) as u64, member)
        })
        .collect())
}

/// The choice of one combination of destinations (`combo[i]` indexes `options[i]`).
fn switch_choice(
    g: &Lowering,
    mi: usize,
    sw: &crate::model::Jump,
    prefix: &str,
    options: &[Vec<Dest>],
    set_vars: &[usize],
    combo: &[usize],
) -> ChoiceIr {
    let model = g.model;
    let n = g.reals.len();
    let mut guard = g.rw(&sw.guard.clone().unwrap_or(boolean(true)));
    let mut at: Vec<GExpr> = g.values.clone();
    let mut exact: Vec<Option<u64>> = vec![None; n];
    let mut moved: Vec<(usize, RealAxis)> = Vec::new();
    let mut label = Vec::new();
    for i in 0..n {
        match &options[i][combo[i]] {
            Dest::Value(e) => {
                at[i] = e.clone();
                let reset = sw.resets.iter().any(|(v, _)| *v == i);
                if let (true, Some(ax)) = (reset, g.reals[i]) {
                    at[i] = grid::bound(e.clone(), ax);
                    guard = and(guard, exprs::in_interval(&at[i], ax));
                    moved.push((i, ax));
                }
                if set_vars.contains(&i) {
                    label.push(format!("{}#{}", model.states[i].name, combo[i] + 1));
                }
            }
            Dest::GridPoint(k, member) => {
                guard = and(guard, member.clone());
                exact[i] = Some(*k);
                let shown = match g.reals[i] {
                    Some(ax) => hybridc_ir::num::grid_point(&ax, *k as i64),
                    None => format!("{}", model.states[i].domain_lo() + *k as i64),
                };
                label.push(format!("{}={shown}", model.states[i].name));
            }
        }
    }
    let branches = landing_branches(g, sw, &moved, &at, &exact);
    let name = if label.is_empty() {
        format!("{prefix}:{}", sw.name)
    } else {
        format!("{prefix}:{}[{}]", sw.name, label.join(","))
    };
    ChoiceIr {
        name,
        kind: ChoiceKind::Switch,
        mode: mi,
        guard,
        cost: g.rw(&sw.cost.clone().unwrap_or(real(0.0))),
        discount: 1.0,
        dynamic_probabilities: false,
        jumped: false,
        renormalized: true,
        branches,
    }
}

/// The branches of a landing point `at`: the corners of its interpolation along the axes in
/// `moved`, exact grid points where `exact` gives one, unchanged real axes staying.
fn landing_branches(
    g: &Lowering,
    sw: &crate::model::Jump,
    moved: &[(usize, RealAxis)],
    at: &[GExpr],
    exact: &[Option<u64>],
) -> Vec<BranchIr> {
    let model = g.model;
    grid::corners(moved, at)
        .into_iter()
        .map(|c| {
            let mut updates: Vec<GExpr> = (0..g.reals.len())
                .map(|i| match (exact[i], g.reals[i]) {
                    (Some(k), Some(_)) => hybridc_ir::build::int(k as i64),
                    (Some(k), None) => {
                        hybridc_ir::build::int(k as i64 + model.states[i].domain_lo())
                    }
                    (None, Some(_)) => grid::index(i),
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
        .collect()
}
