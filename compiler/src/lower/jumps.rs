//! Autonomous jumps: the sequences of jumps that can follow a flow step (each its own
//! choice, at most [`MAX_JUMP_CHAIN`] deep, those of [`crate::chains`]: a sequence whose
//! guards cannot hold together is not built) and, in a mode without a flow, urgent jumps.

use super::*;
use crate::chains::Chain;

/// Most jumps one instant may chain (the Zeno check rules out cycles at no cost; this bounds
/// the rest). The size estimate counts the sequences with the same bound.
pub use crate::chains::MAX_JUMP_CHAIN;

/// A sequence of autonomous jumps from the end of a flow step.
pub(super) struct JumpPath {
    /// `:jump:NAME...` for the choice's name (empty: no jump).
    pub(super) suffix: String,
    /// When this sequence happens (bool, over the grid indices of the start state).
    pub(super) guard: GExpr,
    /// The mode it lands in.
    pub(super) mode: usize,
    /// The landing point: each variable's value.
    pub(super) point: Vec<GExpr>,
    /// Which variables may be off the grid there (flowed or reset).
    pub(super) moved: Vec<bool>,
    /// The jumps' costs.
    pub(super) cost: GExpr,
}

/// The jump sequences that can follow a flow step of length `dt` in mode `mi` ending at
/// `end` (the variables `moved` off the grid), those of [`crate::chains::chains`]; an error
/// where there are more than a mode may have (the size estimate refuses such a model first).
pub(super) fn sequences(
    model: &Model,
    reals: &[Option<RealAxis>],
    mi: usize,
    dt: f64,
    first_only: bool,
    end: Vec<GExpr>,
    moved: Vec<bool>,
) -> Result<Vec<JumpPath>, LowerError> {
    let limit = crate::estimate::MAX_CHOICES_PER_MODE;
    let tree = crate::chains::chains(model, mi, dt, limit);
    if tree.truncated {
        let mode = &model.modes[mi];
        return Err(LowerError {
            message: format!(
                "mode `{}` has more than {limit} sequences of jumps after a flow step",
                mode.name
            ),
            span: mode.span,
        });
    }
    let step = Step {
        model,
        reals,
        first_only,
    };
    let first = (tree.can_follow.as_slice(), tree.roots.as_slice());
    Ok(step.paths(mi, first, end, moved, 0))
}

/// The jump sequences of one flow step.
struct Step<'a> {
    model: &'a Model,
    /// Each variable's real axis (`None` for an int): a reset value is passed through its
    /// [`grid::bound`].
    reals: &'a [Option<RealAxis>],
    /// Where several jumps hold at once, only the first declared happens (a behavior's law).
    first_only: bool,
}

impl Step<'_> {
    /// Every sequence of jumps from `point` in mode `mi` among `chains`: none (when no jump
    /// guard holds there) or a jump whose guard holds followed by the sequences from its
    /// landing point. Only the guards of the jumps in `can_follow` are tested (the others
    /// are false wherever the sequence so far can happen).
    fn paths(
        &self,
        mi: usize,
        (can_follow, chains): (&[usize], &[Chain]),
        point: Vec<GExpr>,
        moved: Vec<bool>,
        depth: usize,
    ) -> Vec<JumpPath> {
        let at = |e: &TExpr, p: &[GExpr]| grid::at_point(e, p, &[]);
        let mode = &self.model.modes[mi];
        let holds: Vec<Option<GExpr>> = mode
            .jumps
            .iter()
            .enumerate()
            .map(|(ji, j)| {
                can_follow
                    .contains(&ji)
                    .then(|| at(j.guard.as_ref().unwrap_or(&boolean(true)), &point))
            })
            .collect();
        let none = holds
            .iter()
            .flatten()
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
        for chain in chains {
            let j = &mode.jumps[chain.jump];
            // Under `first_only`, a jump happens only where no jump declared before it holds.
            let holds_here = holds[chain.jump].clone().unwrap_or(boolean(false));
            let first = if self.first_only {
                let earlier = holds[..chain.jump]
                    .iter()
                    .flatten()
                    .cloned()
                    .fold(boolean(false), or);
                and(not(earlier), holds_here)
            } else {
                holds_here
            };
            let mut landing = point.clone();
            let mut landed_moved = moved.clone();
            for (v, u) in &j.resets {
                if let Update::Expr(e) = u {
                    landing[*v] = match self.reals[*v] {
                        Some(a) => grid::bound(at(e, &point), a),
                        None => at(e, &point),
                    };
                    landed_moved[*v] = true;
                }
            }
            let cost = j.cost.as_ref().map_or(real(0.0), |c| at(c, &point));
            let next = (chain.can_follow.as_slice(), chain.children.as_slice());
            let subs = self.paths(j.target, next, landing, landed_moved, depth + 1);
            for sub in subs {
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
}

/// The urgent jumps of mode `mi` (which has no flow): where one's guard holds it must be taken
/// at once, so there the enabled jumps are the only choices (the mode's other choices, from
/// `first` on, are disallowed there).
pub(super) fn urgent_jumps(
    g: &Lowering,
    mi: usize,
    first: usize,
    choices: &mut Vec<ChoiceIr>,
) -> Result<(), LowerError> {
    let mode = &g.model.modes[mi];
    let urgent = mode
        .jumps
        .iter()
        .map(|j| g.rw(&j.guard.clone().unwrap_or(boolean(true))))
        .fold(boolean(false), or);
    for c in &mut choices[first..] {
        c.guard = and(c.guard.clone(), not(urgent.clone()));
    }
    for j in &mode.jumps {
        super::switches::lower_switch(g, mi, j, "jump", choices)?;
    }
    Ok(())
}
