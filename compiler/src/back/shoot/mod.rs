//! Shooting over a mode sequence (`hybridc shoot`): the switching times and the controls of
//! each mode segment that reach the model's target at least cost, found by a direct
//! single-shooting nonlinear programme on the continuous dynamics.
//!
//! Input: the checked model, the mode sequence by name, the start point, an initial guess
//! ([`guess`]: the grid policy's trajectory through the true dynamics, from
//! [`crate::simulate`]) and [`Settings`]. Output: a [`Solution`]: the cost, the segments with
//! their times and control arcs, and the trajectory as rows.
//!
//! Method. Each segment `k` of the sequence is split into `K` sub-intervals, each of a free
//! length `>= 0` (the segment's duration is their sum) and on each of which every control is
//! constant within its declared range: bang-bang arcs appear as controls held at their bounds,
//! and free lengths let an arc that does not belong to the optimum shrink to nothing (with
//! equal lengths the programme has such spurious stationary points, a short coast before a
//! brake, which the maximum principle rules out). The trajectory integrates the
//! mode's flow with [`STEPS`] RK4 steps per sub-interval, the running cost (discounted by
//! `exp(-LAMBDA t)`) integrated as one more state, with the flows and costs evaluated by the
//! compiler's evaluator ([`crate::dynamics`]). The cost is the model's own: the running cost
//! plus the cost of every jump and switch (at the pre-jump point, resets then applied) plus
//! the terminal term of the target reached, maximized under `maximize`. Constraints, as signed
//! distances of the model's conditions ([`guard`]): a segment that ends with an autonomous
//! jump ends on its guard's boundary (an equality: the jump happens where the guard is hit);
//! a controlled switch's guard holds where the optimizer puts it; no jump guard of a mode
//! holds inside its segment (at the sub-interval ends); the state box and the mode's
//! invariant hold at the sub-interval ends, the destination's invariant at each landing; the
//! target holds at the end. [`nlp`] solves the programme. The result is then replayed
//! ([`trajectory::replay`]) with event location: every fine step's end tests every jump guard
//! of its mode and the target, and a guard that becomes true inside a step is located by
//! bisection; a jump off the sequence, a target reached too early, or a constraint left
//! violated is an error with the residual, never a silent answer.
//! Invariants: no panic on any model or input (every failure is an `Err` with a sentence);
//! the work is bounded (the optimizer's evaluation budget, a fixed number of steps per
//! evaluation).

pub mod guard;
pub mod guess;
pub mod nlp;
pub mod trajectory;

use crate::model::{ControlDomain, Model, Update};
use crate::simulate::Row;

/// RK4 steps per control sub-interval.
pub const STEPS: usize = 4;

/// Most sub-intervals per segment (`--intervals`).
pub const MAX_INTERVALS: usize = 64;

/// How a segment ends: by one of its mode's jumps or switches (by index), or at the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Via {
    /// The mode's `jumps[i]`: taken where its guard is hit.
    Jump(usize),
    /// The mode's `switches[i]`: taken where the optimizer puts it.
    Switch(usize),
    /// The last segment ends at the target.
    Target,
}

/// One segment of the sequence: its mode and how it ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    /// The mode index.
    pub mode: usize,
    /// How it ends.
    pub via: Via,
}

/// The problem: the model, the sequence, the start point and the discretization of controls.
pub struct Plan<'a> {
    /// The checked model.
    pub model: &'a Model,
    /// The segments in order (the last ends at the target).
    pub segments: Vec<Segment>,
    /// The start point (every state variable).
    pub x0: Vec<f64>,
    /// Control sub-intervals per segment.
    pub intervals: usize,
    /// The continuous discount rate.
    pub lambda: f64,
    /// Each control's range (a one-value set is fixed at its value).
    pub bounds: Vec<(f64, f64)>,
}

/// The optimizer's settings.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// The largest constraint violation accepted.
    pub feasibility: f64,
    /// Most trajectory evaluations.
    pub max_evaluations: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            feasibility: 1e-9,
            max_evaluations: 200_000,
        }
    }
}

/// One segment of the answer.
#[derive(Clone, Debug)]
pub struct SegmentResult {
    /// The segment.
    pub segment: Segment,
    /// When it starts and ends.
    pub start: f64,
    /// When it ends (in the replay: where the jump was located).
    pub end: f64,
    /// Each sub-interval's length.
    pub lengths: Vec<f64>,
    /// The controls on each sub-interval.
    pub controls: Vec<Vec<f64>>,
}

