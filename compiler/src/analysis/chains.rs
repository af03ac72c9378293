//! Jump sequences: which sequences of autonomous jumps can follow a flow step, and the time
//! step of flows that decides where the step ends.
//!
//! Input: a checked [`Model`], a mode with a flow and the time step `dt` ([`time_step`]).
//! Output: the tree of the sequences of at most [`MAX_JUMP_CHAIN`] jumps whose guards can hold
//! one after the other ([`chains`]): each node a sequence (its path from the root), the root
//! the empty one. Lowering builds one choice per node (`lower/jumps.rs`), the size estimate
//! counts them (`estimate.rs`), so the two agree by construction.
//! Invariants: a sequence is left out only where interval arithmetic shows that its last
//! jump's guard is false at every point the jumps before it can land on, starting from a box
//! that contains every end of a flow step from the state box at any control value (each
//! interval widened by a billionth for rounding): its choice's guard would be false at every
//! state, so leaving it out changes no value and no policy. Building stops after `cap` nodes
//! ([`Chains::truncated`]), so no model makes it take more than linear work in `cap`.

use crate::interval::{self, Interval};
use crate::model::{ControlDomain, Domain, Model, Scheme, TExpr, TExprKind};
use hybridc_ir::expr::{Memo, Sub, ValueSpace};
use hybridc_ir::ops::BinOp;

/// Most jumps one instant may chain after a flow step (the Zeno check rules out cycles at no
/// cost; this bounds the rest).
pub const MAX_JUMP_CHAIN: usize = 4;

/// One jump of a sequence and the sequences that continue after it.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// The jump: its index among the jumps of the mode it is taken in.
    pub jump: usize,
    /// The mode it lands in (whose jumps the children are).
    pub mode: usize,
    /// The jumps of that mode whose guards can hold where it lands, in declaration order
    /// (the others are false there wherever the sequence so far can happen).
    pub can_follow: Vec<usize>,
    /// The sequences that continue with one of them (none at [`MAX_JUMP_CHAIN`] jumps).
    pub children: Vec<Chain>,
}

/// The jump sequences of one mode's flow step.
#[derive(Clone, Debug, PartialEq)]
pub struct Chains {
    /// The jumps whose guards can hold at the end of the flow step, in declaration order.
    pub can_follow: Vec<usize>,
    /// The first jumps (each the root of its continuations).
    pub roots: Vec<Chain>,
    /// The sequences, the empty one included (the nodes of the tree plus one); when
    /// `truncated`, the number of sequences of up to [`MAX_JUMP_CHAIN`] jumps without pruning
    /// (an upper bound, over the cap as the tree is).
    pub count: u128,
    /// True when building stopped at its cap: `roots` is incomplete.
    pub truncated: bool,
}

/// The tree of the jump sequences that can follow a flow step of length `dt` in mode `mi`,
/// at most `cap` jumps in all.
pub fn chains(model: &Model, mi: usize, dt: f64, cap: u128) -> Chains {
    let start = end_box(model, mi, dt);
    let mut left = cap;
    let mut truncated = false;
    let (can_follow, roots) = grow(model, mi, &start, 0, &mut left, &mut truncated);
    let count = if truncated {
        let mut memo = vec![vec![None; MAX_JUMP_CHAIN]; model.modes.len()];
        unpruned(model, mi, 0, &mut memo)
    } else {
        cap - left + 1
    };
    Chains {
        can_follow,
        roots,
        count,
        truncated,
    }
}

/// The number of sequences from mode `m` at `depth` if every jump could follow every other.
fn unpruned(model: &Model, m: usize, depth: usize, memo: &mut [Vec<Option<u128>>]) -> u128 {
    if depth >= MAX_JUMP_CHAIN {
        return 1;
    }
    if let Some(v) = memo[m][depth] {
        return v;
    }
    let mut n = 1u128;
    for j in &model.modes[m].jumps {
        n = n.saturating_add(unpruned(model, j.target, depth + 1, memo));
    }
    memo[m][depth] = Some(n);
    n
}

/// The jumps of mode `mi` that can hold on the box `at`, and the sequences that start with
/// one of them (none at `depth` [`MAX_JUMP_CHAIN`]).
fn grow(
    model: &Model,
    mi: usize,
    at: &[Interval],
    depth: usize,
    left: &mut u128,
    truncated: &mut bool,
) -> (Vec<usize>, Vec<Chain>) {
    let mut can_follow = Vec::new();
    let mut out = Vec::new();
    for (ji, j) in model.modes[mi].jumps.iter().enumerate() {
        let Some(held) = can_hold(j.guard.as_ref(), at) else {
            continue;
        };
        can_follow.push(ji);
        if depth >= MAX_JUMP_CHAIN || *truncated {
            continue;
        }
        if *left == 0 {
            *truncated = true;
            continue;
        }
        *left -= 1;
        // A reset onto a `clamp` or `periodic` axis lands on it (clamped, or wrapped).
        let landing: Vec<Interval> = interval::bounded(
            model,
            interval::reset(&j.resets, &held)
                .into_iter()
                .map(widen)
                .collect(),
        );
        let (follow, children) = grow(model, j.target, &landing, depth + 1, left, truncated);
        out.push(Chain {
            jump: ji,
            mode: j.target,
            can_follow: follow,
            children,
        });
    }
    (can_follow, out)
}

