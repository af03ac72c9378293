//! The numeric continuous dynamics of a checked model, in value space: a mode's flow at a
//! point, the integrators (the solver's schemes and the fine RK4 steps of the true
//! dynamics), a jump located by bisection inside a fine step, and the check that a flow step
//! leaps over a jump set.
//!
//! Input: the checked [`Model`] (its modes' flows, invariants, jump guards and resets; the
//! leap check also reads the kernel IR's layout and `dt` to choose its grid points), points
//! `x` (every state variable as an f64; an int variable is read rounded) and control values
//! `u`. Output: derivatives, integrated points, the jump whose guard holds, the leap
//! warnings.
//! Invariants: a point returned (a step's end, a reset) has each real variable of a `clamp`
//! or `periodic` axis brought back onto its interval ([`bounded`]), as the kernels do; pure
//! functions of their arguments, in f64 with the model's own operations
//! (wrapping integer arithmetic, as `eval`): the same inputs give the same bits, so the
//! simulator and the leap check see one trajectory; an expression that cannot be evaluated
//! is an `Err` with its message, never a panic; the grid, the solved values and the policy
//! are not used here (the simulator, [`crate::simulate`], adds them).

use crate::eval::{self, Arith};
use crate::model::{ControlDomain, Domain, Model, Scheme, TExpr, TExprKind, Update, Value};
use crate::span::Span;
use hybridc_ir::expr::{Memo, Sub, ValueSpace};
use hybridc_ir::kernel::KernelIr;