/// The answer of [`shoot`].
#[derive(Clone, Debug)]
pub struct Solution {
    /// The total cost of the replayed trajectory (in the objective's own sign).
    pub cost: f64,
    /// The cost of the initial guess's trajectory as the optimizer evaluates it.
    pub guess_cost: f64,
    /// The segments.
    pub segments: Vec<SegmentResult>,
    /// The replayed trajectory, one row per fine step and event.
    pub rows: Vec<Row>,
    /// The largest constraint violation at the optimizer's answer.
    pub violation: f64,
    /// The optimizer's outer iterations and evaluations.
    pub iterations: usize,
    /// Trajectory evaluations.
    pub evaluations: usize,
}

impl<'a> Plan<'a> {
    /// The plan for the sequence `names` from `x0`: each name resolved to a mode with a flow,
    /// each consecutive pair joined by a switch (the first declared to that mode) or else a
    /// jump. `Err` names what is wrong: an unknown mode (with a suggestion), a mode without a
    /// flow, a pair the mode graph does not join, a destination-set reset, a model without a
    /// target or with a control over a set of several values.
    pub fn new(
        model: &'a Model,
        names: &[&str],
        x0: Vec<f64>,
        intervals: usize,
        lambda: f64,
    ) -> Result<Plan<'a>, String> {
        if !model.has_flows() {
            return Err(format!(
                "{} has no flow: `shoot` optimizes trajectories of continuous dynamics; a discrete model is solved exactly by `hybridc run`",
                model.name
            ));
        }
        if model.targets.is_empty() {
            return Err(format!(
                "{} has no `target`: `shoot` reaches a target at least cost; a model without one is solved by `hybridc run`",
                model.name
            ));
        }
        let modes = names
            .iter()
            .map(|n| mode_named(model, n))
            .collect::<Result<Vec<_>, _>>()?;
        let mut segments = Vec::with_capacity(modes.len());
        for (k, &m) in modes.iter().enumerate() {
            let via = match modes.get(k + 1) {
                Some(&next) => transition(model, m, next)?,
                None => Via::Target,
            };
            segments.push(Segment { mode: m, via });
        }
        Ok(Plan {
            model,
            segments,
            x0,
            intervals,
            lambda,
            bounds: control_bounds(model)?,
        })
    }

    /// Number of optimization variables: each sub-interval's length, then each
    /// sub-interval's controls.
    pub fn variables(&self) -> usize {
        self.segments.len() * self.intervals * (1 + self.model.controls.len())
    }

    /// The length of segment `k`'s sub-interval `i` in the variable vector `z`.
    pub fn length(&self, z: &[f64], k: usize, i: usize) -> f64 {
        z[k * self.intervals + i]
    }

    /// The duration of segment `k`: the sum of its sub-intervals' lengths.
    pub fn duration(&self, z: &[f64], k: usize) -> f64 {
        (0..self.intervals).map(|i| self.length(z, k, i)).sum()
    }

    /// The controls of segment `k`'s sub-interval `i` in the variable vector `z`.
    pub fn controls<'z>(&self, z: &'z [f64], k: usize, i: usize) -> &'z [f64] {
        let nc = self.model.controls.len();
        let at = self.segments.len() * self.intervals + (k * self.intervals + i) * nc;
        &z[at..at + nc]
    }

    /// The variables' bounds: lengths in `[0, inf)`, controls in their ranges.
    fn bounds_of_variables(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.segments.len() * self.intervals;
        let mut lo = vec![0.0; n];
        let mut hi = vec![f64::INFINITY; n];
        for _ in 0..n {
            lo.extend(self.bounds.iter().map(|b| b.0));
            hi.extend(self.bounds.iter().map(|b| b.1));
        }
        (lo, hi)
    }
}

/// The mode named `name`, or an error with the closest name.
fn mode_named(model: &Model, name: &str) -> Result<usize, String> {
    let Some(m) = model.mode_index(name) else {
        let names: Vec<&str> = model.modes.iter().map(|m| m.name.as_str()).collect();
        let hint = match crate::check::closest(name, names.iter().copied()) {
            Some(c) => format!("did you mean `{c}`? "),
            None => String::new(),
        };
        return Err(format!(
            "--modes: {} has no mode `{name}`; {hint}the modes are {}",
            model.name,
            names.join(", ")
        ));
    };
    if model.modes[m].flow.is_empty() {
        return Err(format!(
            "--modes: mode `{name}` has no flow: `shoot` integrates continuous dynamics; a mode of discrete moves is solved by `hybridc run`"
        ));
    }
    Ok(m)
}

