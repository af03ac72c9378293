//! Simulation of the computed policy through the true continuous dynamics.
//!
//! Input: the checked model, the kernel IR (layout, time step) and the solved values on the
//! grid. Output: a [`Trajectory`]: one row per event (start, decision, jump, switch, target,
//! end) with time, mode, state, controls and the discounted cost so far.
//! Invariants and method: at each decision (every `dt` of the discretization) the choice is
//! the Bellman minimization at the current off-grid point — every control level's flow step
//! (the solver's integrator and `dt`, followed by the jumps whose guards hold at its end) and
//! every allowed switch destination, valued with the multilinear interpolation of the solved
//! values; the chosen control is then applied to the continuous dynamics with fine RK4 steps,
//! and a jump guard that becomes true inside a fine step is located by bisection before its
//! reset is applied. Costs are integrated by the trapezoid rule and discounted continuously.

use crate::ast::Sense;
use crate::eval::{self, Arith};
use crate::lower::KernelIr;
use crate::model::{
    ControlDomain, Discount, Domain, Model, Scheme, TExpr, TExprKind, Update, Value,
};

/// One row of the trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time.
    pub t: f64,
    /// Mode index.
    pub mode: usize,
    /// State values.
    pub x: Vec<f64>,
    /// Control values in force.
    pub u: Vec<f64>,
    /// What happened (`start`, `step`, `jump:NAME`, `switch:NAME`, `target`, `stuck`, `end`).
    pub event: String,
    /// Discounted cost accumulated so far (terminal term included at a target).
    pub cost: f64,
}

/// The result of a simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The rows, in time order.
    pub rows: Vec<Row>,
    /// The total discounted cost.
    pub total: f64,
    /// The interpolated value function at the start, for comparison.
    pub value_at_start: f64,
}

/// Evaluates a model expression at a point (state values as reals; int variables rounded).
pub fn eval_at(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<Value, String> {
    let rec = |a: &TExpr| eval_at(model, a, x, u);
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
            eval::binary(*op, rec(a)?, rec(b)?, Arith::Wrapping).map_err(|e| e.0)?
        }
        TExprKind::If(c, a, b) => match rec(c)? {
            Value::Bool(true) => rec(a)?,
            _ => rec(b)?,
        },
        TExprKind::Call(f, args) => {
            let vals = args.iter().map(rec).collect::<Result<Vec<_>, _>>()?;
            eval::call(*f, &vals, Arith::Wrapping).map_err(|e| e.0)?
        }
        _ => return Err("a behavior condition term outside a behavior".into()),
    })
}

