//! Behaviors as macro-actions: the semi-Markov model of each `repeat ACTION until COND` and
//! `hold CONTROL = LAW until COND` from each state, and the planning model that offers them
//! beside (or instead of) the primitive choices.
//!
//! Input: a [`KernelIr`] with its behaviors and a [`Stepper`] (the compiled kernel, or the
//! interpreter) that enumerates one step's successors with their blocked flags. Output: for a
//! behavior and a start state, its [`MacroStep`] — the accumulated discounted cost, the
//! discount of its duration and the distribution of where it ends — and an explicit
//! `runtime::Model` over primitive choices and behaviors that every solver method can plan
//! with (a semi-MDP: `Q(s, b) = C(s, b) + D(s, b) * sum p(s'|s, b) V(s')`).
//!
//! How the macro steps are computed:
//! - where the condition reads neither `steps` nor `time` (whether a run ends after a step
//!   depends only on where the step lands and its `blocked` and `jumped`), by the dynamic
//!   programme of [`runs`]: the macro step from a running state is its step plus the macro
//!   steps of the states it moves to without ending, computed once per state and shared by
//!   every run through it (cycles among running states solved by Gauss-Seidel sweeps);
//! - where it reads either, by [`enumerate`]: each start's run propagated step by step (the
//!   definition, and the oracle the dynamic programme is tested against).
//!
//! Invariants and semantics:
//! - a behavior steps with the choices the lowering gave it per mode (`BehaviorIr::steps`: the
//!   repeated action, or the flow steps of a feedback law, whose guards exclude each other),
//!   taking the first allowed; it can start where its initiation guard holds and it has a
//!   step; after each step it ends when `COND` holds (with `blocked`, `jumped`, `steps`,
//!   `time` = steps times the step's time, `in MODE` of that step), when a target is reached,
//!   or when it has no step any more;
//! - the model is exact up to mass below [`NEGLIGIBLE_MASS`] of the start's still running
//!   (dropped), which bounds the error of a probabilistic behavior that runs forever with
//!   vanishing probability; the two ways agree to 1e-12 relative (their sums run in
//!   different orders);
//! - with the compiled kernel both the steps (its successor function) and the termination
//!   conditions (its `until` function) are compiled code; the interpreter gives the same
//!   answers (tested);
//! - the discount of a macro step is at most 1 (the summed mass of its ends, which rounding
//!   of the interpolation weights can push a few ulps above 1, is clamped there);
//! - a behavior still running after `max_steps` steps (with more mass than that) is a run-time
//!   error naming the behavior and the state it started from.

pub mod enumerate;
pub mod runs;

pub use enumerate::enumerated_macro_step;
use hybridc_ir::expr::{ExprKind, Value};
use hybridc_ir::interp::eval_expr;
use hybridc_ir::kernel::KernelIr;
pub use hybridc_ir::stepper::{LastStep, Sample, Stepper, behavior_step, holds, pick};
use hybridc_runtime::ModelError;
use hybridc_runtime::explicit::ExplicitModel;
pub use runs::Runs;

/// Mass below which a probabilistic behavior counts as ended.
pub const NEGLIGIBLE_MASS: f64 = 1e-15;

/// One behavior from one start state, as a single semi-Markov step.
#[derive(Clone, Debug, PartialEq)]
pub struct MacroStep {
    /// Expected accumulated discounted cost (reward) of its steps.
    pub cost: f64,
    /// Expected discount of its duration, `E[beta^steps]`.
    pub discount: f64,
    /// Where it ends: `(state, probability)` in increasing state order, weighted by the
    /// discount of each ending so that `discount * sum p V` is the expected discounted value
    /// at the end.
    pub ends: Vec<(usize, f64)>,
    /// Expected number of steps.
    pub steps: f64,
}

impl MacroStep {
    /// The macro step whose ends carry the discount-weighted masses `weighted` (in increasing
    /// state order): its discount is their sum, its ends the masses divided by it.
    fn from_weighted(cost: f64, weighted: impl Iterator<Item = (usize, f64)>, steps: f64) -> Self {
        let weighted: Vec<(usize, f64)> = weighted.collect();
        let total: f64 = weighted.iter().map(|e| e.1).sum();
        MacroStep {
            cost,
            // Each step's probabilities sum to 1 only up to rounding (interpolation weights
            // such as 0.1 + 0.9), so the summed mass of the ends can exceed 1 by a few ulps
            // where no step discounts; `E[beta^steps]` is at most 1.
            discount: total.min(1.0),
            ends: weighted.into_iter().map(|(s, d)| (s, d / total)).collect(),
            steps,
        }
    }
}

/// Whether behavior `which`'s condition reads the counters `steps` or `time`, so that whether
/// a run ends depends on how long it has run (and runs from different starts share nothing).
pub fn reads_counters(ir: &KernelIr, which: usize) -> bool {
    let mut found = false;
    ir.behaviors[which]
        .until
        .visit(&mut |e| found |= matches!(e.kind, ExprKind::Steps | ExprKind::Time));
    found
}