/// Evaluates a model expression at a point (state values as reals; int variables rounded).
pub fn eval_at(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<Value, String> {
    eval_in(model, e, x, u, &mut Memo::new())
}

/// [`eval_at`] of a node, each shared node evaluated once.
fn eval_in(
    model: &Model,
    e: &TExpr,
    x: &[f64],
    u: &[f64],
    memo: &mut Memo<Result<Value, String>>,
) -> Result<Value, String> {
    let mut rec = |a: &Sub<ValueSpace>| memo.get(a, |m, a| eval_in(model, a, x, u, m));
    Ok(match &e.kind {
        TExprKind::Int(v) => Value::Int(*v),
        TExprKind::Real(v) => Value::Real(*v),
        TExprKind::Bool(v) => Value::Bool(*v),
        TExprKind::State(i) => match model.states[*i].domain {
            Domain::Int { .. } => Value::Int(x[*i].round() as i64),
            Domain::Real { .. } => Value::Real(x[*i]),
        },
        TExprKind::Control(j) => Value::Real(u[*j]),
        TExprKind::ToReal(a) => Value::Real(rec(a)?.as_f64()),
        TExprKind::Unary(op, a) => eval::unary(*op, rec(a)?, Arith::Wrapping).map_err(|e| e.0)?,
        TExprKind::Binary(op, a, b) => {
            let x = rec(a)?;
            eval::binary(*op, x, rec(b)?, Arith::Wrapping).map_err(|e| e.0)?
        }
        TExprKind::If(c, a, b) => match rec(c)? {
            Value::Bool(true) => rec(a)?,
            _ => rec(b)?,
        },
        TExprKind::Call(f, args) => {
            let vals = args.iter().map(&mut rec).collect::<Result<Vec<_>, _>>()?;
            eval::call(*f, &vals, Arith::Wrapping).map_err(|e| e.0)?
        }
        _ => return Err("a behavior condition term outside a behavior".into()),
    })
}

/// Whether a condition holds at a point.
pub fn truth(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<bool, String> {
    Ok(matches!(eval_at(model, e, x, u)?, Value::Bool(true)))
}

/// A numeric expression's value at a point, as an f64.
pub fn num(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<f64, String> {
    Ok(eval_at(model, e, x, u)?.as_f64())
}

/// Mode `mode`'s flow at `(x, u)`: the derivative of every state variable (0 for those the
/// flow leaves out).
pub fn flow(model: &Model, mode: usize, x: &[f64], u: &[f64]) -> Result<Vec<f64>, String> {
    let mut d = vec![0.0; x.len()];
    for (v, e) in &model.modes[mode].flow {
        d[*v] = num(model, e, x, u)?;
    }
    Ok(d)
}

/// One step of length `h` of `scheme` from `x` under mode `mode`'s flow at controls `u`.
pub fn step(
    model: &Model,
    scheme: Scheme,
    mode: usize,
    x: &[f64],
    u: &[f64],
    h: f64,
) -> Result<Vec<f64>, String> {
    let add = |a: &[f64], k: &[f64], s: f64| -> Vec<f64> {
        a.iter().zip(k).map(|(a, k)| a + s * k).collect()
    };
    let k1 = flow(model, mode, x, u)?;
    let end = match scheme {
        Scheme::Euler => add(x, &k1, h),
        Scheme::Rk2 => {
            let k2 = flow(model, mode, &add(x, &k1, h), u)?;
            let avg: Vec<f64> = k1.iter().zip(&k2).map(|(a, b)| 0.5 * (a + b)).collect();
            add(x, &avg, h)
        }
        Scheme::Rk4 => {
            let k2 = flow(model, mode, &add(x, &k1, h / 2.0), u)?;
            let k3 = flow(model, mode, &add(x, &k2, h / 2.0), u)?;
            let k4 = flow(model, mode, &add(x, &k3, h), u)?;
            let avg: Vec<f64> = (0..x.len())
                .map(|i| (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0)
                .collect();
            add(x, &avg, h)
        }
    };
    Ok(bounded(model, end))
}

/// `x` with each real variable on a `clamp` axis clamped onto its interval and each one on a
/// `periodic` axis wrapped into `[lo, hi)` ([`hybridc_ir::kernel::Boundary::apply`]); the
/// others as they are.
pub fn bounded(model: &Model, mut x: Vec<f64>) -> Vec<f64> {
    for (s, v) in model.states.iter().zip(x.iter_mut()) {
        if let Domain::Real {
            lo, hi, boundary, ..
        } = s.domain
        {
            *v = boundary.apply(*v, lo, hi);
        }
    }
    x
}

/// One fine step of the true dynamics: RK4 of length `h` from `x`, cut short where a jump
/// guard first holds. Returns the point reached, the time taken `tau` (`h` unless cut) and
/// the jump whose guard holds at the end of the full step (`None`: no cut). The time is
/// located by 30 bisections of the step, to the first length at whose end some guard holds.
pub fn fine_step(
    model: &Model,
    mode: usize,
    x: &[f64],
    u: &[f64],
    h: f64,
) -> Result<(Vec<f64>, f64, Option<usize>), String> {
    let next = step(model, Scheme::Rk4, mode, x, u, h)?;
    let Some(jump) = first_jump(model, mode, &next)? else {
        return Ok((next, h, None));
    };
    let (mut lo, mut hi) = (0.0, h);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        let p = step(model, Scheme::Rk4, mode, x, u, mid)?;
        if first_jump(model, mode, &p)?.is_some() {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let tau = hi;
    let next = step(model, Scheme::Rk4, mode, x, u, tau)?;
    Ok((next, tau, Some(jump)))
}

/// The first of mode `mode`'s jumps whose guard holds at `x` (a jump without a guard is
/// never taken here).
pub fn first_jump(model: &Model, mode: usize, x: &[f64]) -> Result<Option<usize>, String> {
    for (i, j) in model.modes[mode].jumps.iter().enumerate() {
        if let Some(g) = &j.guard
            && truth(model, g, x, &[])?
        {
            return Ok(Some(i));
        }
    }
    Ok(None)
}

/// `x` after the resets (the assignments `v := EXPR`; the others leave their variable).
pub fn reset(model: &Model, resets: &[(usize, Update)], x: &[f64]) -> Result<Vec<f64>, String> {
    let mut out = x.to_vec();
    for (v, u) in resets {
        if let Update::Expr(e) = u {
            out[*v] = num(model, e, x, &[])?;
        }
    }
    Ok(bounded(model, out))
}

/// Whether `x` lies in the state box (within 1e-9) and satisfies mode `mode`'s invariant.
pub fn inside(model: &Model, mode: usize, x: &[f64]) -> Result<bool, String> {
    for (s, v) in model.states.iter().zip(x) {
        let (lo, hi) = match s.domain {
            Domain::Real { lo, hi, .. } => (lo, hi),
            Domain::Int { lo, hi } => (lo as f64, hi as f64),
        };
        if *v < lo - 1e-9 || *v > hi + 1e-9 {
            return Ok(false);
        }
    }
    match &model.modes[mode].invariant {
        Some(inv) => truth(model, inv, x, &[]),
        None => Ok(true),
    }
}

/// The control combinations of a mode (all controls; unused ones at their first value).
pub fn control_levels(model: &Model) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for c in &model.controls {
        let vals = match &c.domain {
            ControlDomain::Real { .. } | ControlDomain::Set(_) => c.domain.values(),
        };
        out = out
            .into_iter()
            .flat_map(|p| {
                vals.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    out
}

/// Most fine integration steps the leap check takes in all (it samples grid points to stay
/// within this).
pub const LEAP_BUDGET: usize = 400_000;

/// Fine steps per flow step in the leap check.
pub const LEAP_SUBSTEPS: usize = 8;

/// Warnings about flow steps that leap over a jump set: from a grid point, at a control
/// level, the true trajectory (RK4 in [`LEAP_SUBSTEPS`] fine steps) enters the guard of an
/// autonomous jump and leaves it again before the step ends, so the discretized step, which
/// tests guards at its end only, misses the jump. One warning per jump, at the first such
/// point found; grid points are sampled evenly when the modes are large (at most
/// [`LEAP_BUDGET`] fine steps in all), so a leap at unsampled points can go unreported.
/// Each warning comes with the span of the jump it is about.
pub fn leap_warnings(model: &Model, ir: &KernelIr) -> Vec<(Span, String)> {
    let Some(dt) = ir.dt else {
        return Vec::new();
    };
    let levels = control_levels(model);
    let mut out = Vec::new();
    for (mi, mode) in model.modes.iter().enumerate() {
        if mode.jumps.is_empty() || mode.flow.is_empty() {
            continue;
        }
        out.extend(mode_leap_warnings(model, ir, mi, &levels, dt));
    }
    out
}

/// The leap warnings of mode `mi` (which has a flow and jumps), its grid points sampled
/// within the budget.
fn mode_leap_warnings(
    model: &Model,
    ir: &KernelIr,
    mi: usize,
    levels: &[Vec<f64>],
    dt: f64,
) -> Vec<(Span, String)> {
    let l = &ir.layout;
    let mode = &model.modes[mi];
    let per_point = levels.len() * LEAP_SUBSTEPS;
    let points = (LEAP_BUDGET / per_point.max(1)).max(1) as u64;
    let stride = l.per_mode.div_ceil(points).max(1);
    let mut reported = vec![false; mode.jumps.len()];
    let mut out = Vec::new();
    let mut r = 0;
    while r < l.per_mode && reported.iter().any(|done| !done) {
        let s = mi as u64 * l.per_mode + r;
        r += stride;
        let x0 = grid_point(ir, s);
        if !matches!(inside(model, mi, &x0), Ok(true)) {
            continue;
        }
        for u in levels {
            if let Some((j, at)) = leap(model, mi, &x0, u, dt)
                && !reported[j]
            {
                reported[j] = true;
                let message = leap_message(model, ir, mi, s, u, dt, j, at);
                out.push((mode.jumps[j].span, message));
            }
        }
    }
    out
}

/// State `s`'s point in value space: each real axis's grid point, each int variable's value.
fn grid_point(ir: &KernelIr, s: u64) -> Vec<f64> {
    let l = &ir.layout;
    let (_, idx) = l.decode(s);
    idx.iter()
        .zip(&l.axes)
        .map(|(v, a)| match a.real {
            Some(g) => g.lo + g.step * *v as f64,
            None => *v as f64,
        })
        .collect()
}

/// The warning that mode `mi`'s flow step from state `s` at controls `u` leaps over jump
/// `j`'s guard (inside it from time `at`).
#[allow(clippy::too_many_arguments)]
fn leap_message(
    model: &Model,
    ir: &KernelIr,
    mi: usize,
    s: u64,
    u: &[f64],
    dt: f64,
    j: usize,
    at: f64,
) -> String {
    let mode = &model.modes[mi];
    let controls: Vec<String> = model
        .controls
        .iter()
        .zip(u)
        .map(|(c, v)| format!("{}={}", c.name, c.domain.show(*v)))
        .collect();
    let dt = hybridc_ir::num::Precision::Readable.show(dt);
    let with = if controls.is_empty() {
        String::new()
    } else {
        format!(" at {}", controls.join(", "))
    };
    format!(
        "in mode `{}`, the flow step of dt {dt} from {}{with} passes through the guard of jump `{}` (at t = {at:.3}) and leaves it before the step ends: the discretized step tests guards at its end and misses the jump there; lower `dt`, or widen the guard",
        mode.name,
        ir.layout.state_name(s),
        mode.jumps[j].name
    )
}

/// The first jump (and the time within the step) whose guard holds inside the step from `x0`
/// under `u` but at neither end; `None` when there is none (or the trajectory fails).
fn leap(model: &Model, mode: usize, x0: &[f64], u: &[f64], dt: f64) -> Option<(usize, f64)> {
    let jumps = &model.modes[mode].jumps;
    let holds = |x: &[f64]| -> Vec<bool> {
        jumps
            .iter()
            .map(|j| match &j.guard {
                Some(g) => truth(model, g, x, u).unwrap_or(false),
                None => true,
            })
            .collect()
    };
    let at_start = holds(x0);
    let h = dt / LEAP_SUBSTEPS as f64;
    let mut x = x0.to_vec();
    let mut inside: Vec<Option<f64>> = vec![None; jumps.len()];
    for k in 1..=LEAP_SUBSTEPS {
        x = step(model, Scheme::Rk4, mode, &x, u, h).ok()?;
        if x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let now = holds(&x);
        if k == LEAP_SUBSTEPS {
            return (0..jumps.len())
                .find(|&j| inside[j].is_some() && !now[j] && !at_start[j])
                .map(|j| (j, inside[j].unwrap_or(0.0)));
        }
        for (j, hit) in now.into_iter().enumerate() {
            if hit && inside[j].is_none() {
                inside[j] = Some(k as f64 * h);
            }
        }
    }
    None
}
