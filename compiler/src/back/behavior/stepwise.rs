//! Behaviors planned step by step: each behavior's running states as states of the planning
//! model, for behaviors whose macro models would be far larger than their runs.
//!
//! Input: a [`Stepper`], the kernel IR, the behaviors to plan this way (conditions that read
//! neither `steps` nor `time`, steps that are not interpolated) and the existing states where
//! each one's initiation guard holds. Output: [`Running`], the running states of a behavior and their steps, which the
//! planning model takes after the kernel's own states.
//!
//! The planning model's state `s < n` is the kernel's state `s`, where the planner decides.
//! For a behavior `b` and each state `u` its runs reach without ending, a running state
//! `(u, b)` (numbered from `n` on) has one choice, `b`'s step: its cost and discount, and each
//! branch going to the kernel's state where the run ends there, to the running state `(u', b)`
//! where it goes on; where `b` has no step at `u`, the choice goes to the kernel's state `u`
//! at no cost and without discount (the run ended there). Every start `s` is a running state
//! too, and choosing `b` at `s` goes to `(s, b)` at no cost and without discount. The value of `(u, b)` is then the cost of running `b` from `u` plus
//! the discounted value where it ends, so the values at the kernel's states are those of the
//! semi-MDP over the exact macro models (the same fixed point), with a model as large as the
//! runs' steps rather than the macro models' end distributions. A solver sweeps over the
//! running states too, so it needs as many sweeps as over primitive actions, not fewer.
//!
//! Invariants: running states are numbered per behavior, the starts first (in increasing
//! order), then in the order a breadth-first search from them finds the others; the kernel's
//! states keep their indices.

use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Stepper, behavior_step};
use hybridc_runtime::{ModelError, Step};
use std::collections::VecDeque;

/// No running state.
const NONE: u32 = u32::MAX;

/// A step's branches `(to, p, ends)`: `ends` where the run ends after the branch.
pub type Branches = Vec<(usize, f64, bool)>;

/// One behavior's starts and running states; see the module docs.
pub struct Running {
    /// Its starts, increasing.
    pub starts: Vec<usize>,
    /// Per running state (the starts first, in their order): the kernel state, its step
    /// (`None`: the run ends there) and its branches.
    pub running: Vec<(usize, Option<Step>, Branches)>,
    /// Per kernel state, its running state, or [`NONE`].
    index: Vec<u32>,
}

impl Running {
    /// Finds the running states of behavior `which` from the `candidates` (increasing,
    /// existing states where its initiation guard holds): its starts are those where it has
    /// a step, and the others are found by a breadth-first search from them.
    ///
    /// # Errors
    ///
    /// A failure of the stepper or of the condition.
    pub fn find(
        sim: &dyn Stepper,
        ir: &KernelIr,
        which: usize,
        candidates: &[usize],
    ) -> Result<Running, ModelError> {
        let mut b = Running {
            starts: Vec::new(),
            running: Vec::new(),
            index: vec![NONE; sim.num_states()],
        };
        for &s in candidates {
            let (step, branches) = step_of(sim, ir, which, s)?;
            if step.is_some() {
                b.index[s] = b.running.len() as u32;
                b.starts.push(s);
                b.running.push((s, step, branches));
            }
        }
        let mut queue = VecDeque::new();
        for j in 0..b.running.len() {
            let branches = std::mem::take(&mut b.running[j].2);
            enqueue(&mut b, &mut queue, &branches);
            b.running[j].2 = branches;
        }
        while let Some(u) = queue.pop_front() {
            let (step, branches) = step_of(sim, ir, which, u)?;
            enqueue(&mut b, &mut queue, &branches);
            b.running[b.index[u] as usize] = (u, step, branches);
        }
        Ok(b)
    }

    /// The running state of kernel state `state` (numbered from `offset`), where the
    /// behavior started there runs.
    pub fn running_state(&self, state: usize, offset: usize) -> usize {
        offset + self.index[state] as usize
    }

    /// The planning model's successors of `branches`: the kernel's state where the run ends,
    /// the running state (numbered from `offset`) where it goes on.
    pub fn successors(&self, branches: &Branches, offset: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        out.extend(branches.iter().map(|&(t, p, ends)| {
            let at = if ends {
                t
            } else {
                offset + self.index[t] as usize
            };
            (at, p)
        }));
    }
}

/// Gives every state a branch goes on to (not ending) a running state, queued when new.
fn enqueue(b: &mut Running, queue: &mut VecDeque<usize>, branches: &[(usize, f64, bool)]) {
    for &(t, _, ends) in branches {
        if !ends && b.index[t] == NONE {
            b.index[t] = b.running.len() as u32;
            b.running.push((t, None, Vec::new()));
            queue.push_back(t);
        }
    }
}

/// Behavior `which`'s step at `state` and its branches `(to, p, ends)` with positive
/// probability, `ends` where the run ends after the branch.
type StepOf = (Option<Step>, Branches);

fn step_of(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    state: usize,
) -> Result<StepOf, ModelError> {
    let mut buf = Vec::new();
    let Some((choice, step)) = behavior_step(sim, ir, which, state, &mut buf)? else {
        return Ok((None, Vec::new()));
    };
    let jumped = ir.choice(choice).is_some_and(|c| c.jumped);
    let mut branches = Vec::with_capacity(buf.len());
    for (to, p, blocked) in buf {
        if p == 0.0 {
            continue;
        }
        let last = LastStep { blocked, jumped };
        // The condition reads no counter: any step count gives the same answer.
        let ends = sim.terminal(to).is_some() || sim.until(ir, which, to, last, 1)?;
        branches.push((to, p, ends));
    }
    Ok((Some(step), branches))
}
