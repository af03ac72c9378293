//! The state-constrained feasible set of a model with interpolated steps.
//!
//! Input: a model some of whose choices are [`Model::renormalized`] (interpolated steps of a
//! gridded flow model). Output: the states that are feasible under the state constraint, the
//! set the solvers start their qualitative pre-pass from.
//!
//! # The rule
//!
//! Let `p(s)` be the largest probability, over policies, that the *interpolation chain* (each
//! interpolated step moves to a corner with its interpolation weight as the probability; a
//! step that leaves the state box is not allowed) reaches a target or leaves through a
//! discount (a step with discount `b` ends the run with probability `1 - b`) before it is
//! stuck where no choice is allowed. A state is feasible when `p(s) >= 1/2`
//! ([`STAY_PROBABILITY`]): when at least half of the chain's trajectories from it keep to the
//! constraint. The interpolation chain spreads a trajectory by about a cell per step on both
//! sides of the true one, so the median trajectory follows the true dynamics and the level
//! set `p = 1/2` converges to the edge of the true feasible set as the grid is refined (on
//! the minimum-time double integrator it is within 0.02, 0.02, 0.010 and 0.0055 of it at 41,
//! 81, 161 and 321 points per axis). A rule that decides each step by its corners alone (the
//! step infeasible as soon as one corner is, or as soon as the feasible corners carry less
//! than half the weight) makes an error of a cell at the edge at every step, which adds up
//! over the `1 / dt` steps of a trajectory and does not converge.
//!
//! `p` is the value of a derived maximization model: each choice pays `1 - discount`, a
//! target is worth 1, and a choice "give up" (worth 0) is allowed everywhere so that a state
//! whose every choice leaves the box is worth 0 instead of infeasible. A model may offer a
//! compiled version ([`Model::stay_probability`]); otherwise [`StayProbability`] evaluates it
//! through [`Model::successors`].
//!
//! Invariants: the set does not depend on the thread count; a target is always feasible.

use crate::model::{Model, ModelError, NO_CHOICE, Objective, Step, stay_solved};
use crate::relative_change;
use crate::solve::{Ctx, Phase, SolveError, SolveOptions};
use crate::sweep::{Clamp, Sweeper};
use crate::vi::iterate;

/// The least probability of keeping to the constraint at a feasible state.
pub const STAY_PROBABILITY: f64 = 0.5;

/// Residual to which the stay probability is solved.
const STAY_TOLERANCE: f64 = 1e-7;

/// Whether some choice of `model` is interpolated.
pub(crate) fn has_renormalized(model: &dyn Model) -> bool {
    (0..model.num_choices() as u32).any(|c| model.renormalized(c))
}

/// The feasible set of a model with interpolated choices ([`STAY_PROBABILITY`] of the
/// stay-probability model), `None` for a model without. Runs in the caller's thread pool,
/// with the same block size as the main solve (`block_size`), so it does not depend on the
/// thread count.
pub(crate) fn constrained_set(
    model: &dyn Model,
    options: &SolveOptions,
    block_size: usize,
) -> Result<Option<Vec<bool>>, SolveError> {
    if !has_renormalized(model) {
        return Ok(None);
    }
    let generic;
    let stay: &dyn Model = match model.stay_probability() {
        Some(m) => m,
        None => {
            generic = StayProbability { inner: model };
            &generic
        }
    };
    let opts = SolveOptions {
        tolerance: STAY_TOLERANCE,
        ..options.clone()
    };
    let ctx = Ctx {
        model: stay,
        opts: &opts,
        n: stay.num_states(),
        k: stay.num_choices(),
        objective: Objective::Maximize,
        block_size,
        constraint: None,
    };
    // From below every probability the sweeps rise monotonely to the least fixed point: the
    // probability of reaching a target or leaking, never counting a loop as success. The
    // states that can keep leaking for ever start at their value, 1: from 0 they would rise
    // by only `1 - discount` a sweep (3e-6 at a fine time step: 10^5 sweeps to reach 1/2).
    let mut p: Vec<f64> = leaking_for_ever(&ctx)?
        .iter()
        .enumerate()
        .map(|(s, &forever)| match stay.terminal(s) {
            Some(t) => t,
            None if forever => 1.0,
            None => 0.0,
        })
        .collect();
    let mut policy = vec![NO_CHOICE; ctx.n];
    let mut read = vec![0.0; ctx.n];
    let sweeper = Sweeper::new(&ctx, None);
    let (sweeps, residual) = iterate(
        &ctx,
        &sweeper,
        &mut p,
        &mut policy,
        &mut read,
        Clamp::NoDecrease,
        Phase::FeasibleSet,
        STAY_TOLERANCE,
    )?;
    if residual > STAY_TOLERANCE && !ctx.stopped() {
        // Deciding with probabilities still rising would call feasible states infeasible.
        return Err(SolveError::Unsupported(format!(
            "the state constraint's feasible set was not settled: its stay probabilities \
             still moved by {residual:.1e} after {sweeps} sweeps (docs/language.md, State \
             constraints); raise --max-iterations"
        )));
    }
    Ok(Some(
        p.iter()
            .enumerate()
            .map(|(s, &v)| v >= STAY_PROBABILITY || model.terminal(s).is_some())
            .collect(),
    ))
}