/// How mode `from` goes to `to`: its first switch there, else its first jump there.
fn transition(model: &Model, from: usize, to: usize) -> Result<Via, String> {
    let mode = &model.modes[from];
    let via = if let Some(i) = mode.switches.iter().position(|s| s.target == to) {
        (Via::Switch(i), &mode.switches[i])
    } else if let Some(i) = mode.jumps.iter().position(|j| j.target == to) {
        (Via::Jump(i), &mode.jumps[i])
    } else {
        let mut leads: Vec<&str> = mode
            .switches
            .iter()
            .chain(&mode.jumps)
            .map(|j| model.modes[j.target].name.as_str())
            .collect();
        leads.dedup();
        let leads = if leads.is_empty() {
            "it has no jump or switch".to_string()
        } else {
            format!("it leads to {}", leads.join(", "))
        };
        return Err(format!(
            "--modes: mode `{}` has no jump or switch to `{}` ({leads}): the sequence cannot go from one to the other",
            mode.name, model.modes[to].name
        ));
    };
    if via
        .1
        .resets
        .iter()
        .any(|(_, u)| !matches!(u, Update::Expr(_)))
    {
        return Err(format!(
            "--modes: `{}` of mode `{}` resets to a destination set (`any in`, `one of`): `shoot` follows plain resets only",
            via.1.name, mode.name
        ));
    }
    Ok(via.0)
}

/// Each control's range: a real control's interval, a one-value set's value.
fn control_bounds(model: &Model) -> Result<Vec<(f64, f64)>, String> {
    model
        .controls
        .iter()
        .map(|c| match &c.domain {
            ControlDomain::Real { lo, hi, .. } => Ok((*lo, *hi)),
            ControlDomain::Set(v) if v.len() == 1 => Ok((v[0], v[0])),
            ControlDomain::Set(_) => Err(format!(
                "control `{}` takes values in a set: `shoot` optimizes controls over an interval (`control {}: real in [LO, HI]`); a set of values is planned by `hybridc run`",
                c.name, c.name
            )),
        })
        .collect()
}

/// Optimizes the plan from the guess and replays the answer with event location.
pub fn shoot(
    plan: &Plan<'_>,
    guess: &guess::Guess,
    settings: &Settings,
) -> Result<Solution, String> {
    let eval = |z: &[f64]| trajectory::evaluate(plan, z, None);
    let (lo, hi) = plan.bounds_of_variables();
    let problem = nlp::Problem {
        lo,
        hi,
        eval: &eval,
    };
    let z0 = guess.variables(plan);
    let guess_cost = sign(plan) * eval(&z0)?.cost;
    let options = nlp::Options {
        feasibility: settings.feasibility,
        max_evaluations: settings.max_evaluations,
    };
    let out = nlp::minimize(&problem, &z0, &options)?;
    let violation = out.values.violation();
    if violation > settings.feasibility.sqrt() {
        return Err(unreached(plan, &out.z, violation));
    }
    let replay = trajectory::replay(plan, &out.z)?;
    Ok(Solution {
        cost: replay.total,
        guess_cost,
        segments: replay.segments,
        rows: replay.rows,
        violation,
        iterations: out.iterations,
        evaluations: out.evaluations,
    })
}

/// 1 under minimize, -1 under maximize: the optimizer minimizes `sign * total`.
pub fn sign(plan: &Plan<'_>) -> f64 {
    if plan.model.sense == crate::ast::Sense::Maximize {
        -1.0
    } else {
        1.0
    }
}

/// The message for an answer that leaves a constraint violated: the largest residual and the
/// constraint it belongs to.
fn unreached(plan: &Plan<'_>, z: &[f64], violation: f64) -> String {
    let mut labels = Vec::new();
    let worst = trajectory::evaluate(plan, z, Some(&mut labels))
        .ok()
        .and_then(|v| {
            let all: Vec<f64> = v.eq.iter().map(|e| e.abs()).chain(v.ineq).collect();
            let i = (0..all.len()).max_by(|&a, &b| all[a].total_cmp(&all[b]))?;
            labels.get(i).cloned()
        })
        .unwrap_or_else(|| "a constraint".into());
    format!(
        "the optimizer did not reach the target along this mode sequence: the largest residual is {} ({worst}); the dynamics may not be able to follow the sequence from this start",
        hybridc_ir::num::Precision::Readable.show(violation)
    )
}