/// The box `at` narrowed by `guard`, or `None` where the guard cannot hold on it.
fn can_hold(guard: Option<&TExpr>, at: &[Interval]) -> Option<Vec<Interval>> {
    let Some(g) = guard else {
        return Some(at.to_vec());
    };
    let narrowed = interval::narrow(g, at);
    if interval::box_empty(&narrowed) || never(g, &narrowed) {
        None
    } else {
        Some(narrowed)
    }
}

/// True when the condition is false everywhere on the box (conjunctions, disjunctions and
/// comparisons of bounded operands; anything else may hold).
fn never(g: &TExpr, b: &[Interval]) -> bool {
    never_in(g, b, &mut Memo::new())
}

/// [`never`] of a node, each shared node decided once.
fn never_in(g: &TExpr, b: &[Interval], memo: &mut Memo<bool>) -> bool {
    let mut never = |x: &Sub<ValueSpace>, b: &[Interval]| memo.get(x, |m, x| never_in(x, b, m));
    match &g.kind {
        TExprKind::Bool(v) => !v,
        TExprKind::Binary(BinOp::And, x, y) => never(x, b) || never(y, b),
        TExprKind::Binary(BinOp::Or, x, y) => never(x, b) && never(y, b),
        TExprKind::Binary(op, x, y) if op.is_comparison() && x.ty != crate::model::Type::Bool => {
            let (l, r) = (interval::eval(x, b), interval::eval(y, b));
            if l.is_empty() || r.is_empty() {
                return false;
            }
            match op {
                BinOp::Lt => l.lo >= r.hi,
                BinOp::Le => l.lo > r.hi,
                BinOp::Gt => l.hi <= r.lo,
                BinOp::Ge => l.hi < r.lo,
                BinOp::Eq => l.hi < r.lo || l.lo > r.hi,
                _ => false,
            }
        }
        _ => false,
    }
}

/// `x` widened by a billionth of its size (at least of 1) on each side, closed.
fn widen(x: Interval) -> Interval {
    if x.is_empty() {
        return x;
    }
    let pad = |v: f64| 1e-9 * (1.0 + v.abs());
    Interval::closed(x.lo - pad(x.lo), x.hi + pad(x.hi))
}

/// A box containing the end of every flow step of length `dt` of mode `mi` from the state
/// box, at any control value: each integrator stage bounded over the box of the stage before
/// (the end is the start plus `dt` times a convex combination of the stages' slopes).
fn end_box(model: &Model, mi: usize, dt: f64) -> Vec<Interval> {
    let n = model.states.len();
    // Controls are read as extra variables `n + j`, bounded by their values. Both boxes are
    // widened: a grid point `lo + step * i` or a level may round past its interval's end.
    let mut at = interval::domain_box(model);
    at.extend(model.controls.iter().map(|c| match &c.domain {
        ControlDomain::Real { lo, hi, .. } => Interval::closed(*lo, *hi),
        ControlDomain::Set(vs) => vs.iter().fold(
            Interval::closed(f64::INFINITY, f64::NEG_INFINITY),
            |acc, v| acc.join(Interval::closed(*v, *v)),
        ),
    }));
    let at: Vec<Interval> = at.into_iter().map(widen).collect();
    let rhs: Vec<(usize, TExpr)> = model.modes[mi]
        .flow
        .iter()
        .map(|(v, e)| {
            let e = e.rewrite(&mut |x| match x.kind {
                TExprKind::Control(j) => Some(TExpr::new(TExprKind::State(n + j), x.ty)),
                _ => None,
            });
            (*v, e)
        })
        .collect();
    let slopes = |b: &[Interval]| -> Vec<Interval> {
        rhs.iter().map(|(_, e)| interval::eval(e, b)).collect()
    };
    let shift = |b: &[Interval], k: &[Interval], h: f64| -> Vec<Interval> {
        let mut out = b.to_vec();
        for ((v, _), k) in rhs.iter().zip(k) {
            out[*v] = widen(b[*v].plus(k.scale(h)));
        }
        out
    };
    let stages = match model.solve.scheme {
        Scheme::Euler => vec![],
        Scheme::Rk2 => vec![dt],
        Scheme::Rk4 => vec![dt / 2.0, dt / 2.0, dt],
    };
    let mut k = slopes(&at);
    let mut hull = k.clone();
    for h in stages {
        k = slopes(&shift(&at, &k, h));
        hull = hull.iter().zip(&k).map(|(a, b)| a.join(*b)).collect();
    }
    let mut end = shift(&at, &hull, dt);
    end.truncate(n);
    // On a `clamp` or `periodic` axis the end is brought back onto the axis before any guard
    // reads it.
    interval::bounded(model, end)
}

