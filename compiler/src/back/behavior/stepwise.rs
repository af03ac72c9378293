//! Behaviors planned step by step: each behavior's running states as states of the planning
//! model, for behaviors whose macro models would be far larger than their runs.
//!
//! Input: a [`Stepper`], the kernel IR, the behaviors to plan this way (conditions that read
//! neither `steps` nor `time`, steps that are not interpolated) and the states where each can
//! start. Output: [`Running`], the steps of a behavior at its starts and at its running
//! states, which the planning model takes after the kernel's own states.
//!
//! The planning model's state `s < n` is the kernel's state `s`, where the planner decides.
//! For a behavior `b`, a running state `(u, b)` (numbered from `n` on) is a state `u` that a
//! step of `b` reaches without the run ending there and where `b` has a step; it has one
//! choice, `b`'s step at `u`. Each branch of a step goes to the kernel's state `t` where the
//! run ends there (its condition holds, `t` is a target, or `b` has no step at `t`), and to
//! the running state `(t, b)` where it goes on. Choosing `b` at a start `s` takes `b`'s step
//! at `s` with the same branches, so that every pair of the model is a step of the model
//! (no pair of cost 0 and discount 1 that only forwards a value: a model whose behaviors'
//! steps are all discounted is a discounted model, which the solver stops by its contraction
//! bound, without the pre-pass). The value of `(u, b)` is then the cost of running `b` from
//! `u` plus the discounted value where it ends, so the values at the kernel's states are
//! those of the semi-MDP over the exact macro models (the same fixed point), with a model as
//! large as the runs' steps rather than the macro models' end distributions.
//!
//! Invariants: each state's step is computed once; running states are numbered per behavior
//! in increasing order of their kernel states (so a sweep visits them in the order of the
//! kernel's); the kernel's states keep their indices.

use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Stepper, behavior_step};
use hybridc_runtime::{ModelError, Step};

/// No running state, no step.
const NONE: u32 = u32::MAX;

/// A step's branches `(to, p, ends)`: `ends` where the run ends after the branch.
pub type Branches = Vec<(usize, f64, bool)>;

/// One behavior's starts and running states; see the module docs.
pub struct Running {
    /// Its starts, increasing.
    pub starts: Vec<usize>,
    /// The running states' kernel states, increasing.
    pub running: Vec<usize>,
    /// The steps found, each with its branches (at starts and running states).
    steps: Vec<(Step, Branches)>,
    /// Per kernel state, its step in `steps`, or [`NONE`].
    step_at: Vec<u32>,
    /// Per kernel state, its running state's number (from 0), or [`NONE`].
    index: Vec<u32>,
}

impl Running {
    /// Finds the running states of behavior `which` from `starts` (increasing, each where
    /// the behavior can start), by a search from them.
    ///
    /// # Errors
    ///
    /// A failure of the stepper or of the condition, or a start without a step.
    pub fn find(
        sim: &dyn Stepper,
        ir: &KernelIr,
        which: usize,
        starts: &[usize],
    ) -> Result<Running, ModelError> {
        let n = sim.num_states();
        let mut b = Running {
            starts: starts.to_vec(),
            running: Vec::new(),
            steps: Vec::new(),
            step_at: vec![NONE; n],
            index: vec![NONE; n],
        };
        // `reached[u]`: a step goes on to `u` without ending; `visited[u]`: its step is known.
        let mut reached = vec![false; n];
        let mut visited = vec![false; n];
        let mut stack: Vec<usize> = starts.to_vec();
        for &s in starts {
            visited[s] = true;
        }
        let mut i = 0;
        while let Some(u) = next(&mut stack, &mut i, starts.len()) {
            let Some((step, branches)) = step_of(sim, ir, which, u)? else {
                continue;
            };
            for &(t, _, ends) in &branches {
                if !ends && !visited[t] {
                    visited[t] = true;
                    stack.push(t);
                }
                reached[t] |= !ends;
            }
            b.step_at[u] = b.steps.len() as u32;
            b.steps.push((step, branches));
        }
        for u in (0..n).filter(|&u| reached[u] && b.step_at[u] != NONE) {
            b.index[u] = b.running.len() as u32;
            b.running.push(u);
        }
        if let Some(&s) = starts.iter().find(|&&s| b.step_at[s] == NONE) {
            return Err(no_step(ir, which, s));
        }
        Ok(b)
    }

    /// The step at kernel state `state` (a start or a running state) and its planning
    /// model's successors, running states numbered from `offset`, written to `out`.
    ///
    /// # Panics
    ///
    /// If the behavior has no step at `state`.
    pub fn step(&self, state: usize, offset: usize, out: &mut Vec<(usize, f64)>) -> Step {
        let (step, branches) = &self.steps[self.step_at[state] as usize];
        out.clear();
        out.extend(branches.iter().map(|&(t, p, ends)| {
            let at = if ends || self.index[t] == NONE {
                t
            } else {
                offset + self.index[t] as usize
            };
            (at, p)
        }));
        *step
    }
}

/// The next state to step: the starts in order (`i` counts them), then the states found
/// since, in any order.
fn next(stack: &mut Vec<usize>, i: &mut usize, starts: usize) -> Option<usize> {
    if *i < starts {
        *i += 1;
        return Some(stack[*i - 1]);
    }
    if stack.len() > starts {
        stack.pop()
    } else {
        None
    }
}

/// The error of a start where the behavior has no step (the caller checked it has one).
fn no_step(ir: &KernelIr, which: usize, start: usize) -> ModelError {
    ModelError {
        state: start,
        choice: None,
        message: format!(
            "behavior `{}` has no step at its start {}",
            ir.behaviors[which].name,
            ir.layout.state_name(start as u64)
        ),
        source: None,
    }
}

/// Behavior `which`'s step at `state` and its branches `(to, p, ends)` with positive
/// probability, `ends` where the run ends after the branch; `None` where it has no step.
fn step_of(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    state: usize,
) -> Result<Option<(Step, Branches)>, ModelError> {
    let mut buf = Vec::new();
    let Some((choice, step)) = behavior_step(sim, ir, which, state, &mut buf)? else {
        return Ok(None);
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
    Ok(Some((step, branches)))
}
