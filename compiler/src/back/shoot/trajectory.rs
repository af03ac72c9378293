//! The trajectory of a plan's variables: its cost and constraint residuals for the optimizer
//! ([`evaluate`]), and its replay with event location for the answer ([`replay`]).
//!
//! Input: a [`Plan`] and a variable vector `z` (durations, then controls). Output: the
//! optimizer's [`Values`] (with, on request, a sentence naming each constraint), or a
//! [`Replay`]: rows, segments and the total cost.
//! Invariants: both integrate the same RK4 steps (`STEPS` per sub-interval, the running cost
//! as an extra state, `exp(-LAMBDA t)` discounting), so the replay's cost equals the
//! optimizer's up to where an event is located inside a step; every point after a step or a
//! reset is brought onto `clamp` and `periodic` axes as the kernels do
//! ([`crate::dynamics::bounded`]); a guard hit is located by 40 bisections of the step.

use super::guard::{conjuncts, distance};
use super::nlp::Values;
use super::{Plan, STEPS, SegmentResult, Via};
use crate::dynamics::{bounded, flow, num, reset, truth};
use crate::model::{Domain, Jump, Model, print_texpr};
use crate::simulate::Row;
use hybridc_ir::kernel::Boundary;

/// Where an integration is: time, point, cost so far (in the objective's own sign).
#[derive(Clone, Debug)]
struct At {
    t: f64,
    x: Vec<f64>,
    cost: f64,
}

/// The jump or switch that ends segment `k`, when it is not the last.
fn ending<'m>(plan: &Plan<'m>, k: usize) -> Option<&'m Jump> {
    let mode = &plan.model.modes[plan.segments[k].mode];
    match plan.segments[k].via {
        Via::Jump(i) => Some(&mode.jumps[i]),
        Via::Switch(i) => Some(&mode.switches[i]),
        Via::Target => None,
    }
}