/// The controls a mode's flow and running cost read, with their values.
pub fn mode_controls(model: &Model, mi: usize) -> Vec<(usize, Vec<f64>)> {
    let mode = &model.modes[mi];
    let mut used = vec![false; model.controls.len()];
    let mut mark = |e: &TExpr| {
        e.visit(&mut |x| {
            if let TExprKind::Control(j) = x.kind {
                used[j] = true
            }
        })
    };
    for (_, e) in &mode.flow {
        mark(e);
    }
    if let Some(r) = &mode.running {
        mark(r);
    }
    (0..model.controls.len())
        .filter(|&j| used[j])
        .map(|j| (j, model.controls[j].domain.values()))
        .collect()
}

/// Every combination of the values of `controls` (the first varying slowest).
pub fn combinations(controls: &[(usize, Vec<f64>)], n: usize) -> Vec<Vec<Option<f64>>> {
    let mut out = vec![vec![None; n]];
    for (j, vals) in controls {
        out = out
            .into_iter()
            .flat_map(|c| {
                vals.iter().map(move |v| {
                    let mut c = c.clone();
                    c[*j] = Some(*v);
                    c
                })
            })
            .collect();
    }
    out
}

/// The fastest speed of each state variable's flow over the state box, at any control level
/// (infinite where interval arithmetic cannot bound it).
pub fn flow_speeds(model: &Model) -> Vec<f64> {
    let domain = interval::domain_box(model);
    let mut fastest = vec![0.0f64; model.states.len()];
    for (mi, mode) in model.modes.iter().enumerate() {
        for ctl in combinations(&mode_controls(model, mi), model.controls.len()) {
            for (v, e) in &mode.flow {
                let e = e.rewrite(&mut |x| match x.kind {
                    TExprKind::Control(j) => ctl
                        .get(j)
                        .copied()
                        .flatten()
                        .map(|v| TExpr::new(TExprKind::Real(v), crate::model::Type::Real)),
                    _ => None,
                });
                let rate = interval::eval(&e, &domain);
                fastest[*v] = fastest[*v].max(rate.lo.abs().max(rate.hi.abs()));
            }
        }
    }
    fastest
}

/// The time step of flows: the `dt` setting, or one that lets the fastest flow cross two
/// cells per step (bounded over the state box for every control level); `None` when no flow
/// can be bounded.
pub fn time_step(model: &Model) -> Option<f64> {
    if let Some(dt) = model.solve.dt {
        return Some(dt);
    }
    let best = model
        .states
        .iter()
        .zip(flow_speeds(model))
        .filter_map(|(s, speed)| match s.domain {
            // A periodic axis's `hi` is `lo` again: `points` cells, not one fewer.
            Domain::Real {
                lo,
                hi,
                points,
                boundary: crate::model::Boundary::Periodic,
            } => Some((speed, (hi - lo) / points as f64)),
            Domain::Real { lo, hi, points, .. } => Some((speed, (hi - lo) / (points - 1) as f64)),
            Domain::Int { .. } => None,
        })
        .filter(|(speed, _)| speed.is_finite() && *speed > 0.0)
        .map(|(speed, step)| 2.0 * step / speed)
        .fold(f64::INFINITY, f64::min);
    best.is_finite().then_some(best)
}

/// Most steps a law over `time` is compiled for (one flow step per step of the run).
pub const MAX_SCHEDULE: u64 = 1000;

/// The steps of a run of a behavior that ends by `time >= T` (`time > T` when `strict`) with
/// steps of `dt`: the least `k >= 1` at which the time as the behaviors count it,
/// `k as f64 * dt`, reaches `T`; `None` when that is over [`MAX_SCHEDULE`].
pub fn schedule_len((t, strict): (f64, bool), dt: f64) -> Option<u64> {
    let reached = |k: u64| {
        let time = k as f64 * dt;
        if strict { time > t } else { time >= t }
    };
    let guess = (t / dt).floor();
    if !guess.is_finite() || guess > MAX_SCHEDULE as f64 {
        return None;
    }
    let mut k = (guess as u64).saturating_sub(2).max(1);
    while !reached(k) {
        k += 1;
    }
    (k <= MAX_SCHEDULE).then_some(k)
}