/// Whether behavior `which` can start at `start`: not a target, the state exists, the
/// initiation guard holds and the behavior has a step there (`buf` is scratch).
///
/// # Errors
///
/// A failure evaluating the guards or stepping.
pub fn can_start(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    buf: &mut Vec<(usize, f64, bool)>,
) -> Result<bool, ModelError> {
    if sim.terminal(start).is_some() {
        return Ok(false);
    }
    let fail = |message: String| ModelError {
        state: start,
        choice: None,
        message,
        source: None,
    };
    let (mode, vars) = ir.layout.decode(start as u64);
    let exists = holds(&ir.modes[mode].exists, &vars, None).map_err(fail)?;
    let guard = exists && holds(&ir.behaviors[which].guard, &vars, None).map_err(fail)?;
    Ok(guard && behavior_step(sim, ir, which, start, buf)?.is_some())
}

/// The error of a run from `start` still going after `max_steps` steps.
fn never_ends(ir: &KernelIr, which: usize, start: usize, max_steps: u64) -> ModelError {
    ModelError {
        state: start,
        choice: None,
        message: format!(
            "behavior `{}` started at {} has not ended after {max_steps} steps (max_steps); its condition may never hold there: raise `max_steps` in the solve block or change the condition",
            ir.behaviors[which].name,
            ir.layout.state_name(start as u64)
        ),
        source: None,
    }
}

/// The macro step of behavior `which` from `start`, or `None` where it cannot start: by the
/// dynamic programme over its runs where its condition reads no counter, by enumeration
/// where it does (see the module docs). To build every start's, use [`Runs`] once.
///
/// # Errors
///
/// A failure of the stepper, or a run still going after `max_steps` steps.
pub fn macro_step(
    sim: &dyn Stepper,
    ir: &KernelIr,
    which: usize,
    start: usize,
    max_steps: u64,
) -> Result<Option<MacroStep>, ModelError> {
    if reads_counters(ir, which) {
        enumerated_macro_step(sim, ir, which, start, max_steps)
    } else {
        Runs::new(sim, ir, which, max_steps).macro_step(start)
    }
}

/// The planning model: the primitive choices (when `ir.primitives`) followed by one choice per
/// behavior, as an explicit model every solver method accepts.
///
/// # Errors
///
/// A failure of the stepper, or a behavior's run still going after `max_steps` steps.
pub fn planning_model(
    sim: &dyn Stepper,
    ir: &KernelIr,
    max_steps: u64,
) -> Result<ExplicitModel, ModelError> {
    let n = sim.num_states();
    let k_prim = if ir.primitives { sim.num_choices() } else { 0 };
    let k = k_prim + ir.behaviors.len();
    let mut m = ExplicitModel::new(n, k, sim.objective());
    let mut buf = Vec::new();
    let mut existing = Vec::new();
    for s in 0..n {
        m.set_state_name(s, ir.layout.state_name(s as u64));
        if let Some(t) = sim.terminal(s) {
            m.set_target(s, t);
            continue;
        }
        let (mode, vars) = ir.layout.decode(s as u64);
        let exists = matches!(
            eval_expr(&ir.modes[mode].exists, &vars),
            Ok(Value::Bool(true))
        );
        if !exists {
            continue;
        }
        existing.push(s);
        for c in 0..k_prim as u32 {
            if let Some(step) = sim.successors(s, c, &mut buf)? {
                m.add_choice(s, c, step.cost, step.discount, &buf);
            }
        }
    }
    for i in 0..ir.behaviors.len() {
        let c = (k_prim + i) as u32;
        let mut add = |s: usize, ms: Option<MacroStep>| {
            if let Some(ms) = ms {
                m.add_choice(s, c, ms.cost, ms.discount, &ms.ends);
            }
        };
        if reads_counters(ir, i) {
            for &s in &existing {
                add(s, enumerated_macro_step(sim, ir, i, s, max_steps)?);
            }
        } else {
            let mut runs = Runs::new(sim, ir, i, max_steps);
            for &s in &existing {
                add(s, runs.macro_step(s)?);
            }
        }
    }
    name_choices(&mut m, sim, ir, k_prim);
    Ok(m)
}

/// Names the planning model's choices and marks the interpolated ones.
fn name_choices(m: &mut ExplicitModel, sim: &dyn Stepper, ir: &KernelIr, k_prim: usize) {
    for c in 0..k_prim as u32 {
        m.set_choice_name(c, sim.choice_name(c));
        m.set_renormalized(c, sim.renormalized(c));
    }
    for (i, b) in ir.behaviors.iter().enumerate() {
        let c = (k_prim + i) as u32;
        m.set_choice_name(c, b.name.clone());
        // A behavior made of interpolated steps ends on interpolation corners: its end
        // distribution is read like theirs, infeasible ends dropped and the rest renormalized.
        let interpolated = b
            .steps
            .iter()
            .flatten()
            .all(|&s| ir.choice(s).is_some_and(|c| c.renormalized));
        m.set_renormalized(c, interpolated && b.steps.iter().any(|s| !s.is_empty()));
    }
}