/// The states of the stay-probability model from which some policy keeps to the box for
/// ever while leaking at every step: the largest set in which every state is a target or has
/// a choice that pays (its cost `1 - discount` is positive, which the give-up choice's is
/// not) and moves only within the set. Such a policy leaks with probability 1, so these
/// states' stay probability is exactly 1. Found by removal passes over the states,
/// alternating forward and backward so that a cascade of removals along either direction
/// takes one pass, until a pass removes none.
fn leaking_for_ever(ctx: &Ctx<'_>) -> Result<Vec<bool>, SolveError> {
    let mut inside = vec![true; ctx.n];
    let mut buf = Vec::new();
    let mut forward = true;
    loop {
        let mut removed = false;
        for i in 0..ctx.n {
            let s = if forward { i } else { ctx.n - 1 - i };
            if !inside[s] || ctx.model.terminal(s).is_some() {
                continue;
            }
            let mut keeps = false;
            for c in 0..ctx.k as u32 {
                let Some(step) = ctx.model.successors(s, c, &mut buf)? else {
                    continue;
                };
                if step.cost > 0.0 && buf.iter().all(|&(t, w)| w <= 0.0 || inside[t]) {
                    keeps = true;
                    break;
                }
            }
            if !keeps {
                inside[s] = false;
                removed = true;
            }
        }
        if !removed {
            return Ok(inside);
        }
        forward = !forward;
    }
}

/// The stay-probability model of any model, evaluated through [`Model::successors`]: the
/// model's choices, each paying `1 - discount` and never renormalized, then "give up"
/// (choice `num_choices()`, worth 0); targets worth 1; maximized.
pub struct StayProbability<'a> {
    /// The model whose feasible set is wanted.
    pub inner: &'a dyn Model,
}

impl StayProbability<'_> {
    fn give_up(&self) -> u32 {
        self.inner.num_choices() as u32
    }
}

impl Model for StayProbability<'_> {
    fn num_states(&self) -> usize {
        self.inner.num_states()
    }

    fn num_choices(&self) -> usize {
        self.inner.num_choices() + 1
    }

    fn objective(&self) -> Objective {
        Objective::Maximize
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        self.inner.terminal(state).map(|_| 1.0)
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        if choice == self.give_up() {
            out.clear();
            out.push((state, 1.0));
            return Ok((self.inner.terminal(state).is_none()).then_some(Step {
                cost: 0.0,
                discount: 0.0,
            }));
        }
        Ok(self.inner.successors(state, choice, out)?.map(|step| Step {
            cost: 1.0 - step.discount,
            discount: step.discount,
        }))
    }

    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError> {
        let len = values.len();
        let mut buf = Vec::new();
        let mut residual = 0.0f64;
        for step in 0..len {
            let i = if forward { step } else { len - 1 - step };
            let s = first + i;
            let (new, best) = match self.terminal(s) {
                Some(t) => (t, NO_CHOICE),
                None => {
                    let mut best = (0.0, self.give_up());
                    for c in 0..self.inner.num_choices() as u32 {
                        let Some(st) = self.successors(s, c, &mut buf)? else {
                            continue;
                        };
                        let value = |t: usize| {
                            if in_place && t.wrapping_sub(first) < len {
                                values[t - first]
                            } else {
                                read[t]
                            }
                        };
                        // As the compiled version does: loops back to `s` solved for.
                        let infeasible = Objective::Maximize.infeasible();
                        let q = stay_solved(s, st, infeasible, buf.iter().copied(), value);
                        if q > best.0 {
                            best = (q, c);
                        }
                    }
                    best
                }
            };
            residual = residual.max(relative_change(new, values[i]));
            values[i] = new;
            policy[i] = best;
        }
        Ok(residual)
    }

    fn row_len(&self) -> usize {
        self.inner.row_len()
    }

    fn choice_name(&self, choice: u32) -> String {
        if choice == self.give_up() {
            "give up".into()
        } else {
            self.inner.choice_name(choice)
        }
    }

    fn state_name(&self, state: usize) -> String {
        self.inner.state_name(state)
    }
}