/// The time derivative of (point, cost) in mode `m` under `u` at time `t`.
fn derivative(
    plan: &Plan<'_>,
    m: usize,
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<(Vec<f64>, f64), String> {
    let model = plan.model;
    let running = match &model.modes[m].running {
        Some(r) => num(model, r, x, u)?,
        None => 0.0,
    };
    Ok((flow(model, m, x, u)?, (-plan.lambda * t).exp() * running))
}

/// One RK4 step of length `h` of (point, cost).
fn rk4(plan: &Plan<'_>, m: usize, a: &At, u: &[f64], h: f64) -> Result<At, String> {
    let shift = |k: &(Vec<f64>, f64), s: f64| -> Vec<f64> {
        a.x.iter().zip(&k.0).map(|(x, d)| x + s * d).collect()
    };
    let k1 = derivative(plan, m, &a.x, u, a.t)?;
    let k2 = derivative(plan, m, &shift(&k1, h / 2.0), u, a.t + h / 2.0)?;
    let k3 = derivative(plan, m, &shift(&k2, h / 2.0), u, a.t + h / 2.0)?;
    let k4 = derivative(plan, m, &shift(&k3, h), u, a.t + h)?;
    let x: Vec<f64> = (0..a.x.len())
        .map(|i| a.x[i] + h / 6.0 * (k1.0[i] + 2.0 * k2.0[i] + 2.0 * k3.0[i] + k4.0[i]))
        .collect();
    let cost = a.cost + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
    let x = bounded(plan.model, x);
    if x.iter().any(|v| !v.is_finite()) || !cost.is_finite() {
        return Err(format!("the flow is not finite at t = {}", a.t + h));
    }
    Ok(At {
        t: a.t + h,
        x,
        cost,
    })
}

/// The constraints collected along a trajectory, with their sentences when asked for.
struct Collect {
    eq: Vec<f64>,
    ineq: Vec<f64>,
    /// Whether to write the sentences (only for a message: formatting costs time).
    labelled: bool,
    eq_labels: Vec<String>,
    ineq_labels: Vec<String>,
}

impl Collect {
    /// An inequality `v <= 0`.
    fn le(&mut self, v: f64, label: impl FnOnce() -> String) {
        self.ineq.push(v);
        if self.labelled {
            self.ineq_labels.push(label());
        }
    }

    /// An equality `v = 0`.
    fn eq(&mut self, v: f64, label: impl FnOnce() -> String) {
        self.eq.push(v);
        if self.labelled {
            self.eq_labels.push(label());
        }
    }
}

/// The cost (times the plan's sign) and the constraint residuals of the trajectory of `z`;
/// with `labels`, a sentence for each constraint, equalities first.
pub fn evaluate(
    plan: &Plan<'_>,
    z: &[f64],
    labels: Option<&mut Vec<String>>,
) -> Result<Values, String> {
    let mut c = Collect {
        eq: Vec::new(),
        ineq: Vec::new(),
        labelled: labels.is_some(),
        eq_labels: Vec::new(),
        ineq_labels: Vec::new(),
    };
    let mut at = At {
        t: 0.0,
        x: plan.x0.clone(),
        cost: 0.0,
    };
    let last = plan.segments.len() - 1;
    for (k, seg) in plan.segments.iter().enumerate() {
        for i in 0..plan.intervals {
            let h = plan.length(z, k, i) / STEPS as f64;
            let u = plan.controls(z, k, i);
            for _ in 0..STEPS {
                at = rk4(plan, seg.mode, &at, u, h)?;
            }
            let end = i + 1 == plan.intervals;
            node(
                plan,
                seg.mode,
                &at,
                u,
                !end,
                !end || seg.via == Via::Target,
                &mut c,
            )?;
        }
        let u = plan.controls(z, k, plan.intervals - 1).to_vec();
        if k == last {
            at.cost += (-plan.lambda * at.t).exp() * target(plan, &at.x, &u, &mut c)?;
            continue;
        }
        let Some(jump) = ending(plan, k) else {
            continue;
        };
        at = transition(plan, k, jump, at, &u, &mut c)?;
    }
    if let Some(l) = labels {
        *l = c.eq_labels;
        l.extend(c.ineq_labels);
    }
    Ok(Values {
        cost: super::sign(plan) * at.cost,
        eq: c.eq,
        ineq: c.ineq,
    })
}

/// The constraints at the end of a sub-interval of mode `m`: the state box; with `invariant`,
/// the mode's invariant; with `inside` (not the segment's last sub-interval), that no jump
/// guard of the mode holds.
fn node(
    plan: &Plan<'_>,
    m: usize,
    at: &At,
    u: &[f64],
    inside: bool,
    invariant: bool,
    c: &mut Collect,
) -> Result<(), String> {
    let model = plan.model;
    let (t, name) = (at.t, &model.modes[m].name);
    box_constraints(model, &at.x, c, t);
    if let Some(inv) = model.modes[m].invariant.as_ref().filter(|_| invariant) {
        for e in conjuncts(inv) {
            let d = distance(model, e, &at.x, u)?;
            c.le(d, || {
                format!(
                    "the invariant `{}` of mode `{name}` at t = {t:.6}",
                    print_texpr(model, e)
                )
            });
        }
    }
    if inside {
        for j in &model.modes[m].jumps {
            let Some(g) = &j.guard else { continue };
            let d = distance(model, g, &at.x, u)?;
            c.le(-d, || {
                format!(
                    "the guard `{}` of jump `{}` must not hold inside the segment of mode `{name}` (at t = {t:.6})",
                    print_texpr(model, g),
                    j.name
                )
            });
        }
    }
    Ok(())
}

/// The state box at a point: `lo <= x <= hi` for each real variable without `clamp` or
/// `periodic` (those never leave their axis).
fn box_constraints(model: &Model, x: &[f64], c: &mut Collect, t: f64) {
    for (s, v) in model.states.iter().zip(x) {
        if let Domain::Real {
            lo,
            hi,
            boundary: Boundary::Constrained,
            ..
        } = s.domain
        {
            c.le(lo - v, || {
                format!("the state box `{} >= {lo}` at t = {t:.6}", s.name)
            });
            c.le(v - hi, || {
                format!("the state box `{} <= {hi}` at t = {t:.6}", s.name)
            });
        }
    }
}

/// The end of segment `k` by `jump`: its guard (an equality for a jump, each conjunct an
/// inequality for a switch), its cost at the pre-jump point, its resets, and the
/// destination's invariant at the landing point.
fn transition(
    plan: &Plan<'_>,
    k: usize,
    jump: &Jump,
    mut at: At,
    u: &[f64],
    c: &mut Collect,
) -> Result<At, String> {
    let model = plan.model;
    let seg = plan.segments[k];
    let from = &model.modes[seg.mode].name;
    if let Some(g) = &jump.guard {
        if matches!(seg.via, Via::Jump(_)) {
            let d = distance(model, g, &at.x, u)?;
            c.eq(d, || {
                format!(
                    "the guard `{}` of jump `{}` of mode `{from}` at the segment's end",
                    print_texpr(model, g),
                    jump.name
                )
            });
        } else {
            for e in conjuncts(g) {
                let d = distance(model, e, &at.x, u)?;
                c.le(d, || {
                    format!(
                        "the guard `{}` of switch `{}` of mode `{from}`",
                        print_texpr(model, e),
                        jump.name
                    )
                });
            }
        }
    }
    if let Some(cost) = &jump.cost {
        at.cost += (-plan.lambda * at.t).exp() * num(model, cost, &at.x, u)?;
    }
    at.x = reset(model, &jump.resets, &at.x)?;
    let to = &model.modes[jump.target];
    if let Some(inv) = &to.invariant {
        for e in conjuncts(inv) {
            let d = distance(model, e, &at.x, u)?;
            c.le(d, || {
                format!(
                    "the invariant `{}` of mode `{}` where `{}` lands",
                    print_texpr(model, e),
                    to.name,
                    jump.name
                )
            });
        }
    }
    Ok(at)
}

/// The target at the end: with one `target`, each conjunct of its guard must hold; with
/// several, the nearest one's guard. Returns the terminal term of the nearest target.
fn target(plan: &Plan<'_>, x: &[f64], u: &[f64], c: &mut Collect) -> Result<f64, String> {
    let model = plan.model;
    let (best, d) = nearest_target(plan, x, u)?;
    let t = &model.targets[best];
    if model.targets.len() == 1 {
        for e in conjuncts(&t.guard) {
            let d = distance(model, e, x, u)?;
            c.le(d, || {
                format!("the target `{}` at the end", print_texpr(model, e))
            });
        }
    } else {
        c.le(d, || {
            format!(
                "the nearest target `{}` at the end",
                print_texpr(model, &t.guard)
            )
        });
    }
    match &t.terminal {
        Some(e) => num(model, e, x, u),
        None => Ok(0.0),
    }
}

/// The target whose guard is nearest to holding at `x` (the first where several hold), and
/// its signed distance.
fn nearest_target(plan: &Plan<'_>, x: &[f64], u: &[f64]) -> Result<(usize, f64), String> {
    let mut best = (0, f64::INFINITY);
    for (i, t) in plan.model.targets.iter().enumerate() {
        let d = distance(plan.model, &t.guard, x, u)?;
        if d.max(0.0) < best.1.max(0.0) || (best.1 > 0.0 && d < best.1) {
            best = (i, d);
        }
    }
    Ok(best)
}

/// The trajectory of the optimizer's answer as the true dynamics run it.
#[derive(Clone, Debug)]
pub struct Replay {
    /// Rows: the start, each fine step, each jump or switch, the target.
    pub rows: Vec<Row>,
    /// The segments with the times the replay found.
    pub segments: Vec<SegmentResult>,
    /// The total cost, in the objective's own sign.
    pub total: f64,
}

/// Tolerance of the replay on a guard, a target, the box and an invariant, in the units of
/// the compared quantities (the optimizer's answer meets them to its feasibility).
const REPLAY_TOLERANCE: f64 = 1e-6;

/// Replays the answer `z`: the same RK4 steps, with every jump guard of the segment's mode
/// and the target tested at each step's end and a hit located by bisection. A jump inside a
/// segment other than at its planned end, a target reached before the last segment, a planned
/// jump whose guard is not reached, or a point outside the box or the invariant is an error
/// naming it.
pub fn replay(plan: &Plan<'_>, z: &[f64]) -> Result<Replay, String> {
    let model = plan.model;
    let mut at = At {
        t: 0.0,
        x: plan.x0.clone(),
        cost: 0.0,
    };
    let first_u = plan.controls(z, 0, 0).to_vec();
    let mut out = Replay {
        rows: vec![row(&at, plan.segments[0].mode, &first_u, "start")],
        segments: Vec::new(),
        total: 0.0,
    };
    let last = plan.segments.len() - 1;
    for (k, seg) in plan.segments.iter().enumerate() {
        let start = at.t;
        let planned_end = start + plan.duration(z, k);
        let (reached, ended) = replay_segment(plan, z, k, &mut at, &mut out.rows)?;
        let u = plan.controls(z, k, plan.intervals - 1).to_vec();
        out.segments.push(SegmentResult {
            segment: *seg,
            start,
            end: at.t,
            lengths: (0..plan.intervals).map(|i| plan.length(z, k, i)).collect(),
            controls: (0..plan.intervals)
                .map(|i| plan.controls(z, k, i).to_vec())
                .collect(),
        });
        let near = k == last && nearest_target(plan, &at.x, &u)?.1 <= REPLAY_TOLERANCE;
        if reached || near {
            if k != last {
                return Err(format!(
                    "the trajectory reaches the target in mode `{}` at t = {:.6}, before the sequence ends: leave out the modes after it",
                    model.modes[seg.mode].name, at.t
                ));
            }
            let (best, _) = nearest_target(plan, &at.x, &u)?;
            if let Some(e) = &model.targets[best].terminal {
                at.cost += (-plan.lambda * at.t).exp() * num(model, e, &at.x, &u)?;
            }
            out.rows.push(row(&at, seg.mode, &u, "target"));
            break;
        }
        if k == last {
            let (_, d) = nearest_target(plan, &at.x, &u)?;
            return Err(format!(
                "the replayed trajectory ends at t = {:.6} without reaching the target (its guard is off by {})",
                at.t,
                hybridc_ir::num::Precision::Readable.show(d)
            ));
        }
        let jump = ending(plan, k).ok_or("a segment without its transition")?;
        if !ended {
            check_planned_end(plan, k, jump, &at, &u, planned_end)?;
        }
        at = take(plan, jump, at, &u)?;
        let kind = if matches!(seg.via, Via::Jump(_)) {
            "jump"
        } else {
            "switch"
        };
        out.rows
            .push(row(&at, jump.target, &u, &format!("{kind}:{}", jump.name)));
    }
    out.total = at.cost;
    Ok(out)
}

/// The guard of the transition that ends segment `k` must hold (within the tolerance) where
/// the segment's steps end.
fn check_planned_end(
    plan: &Plan<'_>,
    k: usize,
    jump: &Jump,
    at: &At,
    u: &[f64],
    planned: f64,
) -> Result<(), String> {
    let model = plan.model;
    let Some(g) = &jump.guard else { return Ok(()) };
    let d = distance(model, g, &at.x, u)?;
    if d <= REPLAY_TOLERANCE {
        return Ok(());
    }
    Err(format!(
        "the guard `{}` of `{}` in mode `{}` does not hold where the segment ends (t = {planned:.6}; off by {})",
        print_texpr(model, g),
        jump.name,
        model.modes[plan.segments[k].mode].name,
        hybridc_ir::num::Precision::Readable.show(d)
    ))
}

/// Takes `jump` at `at`: its cost, then its resets.
fn take(plan: &Plan<'_>, jump: &Jump, mut at: At, u: &[f64]) -> Result<At, String> {
    if let Some(c) = &jump.cost {
        at.cost += (-plan.lambda * at.t).exp() * num(plan.model, c, &at.x, u)?;
    }
    at.x = reset(plan.model, &jump.resets, &at.x)?;
    Ok(at)
}

/// What an event test found at a step's end.
#[derive(Clone, Copy, PartialEq)]
enum Event {
    None,
    /// The mode's `jumps[i]` holds.
    Jump(usize),
    /// The target holds.
    Target,
}

/// The event at a point of mode `m`: the target first, then the first jump whose guard holds.
fn event(plan: &Plan<'_>, m: usize, x: &[f64], u: &[f64]) -> Result<Event, String> {
    let model = plan.model;
    if nearest_target(plan, x, u)?.1 <= 0.0 {
        return Ok(Event::Target);
    }
    for (i, j) in model.modes[m].jumps.iter().enumerate() {
        if let Some(g) = &j.guard
            && truth(model, g, x, u)?
        {
            return Ok(Event::Jump(i));
        }
    }
    Ok(Event::None)
}

/// Replays segment `k` from `at`, pushing a row per step. Returns whether the target was
/// reached and whether the planned jump was taken at an event inside the last step.
fn replay_segment(
    plan: &Plan<'_>,
    z: &[f64],
    k: usize,
    at: &mut At,
    rows: &mut Vec<Row>,
) -> Result<(bool, bool), String> {
    let model = plan.model;
    let seg = plan.segments[k];
    let m = seg.mode;
    let total = plan.intervals * STEPS;
    let end = at.t + plan.duration(z, k);
    // A planned jump is taken where the replay locates it, within this much of the
    // segment's planned end.
    let slack = REPLAY_TOLERANCE * (1.0 + plan.duration(z, k));
    for n in 0..total {
        let h = plan.length(z, k, n / STEPS) / STEPS as f64;
        let u = plan.controls(z, k, n / STEPS);
        let mut next = rk4(plan, m, at, u, h)?;
        let mut ev = event(plan, m, &next.x, u)?;
        if ev != Event::None {
            next = rk4(plan, m, at, u, locate(plan, m, at, u, h)?)?;
            ev = event(plan, m, &next.x, u)?;
        }
        // A step that ends in a jump may end just outside the mode's domain: that is how a
        // trajectory crosses into a guard.
        inside(plan, m, &next.x, u, next.t, ev == Event::None)?;
        *at = next;
        let left = end - at.t;
        match ev {
            Event::None => rows.push(row(at, m, u, "step")),
            Event::Target => return Ok((true, false)),
            Event::Jump(_) if planned_holds(plan, k, &at.x, u)? && left <= slack => {
                return Ok((false, true));
            }
            Event::Jump(i) => {
                let j = &model.modes[m].jumps[i];
                return Err(format!(
                    "in mode `{}` the guard `{}` of jump `{}` holds at t = {:.6}, inside the segment (which ends at t = {end:.6}): the dynamics jump there, off the sequence",
                    model.modes[m].name,
                    j.guard
                        .as_ref()
                        .map(|g| print_texpr(model, g))
                        .unwrap_or_default(),
                    j.name,
                    at.t,
                ));
            }
        }
    }
    Ok((false, false))
}

/// Whether the planned jump that ends segment `k` (when it ends by one) holds at `x`.
fn planned_holds(plan: &Plan<'_>, k: usize, x: &[f64], u: &[f64]) -> Result<bool, String> {
    let Via::Jump(p) = plan.segments[k].via else {
        return Ok(false);
    };
    match &plan.model.modes[plan.segments[k].mode].jumps[p].guard {
        Some(g) => truth(plan.model, g, x, u),
        None => Ok(false),
    }
}

/// The first length within a step of length `h` from `at` at whose end an event holds, by
/// 40 bisections.
fn locate(plan: &Plan<'_>, m: usize, at: &At, u: &[f64], h: f64) -> Result<f64, String> {
    let (mut lo, mut hi) = (0.0, h);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        let p = rk4(plan, m, at, u, mid)?;
        if event(plan, m, &p.x, u)? == Event::None {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi)
}

/// A replayed point must lie in the state box, outside every `forbid` set and, with
/// `invariant`, in the mode's invariant (within the tolerance).
fn inside(
    plan: &Plan<'_>,
    m: usize,
    x: &[f64],
    u: &[f64],
    t: f64,
    invariant: bool,
) -> Result<(), String> {
    let model = plan.model;
    for (s, v) in model.states.iter().zip(x) {
        if let Domain::Real { lo, hi, .. } = s.domain
            && (*v < lo - REPLAY_TOLERANCE || *v > hi + REPLAY_TOLERANCE)
        {
            return Err(format!(
                "the trajectory leaves the state space at t = {t:.6}: {} = {v} is outside [{lo}, {hi}]",
                s.name
            ));
        }
    }
    if let Some(inv) = &model.modes[m].invariant
        && invariant
        && distance(model, inv, x, u)? > REPLAY_TOLERANCE
    {
        return Err(format!(
            "the trajectory leaves the invariant `{}` of mode `{}` at t = {t:.6}",
            print_texpr(model, inv),
            model.modes[m].name
        ));
    }
    for f in &model.forbids {
        if truth(model, f, x, u)? {
            return Err(format!(
                "the trajectory enters the forbidden set `{}` at t = {t:.6}",
                print_texpr(model, f)
            ));
        }
    }
    Ok(())
}

/// A row of the replay.
fn row(at: &At, mode: usize, u: &[f64], event: &str) -> Row {
    Row {
        t: at.t,
        mode,
        x: at.x.clone(),
        u: u.to_vec(),
        event: event.to_string(),
        cost: at.cost,
    }
}
