//! The enumeration of one start's run: the distribution over the states where the behavior is
//! still running, propagated step by step from the start (a deterministic behavior is a
//! plain roll-out) until the running mass is below [`NEGLIGIBLE_MASS`].
//!
//! Input: a [`Stepper`], the kernel IR, a behavior and a start state. Output: its
//! [`MacroStep`], or `None` where the behavior cannot start.
//!
//! It is the definition the dynamic programme of [`super::runs`] is tested against (the
//! oracle), and the path taken for behaviors whose condition reads `steps` or `time` (their
//! ending depends on the step count, so runs from different starts share no suffix), laws over
//! `time` among them (the `k`-th step is the schedule's, `BehaviorIr::steps_at`). Its cost
//! is the whole run from every start: the states a run touches, times its length.
//! Invariants: every step at depth `k` is discounted by the discount of the last running
//! state stepped at depth `k - 1` (all the models this version builds give every step of a
//! behavior one discount); the summed mass of the ends is clamped to at most 1.

use super::{MacroStep, NEGLIGIBLE_MASS, can_start, never_ends};
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Stepper, behavior_step_at};
use hybridc_runtime::ModelError;
use std::collections::BTreeMap;

/// The macro step of behavior `which` from `start` by enumerating its run, or `None` where
/// it cannot start.
///
/// # Errors
///
/// A failure of the stepper, or a run still going after `max_steps` steps with more than
/// [`NEGLIGIBLE_MASS`] of its discounted mass.
pub fn enumerated_macro_step(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    max_steps: u64,
) -> Result<Option<MacroStep>, ModelError> {
    let mut buf = Vec::new();
    if !can_start(sim, ir, which, start, &mut buf)? {
        return Ok(None);
    }
    let mut running: BTreeMap<usize, f64> = BTreeMap::from([(start, 1.0)]);
    let mut ends: BTreeMap<usize, f64> = BTreeMap::new();
    let (mut cost, mut steps, mut weight) = (0.0, 0.0, 1.0);
    let mut discounted = false;
    for k in 1..=max_steps {
        let mut next: BTreeMap<usize, f64> = BTreeMap::new();
        let mut step_discount = 1.0;
        for (&t, &mass) in &running {
            let Some((c, step)) = behavior_step_at(sim, ir, which, t, k - 1, &mut buf)? else {
                // No step is allowed here any more: the behavior ends before stepping.
                *ends.entry(t).or_insert(0.0) += weight * mass;
                continue;
            };
            let jumped = ir.choice(c).is_some_and(|c| c.jumped);
            step_discount = step.discount;
            discounted |= step.discount != 1.0;
            cost += weight * mass * step.cost;
            steps += mass;
            for &(u, p, blocked) in &buf {
                if p == 0.0 {
                    continue;
                }
                let m = mass * p;
                let last = LastStep { blocked, jumped };
                let done = sim.terminal(u).is_some() || sim.until(ir, which, u, last, k)?;
                if done {
                    *ends.entry(u).or_insert(0.0) += weight * step.discount * m;
                } else {
                    *next.entry(u).or_insert(0.0) += m;
                }
            }
        }
        weight *= step_discount;
        let remaining: f64 = next.values().sum();
        // At the step limit, a run still going whose discounted mass has faded (a discounted
        // run that never ends) is worth no more than it has accumulated.
        let faded = k == max_steps && weight * remaining <= NEGLIGIBLE_MASS;
        if remaining <= NEGLIGIBLE_MASS || faded {
            // A run cut where only its discount has faded never ends: infinitely many steps.
            let steps = if remaining <= NEGLIGIBLE_MASS {
                steps
            } else {
                f64::INFINITY
            };
            return Ok(Some(MacroStep::from_weighted(
                start,
                cost,
                ends.into_iter(),
                steps,
                discounted,
            )));
        }
        running = next;
    }
    Err(never_ends(ir, which, start, max_steps))
}
