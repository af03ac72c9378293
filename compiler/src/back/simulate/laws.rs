//! `hold CONTROLS = LAW until COND` behaviors as laws in the simulation.
//!
//! Input: the checked model's behaviors (those the planner was given: the kernel IR has
//! them), a point of the continuous state and the solved values of the planning model.
//! Output: whether a behavior can step at a point and the controls its law sets there, at the
//! time since it started ([`Law::controls`]), its termination condition evaluated with the condition terms
//! ([`Law::ends`]), and its value from an off-grid point ([`Law::q`]): the behavior rolled out
//! by the planning's own steps (the model's scheme and `dt`, the law held over each step, the
//! first declared jump at a step's end) to where it ends, its discounted running and jump
//! costs plus the discounted interpolated value there.
//! Invariants: the semantics are the planning's (`docs/language.md`, Behaviors): a behavior
//! steps only in a mode with a flow (in `MODE` only, with `in MODE`), where each law's value
//! is one of its control's values (a law over `time` read at the step's start, `k * dt`) and the step stays in the state box and the invariant after
//! its jumps; it ends after the first step after which `COND` holds (`jumped`: the step made a
//! jump; `steps`; `time` = steps times the step; `in MODE` of the mode reached; `blocked` is
//! false, a step that would leave the domain ending the behavior before it is taken), at a
//! target, where it has no step, or after `max_steps` steps. `repeat` behaviors act in modes
//! without flows, which the simulation does not integrate: they are not offered.

use super::{Sim, plan_step};
use crate::dynamics::{num, truth};
use crate::model::{BehaviorBody, ControlDomain, Model, TExpr};
use hybridc_ir::expr::{Expr, ExprKind};
use hybridc_ir::kernel::KernelIr;

/// One `hold` behavior of the model.
pub(super) struct Law<'a> {
    /// Its name.
    pub name: &'a str,
    guard: Option<&'a TExpr>,
    controls: &'a [usize],
    laws: &'a [TExpr],
    mode: Option<usize>,
    until: &'a TExpr,
}

/// The condition terms after a step of a behavior.
pub(super) struct Terms {
    /// The step made a jump.
    pub jumped: bool,
    /// Steps taken so far.
    pub steps: u64,
    /// Time elapsed in the behavior.
    pub time: f64,
    /// The mode reached.
    pub mode: usize,
}

/// The `hold` behaviors the planner chose among (none where the kernel IR was lowered
/// without behaviors), in declaration order.
pub(super) fn hold_laws<'a>(model: &'a Model, ir: &KernelIr) -> Vec<Law<'a>> {
    if ir.behaviors.is_empty() {
        return Vec::new();
    }
    model
        .behaviors
        .iter()
        .filter_map(|b| match &b.body {
            BehaviorBody::Hold {
                controls,
                laws,
                mode,
                until,
                ..
            } => Some(Law {
                name: &b.name,
                guard: b.guard.as_ref(),
                controls,
                laws,
                mode: *mode,
                until,
            }),
            BehaviorBody::Repeat { .. } => None,
        })
        .collect()
}

impl Law<'_> {
    /// Whether the behavior may start at `(m, x)`: its `when` guard holds there.
    pub fn may_start(&self, model: &Model, x: &[f64]) -> Result<bool, String> {
        self.guard.map_or(Ok(true), |g| truth(model, g, x, &[]))
    }

    /// The controls in force during a step from `(m, x)` at `time` since the behavior
    /// started: `u` with the held controls at their laws' values; `None` where the behavior
    /// has no step (a mode without a flow or other than its `in MODE`, a law value that is
    /// not one of its control's values).
    pub fn controls(
        &self,
        model: &Model,
        m: usize,
        x: &[f64],
        u: &[f64],
        time: f64,
    ) -> Result<Option<Vec<f64>>, String> {
        if model.modes[m].flow.is_empty() || self.mode.is_some_and(|k| k != m) {
            return Ok(None);
        }
        let mut out = u.to_vec();
        let terms = Terms {
            jumped: false,
            steps: 0,
            time,
            mode: m,
        };
        for (&c, law) in self.controls.iter().zip(self.laws) {
            let v = num(model, &with_terms(law, &terms), x, u)?;
            let allowed = match &model.controls[c].domain {
                ControlDomain::Real { lo, hi, .. } => *lo <= v && v <= *hi,
                ControlDomain::Set(vals) => vals.contains(&v),
            };
            if !allowed {
                return Ok(None);
            }
            out[c] = v;
        }
        Ok(Some(out))
    }

    /// Whether the behavior ends at `x` after a step with the terms `t`.
    pub fn ends(&self, model: &Model, x: &[f64], t: &Terms) -> Result<bool, String> {
        truth(model, &with_terms(self.until, t), x, &[])
    }

    /// The value of running the behavior from `(m, x)` by the planning's steps of length
    /// `dt` under the discount rate `lambda`; `None` where it cannot start or ends where the
    /// value function has no value (outside the grid, infeasible) or runs past `max_steps`.
    #[allow(clippy::too_many_arguments)]
    pub fn q(
        &self,
        sim: &Sim<'_>,
        m: usize,
        x: &[f64],
        u: &[f64],
        dt: f64,
        lambda: f64,
        max_steps: u64,
    ) -> Result<Option<f64>, String> {
        let model = sim.model;
        if !self.may_start(model, x)? {
            return Ok(None);
        }
        let (mut m, mut x) = (m, x.to_vec());
        let (mut q, mut disc) = (0.0, 1.0);
        for k in 1..=max_steps {
            let step = match self.controls(model, m, &x, u, (k - 1) as f64 * dt)? {
                Some(uk) => plan_step(sim, m, &x, &uk, dt)?,
                None => None,
            };
            let Some(step) = step else {
                // No step here: the behavior ends before stepping (none at all: no start).
                return Ok(if k == 1 {
                    None
                } else {
                    sim.value(m, &x).map(|v| q + disc * v)
                });
            };
            q += disc * (dt * step.running + step.jump_cost);
            disc *= (-lambda * dt).exp();
            (m, x) = (step.mode, step.point);
            if let Some(term) = sim.is_target(&x)? {
                return Ok(Some(q + disc * term));
            }
            let terms = Terms {
                jumped: step.jumped,
                steps: k,
                time: k as f64 * dt,
                mode: m,
            };
            if self.ends(model, &x, &terms)? {
                return Ok(sim.value(m, &x).map(|v| q + disc * v));
            }
        }
        Ok(None)
    }
}

/// `e` with the condition terms replaced by their values.
fn with_terms(e: &TExpr, t: &Terms) -> TExpr {
    e.rewrite(&mut |x| {
        let kind = match &x.kind {
            ExprKind::Blocked => ExprKind::Bool(false),
            ExprKind::Jumped => ExprKind::Bool(t.jumped),
            ExprKind::Steps => ExprKind::Int(i64::try_from(t.steps).unwrap_or(i64::MAX)),
            ExprKind::Time => ExprKind::Real(t.time),
            ExprKind::InMode(m) => ExprKind::Bool(*m == t.mode),
            _ => return None,
        };
        Some(Expr {
            kind,
            ty: x.ty,
            span: x.span,
        })
    })
}