fn truth(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<bool, String> {
    Ok(matches!(eval_at(model, e, x, u)?, Value::Bool(true)))
}

fn num(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<f64, String> {
    Ok(eval_at(model, e, x, u)?.as_f64())
}

struct Sim<'a> {
    model: &'a Model,
    ir: &'a KernelIr,
    values: &'a [f64],
    sign: f64,
}

impl Sim<'_> {
    fn derivative(&self, mode: usize, x: &[f64], u: &[f64]) -> Result<Vec<f64>, String> {
        let mut d = vec![0.0; x.len()];
        for (v, e) in &self.model.modes[mode].flow {
            d[*v] = num(self.model, e, x, u)?;
        }
        Ok(d)
    }

    fn step(
        &self,
        scheme: Scheme,
        mode: usize,
        x: &[f64],
        u: &[f64],
        h: f64,
    ) -> Result<Vec<f64>, String> {
        let add = |a: &[f64], k: &[f64], s: f64| -> Vec<f64> {
            a.iter().zip(k).map(|(a, k)| a + s * k).collect()
        };
        let k1 = self.derivative(mode, x, u)?;
        Ok(match scheme {
            Scheme::Euler => add(x, &k1, h),
            Scheme::Rk2 => {
                let k2 = self.derivative(mode, &add(x, &k1, h), u)?;
                let avg: Vec<f64> = k1.iter().zip(&k2).map(|(a, b)| 0.5 * (a + b)).collect();
                add(x, &avg, h)
            }
            Scheme::Rk4 => {
                let k2 = self.derivative(mode, &add(x, &k1, h / 2.0), u)?;
                let k3 = self.derivative(mode, &add(x, &k2, h / 2.0), u)?;
                let k4 = self.derivative(mode, &add(x, &k3, h), u)?;
                let avg: Vec<f64> = (0..x.len())
                    .map(|i| (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0)
                    .collect();
                add(x, &avg, h)
            }
        })
    }

    /// The interpolated solved value at a point (`None` outside the grid or the domain).
    fn value(&self, mode: usize, x: &[f64]) -> Option<f64> {
        let l = &self.ir.layout;
        let mut corners: Vec<(u64, f64)> = vec![(mode as u64 * l.per_mode, 1.0)];
        for (i, a) in l.axes.iter().enumerate() {
            let mut next = Vec::with_capacity(corners.len() * 2);
            match a.real {
                Some(r) => {
                    let g = (x[i] - r.lo) / r.step;
                    if !(g >= -1e-9 && g <= (r.points - 1) as f64 + 1e-9) {
                        return None;
                    }
                    let i0 = (g.floor().max(0.0) as u64).min(r.points - 2);
                    let w = (g - i0 as f64).clamp(0.0, 1.0);
                    for (s, p) in &corners {
                        next.push((s + i0 * a.stride, p * (1.0 - w)));
                        next.push((s + (i0 + 1) * a.stride, p * w));
                    }
                }
                None => {
                    let off = x[i].round() as i64 - a.lo;
                    if off < 0 || off as u64 >= a.count {
                        return None;
                    }
                    for (s, p) in &corners {
                        next.push((s + off as u64 * a.stride, *p));
                    }
                }
            }
            corners = next;
        }
        let mut v = 0.0;
        for (s, p) in corners {
            if p == 0.0 {
                continue;
            }
            let val = self.values[s as usize];
            if !val.is_finite() {
                return None;
            }
            v += p * val;
        }
        Some(v)
    }

    fn inside(&self, mode: usize, x: &[f64]) -> Result<bool, String> {
        for (s, v) in self.model.states.iter().zip(x) {
            let (lo, hi) = match s.domain {
                Domain::Real { lo, hi, .. } => (lo, hi),
                Domain::Int { lo, hi } => (lo as f64, hi as f64),
            };
            if *v < lo - 1e-9 || *v > hi + 1e-9 {
                return Ok(false);
            }
        }
        match &self.model.modes[mode].invariant {
            Some(inv) => truth(self.model, inv, x, &[]),
            None => Ok(true),
        }
    }

    fn reset(&self, resets: &[(usize, Update)], x: &[f64]) -> Result<Vec<f64>, String> {
        let mut out = x.to_vec();
        for (v, u) in resets {
            if let Update::Expr(e) = u {
                out[*v] = num(self.model, e, x, &[])?;
            }
        }
        Ok(out)
    }

    fn is_target(&self, x: &[f64]) -> Result<Option<f64>, String> {
        for t in &self.model.targets {
            if truth(self.model, &t.guard, x, &[])? {
                return Ok(Some(match &t.terminal {
                    Some(e) => num(self.model, e, x, &[])?,
                    None => 0.0,
                }));
            }
        }
        Ok(None)
    }
}

/// The control combinations of a mode (all controls; unused ones at their first value).
fn control_levels(model: &Model) -> Vec<Vec<f64>> {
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

#[allow(clippy::too_many_arguments)]
/// Simulates from `(mode, x)` for at most `decisions` decisions of length `dt` (the
/// discretization's step unless given), integrating with `fine` RK4 steps per decision.
pub fn simulate(
    model: &Model,
    ir: &KernelIr,
    values: &[f64],
    mode: usize,
    x: Vec<f64>,
    decisions: u64,
    dt: Option<f64>,
    fine: u32,
) -> Result<Trajectory, String> {
    let sim = Sim {
        model,
        ir,
        values,
        sign: if model.sense == Sense::Maximize {
            -1.0
        } else {
            1.0
        },
    };
    let dt_plan = ir
        .dt
        .ok_or("the model has no flow: there is nothing to simulate in continuous time")?;
    let dt = dt.unwrap_or(dt_plan);
    let lambda = match model.discount {
        Discount::Rate(l) => l,
        Discount::Factor(f) => -f.ln() / dt_plan,
        Discount::None => 0.0,
    };
    let disc = |t: f64| (-lambda * t).exp();
    let levels = control_levels(model);
    let value_at_start = sim.value(mode, &x).unwrap_or(f64::NAN);
    let (mut t, mut m, mut x, mut total) = (0.0f64, mode, x, 0.0f64);
    let mut u = levels.first().cloned().unwrap_or_default();
    let mut rows = vec![Row {
        t,
        mode: m,
        x: x.clone(),
        u: u.clone(),
        event: "start".into(),
        cost: 0.0,
    }];
    let push = |rows: &mut Vec<Row>, t: f64, m: usize, x: &[f64], u: &[f64], e: String, c: f64| {
        rows.push(Row {
            t,
            mode: m,
            x: x.to_vec(),
            u: u.to_vec(),
            event: e,
            cost: c,
        })
    };
    for _ in 0..decisions {
        if let Some(term) = sim.is_target(&x)? {
            total += disc(t) * term;
            push(&mut rows, t, m, &x, &u, "target".into(), total);
            return Ok(Trajectory {
                rows,
                total,
                value_at_start,
            });
        }
        // Instant switches first: take one when it beats every flow level.
        let mut switched = 0;
        loop {
            let flow_best = best_flow(&sim, m, &x, &levels, dt_plan, lambda)?;
            let mut best_switch: Option<(f64, usize, Vec<f64>, String, f64)> = None;
            for sw in &model.modes[m].switches {
                if let Some(g) = &sw.guard
                    && !truth(model, g, &x, &[])?
                {
                    continue;
                }
                for landing in switch_landings(&sim, sw, &x)? {
                    if !sim.inside(sw.target, &landing)? {
                        continue;
                    }
                    let c = sw
                        .cost
                        .as_ref()
                        .map_or(Ok(0.0), |c| num(model, c, &x, &[]))?;
                    let Some(v) = sim.value(sw.target, &landing) else {
                        continue;
                    };
                    let q = c + v;
                    if best_switch
                        .as_ref()
                        .is_none_or(|b| sim.sign * q < sim.sign * b.0)
                    {
                        best_switch = Some((q, sw.target, landing, sw.name.clone(), c));
                    }
                }
            }
            match (best_switch, &flow_best) {
                (Some((q, target, landing, name, c)), fb)
                    if fb
                        .as_ref()
                        .is_none_or(|(fq, _)| sim.sign * q < sim.sign * fq)
                        && switched < 8 =>
                {
                    total += disc(t) * c;
                    m = target;
                    x = landing;
                    switched += 1;
                    push(&mut rows, t, m, &x, &u, format!("switch:{name}"), total);
                }
                (_, Some((_, level))) => {
                    u = level.clone();
                    break;
                }
                (_, None) => {
                    push(&mut rows, t, m, &x, &u, "stuck".into(), total);
                    return Ok(Trajectory {
                        rows,
                        total,
                        value_at_start,
                    });
                }
            }
        }
        // The chosen control on the true dynamics, with fine steps and located jumps.
        let h = dt / f64::from(fine.max(1));
        for _ in 0..fine.max(1) {
            let g0 = num(
                model,
                model.modes[m].running.as_ref().unwrap_or(&TExpr {
                    kind: TExprKind::Real(0.0),
                    ty: crate::model::Type::Real,
                    span: Default::default(),
                }),
                &x,
                &u,
            )?;
            let mut next = sim.step(Scheme::Rk4, m, &x, &u, h)?;
            let mut tau = h;
            let jump = first_jump(&sim, m, &next)?;
            if jump.is_some() {
                // Bisection on the fine step for the first time the guard holds.
                let (mut lo, mut hi) = (0.0, h);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    let p = sim.step(Scheme::Rk4, m, &x, &u, mid)?;
                    if first_jump(&sim, m, &p)?.is_some() {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                tau = hi;
                next = sim.step(Scheme::Rk4, m, &x, &u, tau)?;
            }
            let running = |p: &[f64]| {
                num(
                    model,
                    model.modes[m].running.as_ref().unwrap_or(&TExpr {
                        kind: TExprKind::Real(0.0),
                        ty: crate::model::Type::Real,
                        span: Default::default(),
                    }),
                    p,
                    &u,
                )
            };
            let g1 = running(&next)?;
            total += 0.5 * tau * (disc(t) * g0 + disc(t + tau) * g1);
            t += tau;
            x = next;
            if let Some(j) = jump {
                let jmp = &model.modes[m].jumps[j];
                let c = jmp
                    .cost
                    .as_ref()
                    .map_or(Ok(0.0), |c| num(model, c, &x, &[]))?;
                total += disc(t) * c;
                x = sim.reset(&jmp.resets, &x)?;
                m = jmp.target;
                push(&mut rows, t, m, &x, &u, format!("jump:{}", jmp.name), total);
            }
            if sim.is_target(&x)?.is_some() {
                break;
            }
        }
        push(&mut rows, t, m, &x, &u, "step".into(), total);
    }
    push(&mut rows, t, m, &x, &u, "end".into(), total);
    Ok(Trajectory {
        rows,
        total,
        value_at_start,
    })
}

fn first_jump(sim: &Sim<'_>, m: usize, x: &[f64]) -> Result<Option<usize>, String> {
    for (i, j) in sim.model.modes[m].jumps.iter().enumerate() {
        if let Some(g) = &j.guard
            && truth(sim.model, g, x, &[])?
        {
            return Ok(Some(i));
        }
    }
    Ok(None)
}

fn switch_landings(
    sim: &Sim<'_>,
    sw: &crate::model::Jump,
    x: &[f64],
) -> Result<Vec<Vec<f64>>, String> {
    let mut out = vec![x.to_vec()];
    for (v, u) in &sw.resets {
        let options: Vec<f64> = match u {
            Update::Expr(e) => vec![num(sim.model, e, x, &[])?],
            Update::OneOf(es) => es
                .iter()
                .map(|e| num(sim.model, e, x, &[]))
                .collect::<Result<_, _>>()?,
            Update::Any(a, b) => {
                let (a, b) = (num(sim.model, a, x, &[])?, num(sim.model, b, x, &[])?);
                match sim.ir.layout.axes[*v].real {
                    Some(r) => (0..r.points)
                        .map(|k| r.lo + r.step * k as f64)
                        .filter(|c| *c >= a - 1e-9 && *c <= b + 1e-9)
                        .collect(),
                    None => ((a.ceil() as i64)..=(b.floor() as i64))
                        .map(|k| k as f64)
                        .collect(),
                }
            }
        };
        out = out
            .into_iter()
            .flat_map(|p| {
                options.iter().map(move |o| {
                    let mut q = p.clone();
                    q[*v] = *o;
                    q
                })
            })
            .collect();
    }
    Ok(out)
}

/// The best control level at a point: its Q-value by one planning step and interpolation.
fn best_flow(
    sim: &Sim<'_>,
    m: usize,
    x: &[f64],
    levels: &[Vec<f64>],
    dt: f64,
    lambda: f64,
) -> Result<Option<(f64, Vec<f64>)>, String> {
    let model = sim.model;
    let mode = &model.modes[m];
    if mode.flow.is_empty() {
        return Ok(None);
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for u in levels {
        let end = sim.step(model.solve.scheme, m, x, u, dt)?;
        let running = mode
            .running
            .as_ref()
            .map_or(Ok(0.0), |r| num(model, r, x, u))?;
        let (mut to, mut point, mut jump_cost) = (m, end, 0.0);
        for _ in 0..4 {
            let Some(j) = first_jump(sim, to, &point)? else {
                break;
            };
            let jmp = &model.modes[to].jumps[j];
            jump_cost += jmp
                .cost
                .as_ref()
                .map_or(Ok(0.0), |c| num(model, c, &point, &[]))?;
            point = sim.reset(&jmp.resets, &point)?;
            to = jmp.target;
        }
        if !sim.inside(to, &point)? {
            continue;
        }
        let Some(v) = sim.value(to, &point) else {
            continue;
        };
        let q = dt * running + jump_cost + (-lambda * dt).exp() * v;
        if best.as_ref().is_none_or(|b| sim.sign * q < sim.sign * b.0) {
            best = Some((q, u.clone()));
        }
    }
    Ok(best)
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
pub fn leap_warnings(model: &Model, ir: &KernelIr) -> Vec<String> {
    let Some(dt) = ir.dt else {
        return Vec::new();
    };
    let sim = Sim {
        model,
        ir,
        values: &[],
        sign: 1.0,
    };
    let levels = control_levels(model);
    let l = &ir.layout;
    let mut out = Vec::new();
    for (mi, mode) in model.modes.iter().enumerate() {
        if mode.jumps.is_empty() || mode.flow.is_empty() {
            continue;
        }
        let per_point = levels.len() * LEAP_SUBSTEPS;
        let points = (LEAP_BUDGET / per_point.max(1)).max(1) as u64;
        let stride = l.per_mode.div_ceil(points).max(1);
        let mut reported = vec![false; mode.jumps.len()];
        let mut r = 0;
        while r < l.per_mode && reported.iter().any(|done| !done) {
            let s = mi as u64 * l.per_mode + r;
            r += stride;
            let (_, idx) = l.decode(s);
            let x0: Vec<f64> = idx
                .iter()
                .zip(&l.axes)
                .map(|(v, a)| match a.real {
                    Some(g) => g.lo + g.step * *v as f64,
                    None => *v as f64,
                })
                .collect();
            if !matches!(sim.inside(mi, &x0), Ok(true)) {
                continue;
            }
            for u in &levels {
                if let Some((j, at)) = leap(&sim, mi, &x0, u, dt)
                    && !reported[j]
                {
                    reported[j] = true;
                    let controls: Vec<String> = model
                        .controls
                        .iter()
                        .zip(u)
                        .map(|(c, v)| format!("{}={v}", c.name))
                        .collect();
                    let with = if controls.is_empty() {
                        String::new()
                    } else {
                        format!(" at {}", controls.join(", "))
                    };
                    out.push(format!(
                        "in mode `{}`, the flow step of dt {dt} from {}{with} passes through the guard of jump `{}` (at t = {at:.3}) and leaves it before the step ends: the discretized step tests guards at its end and misses the jump there; lower `dt`, or widen the guard",
                        mode.name,
                        l.state_name(s),
                        mode.jumps[j].name
                    ));
                }
            }
        }
    }
    out
}

/// The first jump (and the time within the step) whose guard holds inside the step from `x0`
/// under `u` but at neither end; `None` when there is none (or the trajectory fails).
fn leap(sim: &Sim<'_>, mode: usize, x0: &[f64], u: &[f64], dt: f64) -> Option<(usize, f64)> {
    let jumps = &sim.model.modes[mode].jumps;
    let holds = |x: &[f64]| -> Vec<bool> {
        jumps
            .iter()
            .map(|j| match &j.guard {
                Some(g) => truth(sim.model, g, x, u).unwrap_or(false),
                None => true,
            })
            .collect()
    };
    let at_start = holds(x0);
    let h = dt / LEAP_SUBSTEPS as f64;
    let mut x = x0.to_vec();
    let mut inside: Vec<Option<f64>> = vec![None; jumps.len()];
    for k in 1..=LEAP_SUBSTEPS {
        x = sim.step(Scheme::Rk4, mode, &x, u, h).ok()?;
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
