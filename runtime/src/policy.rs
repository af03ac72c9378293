//! Fixed policies: their Markov chain, properness, evaluation, certification and improvement.
//!
//! Input: a policy (one choice per state) and the set of *active* states (feasible and not a
//! target; the others keep fixed values: terminal values at targets, the infeasible value
//! elsewhere). Output: the chain `v = g + b P v` of the policy in CSR form, the set of states
//! where it is improper, its values (dense LU or Gauss-Seidel), certified bounds, and the
//! greedy improvement of a policy.
//!
//! Invariants: rows exist only for active states and hold positive-probability successors;
//! Gauss-Seidel evaluation uses the same fixed blocks and snapshot rule as the value sweeps,
//! so it is bit-identical for every thread count.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::graph::Qualitative;
use crate::model::{NO_CHOICE, Objective};
use crate::relative_change;
use crate::solve::{Ctx, SolveError, VALUE_LIMIT};
use crate::sweep::{check_value, diverged};

/// The Markov chain of a fixed policy over the active states.
pub(crate) struct Chain {
    /// Row of state `s` is `row_start[s]..row_start[s + 1]` (empty when not active).
    pub row_start: Vec<usize>,
    /// Successor of each entry.
    pub col: Vec<u32>,
    /// Probability of each entry.
    pub prob: Vec<f64>,
    /// Cost of each state's step (0 when not active).
    pub cost: Vec<f64>,
    /// Discount of each state's step (0 when not active).
    pub disc: Vec<f64>,
    /// Active states whose policy entry is not an allowed choice.
    pub missing: Vec<u32>,
}

struct ChainBlock {
    lens: Vec<u32>,
    col: Vec<u32>,
    prob: Vec<f64>,
    cost: Vec<f64>,
    disc: Vec<f64>,
    missing: Vec<u32>,
}

impl Chain {
    /// `g(s) + b(s) * sum p x(s')` (or `1 + ...` when `unit`), read from `x`.
    fn apply(&self, x: &[f64], s: usize, unit: bool) -> f64 {
        let mut acc = 0.0;
        for j in self.row_start[s]..self.row_start[s + 1] {
            acc += self.prob[j] * x[self.col[j] as usize];
        }
        (if unit { 1.0 } else { self.cost[s] }) + self.disc[s] * acc
    }
}

/// Builds the chain of `policy` over the `active` states.
pub(crate) fn build_chain(
    ctx: &Ctx<'_>,
    policy: &[u32],
    active: &[bool],
) -> Result<Chain, SolveError> {
    chain_of(ctx, policy, active, true)
}

/// The chain's structure only (successors, discounts, missing choices; no probabilities or
/// costs): what [`improper_states`] needs, in less memory.
pub(crate) fn build_structure(
    ctx: &Ctx<'_>,
    policy: &[u32],
    active: &[bool],
) -> Result<Chain, SolveError> {
    chain_of(ctx, policy, active, false)
}

fn chain_of(
    ctx: &Ctx<'_>,
    policy: &[u32],
    active: &[bool],
    numbers: bool,
) -> Result<Chain, SolveError> {
    let mut chain = Chain {
        row_start: Vec::with_capacity(ctx.n + 1),
        col: Vec::new(),
        prob: Vec::new(),
        cost: Vec::with_capacity(ctx.n),
        disc: Vec::with_capacity(ctx.n),
        missing: Vec::new(),
    };
    chain.row_start.push(0);
    // Blocks are built in parallel a group at a time and appended in order, so that the
    // result does not depend on the thread count and at most one group of blocks is held
    // beside the chain.
    let group = rayon::current_num_threads().max(1);
    let blocks = ctx.blocks();
    let mut b0 = 0;
    while b0 < blocks {
        let b1 = (b0 + group).min(blocks);
        let built: Vec<Result<ChainBlock, SolveError>> = (b0..b1)
            .into_par_iter()
            .map_init(Vec::new, |buf, b| {
                chain_block(ctx, policy, active, numbers, buf, b)
            })
            .collect();
        for block in built {
            let block = block?;
            for &len in &block.lens {
                let end = chain.row_start[chain.row_start.len() - 1] + len as usize;
                chain.row_start.push(end);
            }
            chain.col.extend_from_slice(&block.col);
            chain.prob.extend_from_slice(&block.prob);
            chain.cost.extend_from_slice(&block.cost);
            chain.disc.extend_from_slice(&block.disc);
            chain.missing.extend_from_slice(&block.missing);
        }
        b0 = b1;
    }
    chain.col.shrink_to_fit();
    chain.prob.shrink_to_fit();
    Ok(chain)
}

/// The rows of block `b` of the chain of `policy`.
fn chain_block(
    ctx: &Ctx<'_>,
    policy: &[u32],
    active: &[bool],
    numbers: bool,
    buf: &mut Vec<(usize, f64)>,
    b: usize,
) -> Result<ChainBlock, SolveError> {
    let bs = ctx.block_size;
    let first = b * bs;
    let last = (first + bs).min(ctx.n);
    let mut out = ChainBlock {
        lens: vec![0; last - first],
        col: Vec::new(),
        prob: Vec::new(),
        cost: if numbers {
            vec![0.0; last - first]
        } else {
            Vec::new()
        },
        disc: vec![0.0; last - first],
        missing: Vec::new(),
    };
    for s in first..last {
        if !active[s] {
            continue;
        }
        let c = policy[s];
        let step = if c == NO_CHOICE {
            None
        } else {
            ctx.successors_within(s, c, buf, |t| active[t] || ctx.model.terminal(t).is_some())?
        };
        let Some(step) = step else {
            out.missing.push(s as u32);
            continue;
        };
        let i = s - first;
        if numbers {
            out.cost[i] = step.cost;
        }
        out.disc[i] = step.discount;
        for &(t, p) in buf.iter() {
            if p != 0.0 {
                out.col.push(t as u32);
                if numbers {
                    out.prob.push(p);
                }
                out.lens[i] += 1;
            }
        }
    }
    out.col.shrink_to_fit();
    out.prob.shrink_to_fit();
    Ok(out)
}

/// The active states where the policy is improper: its value there is not a finite solution
/// of the chain, because the state can move (with positive probability) to an infeasible
/// state or to a state without a valid choice, or cannot reach a target or a discounted step.
/// Without improper states, `I - bP` over the active states is nonsingular.
pub(crate) fn improper_states(chain: &Chain, active: &[bool], is_target: &[bool]) -> Vec<bool> {
    let n = active.len();
    // The reverse edges among active states.
    let mut rev_start = vec![0usize; n + 1];
    for s in 0..n {
        for &t in &chain.col[chain.row_start[s]..chain.row_start[s + 1]] {
            if active[t as usize] {
                rev_start[t as usize + 1] += 1;
            }
        }
    }
    for i in 0..n {
        rev_start[i + 1] += rev_start[i];
    }
    let mut cursor = rev_start.clone();
    let mut rev = vec![0u32; rev_start[n]];
    for s in 0..n {
        for &t in &chain.col[chain.row_start[s]..chain.row_start[s + 1]] {
            if active[t as usize] {
                rev[cursor[t as usize]] = s as u32;
                cursor[t as usize] += 1;
            }
        }
    }
    let backward = |seen: &mut Vec<bool>, queue: &mut Vec<u32>, blocked: &[bool]| {
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head] as usize;
            head += 1;
            for &s in &rev[rev_start[t]..rev_start[t + 1]] {
                let s = s as usize;
                if !seen[s] && !blocked[s] {
                    seen[s] = true;
                    queue.push(s as u32);
                }
            }
        }
    };
    // States that can move to a bad state: a missing choice or an infeasible successor.
    let mut bad = vec![false; n];
    let mut queue: Vec<u32> = Vec::new();
    for &s in &chain.missing {
        bad[s as usize] = true;
        queue.push(s);
    }
    for s in 0..n {
        if active[s] && !bad[s] {
            let row = &chain.col[chain.row_start[s]..chain.row_start[s + 1]];
            if row
                .iter()
                .any(|&t| !active[t as usize] && !is_target[t as usize])
            {
                bad[s] = true;
                queue.push(s as u32);
            }
        }
    }
    let none = vec![false; n];
    backward(&mut bad, &mut queue, &none);
    // States that reach a target or a discounted step without passing a bad state.
    let mut reach = vec![false; n];
    queue.clear();
    for s in 0..n {
        if active[s] && !bad[s] {
            let row = &chain.col[chain.row_start[s]..chain.row_start[s + 1]];
            if chain.disc[s] < 1.0 || row.iter().any(|&t| is_target[t as usize]) {
                reach[s] = true;
                queue.push(s as u32);
            }
        }
    }
    backward(&mut reach, &mut queue, &bad);
    (0..n).map(|s| active[s] && !reach[s]).collect()
}

/// Repairs the greedy policy of final values where it is improper, which it can only be
/// through a loop of steps that cost nothing whose choice ties with one that leaves (a free
/// `idle` beside a `drop` of equal value: the lowest index wins the tie). At each improper
/// state it takes a choice whose value (from `values`) is within `tie * max(|q|, 1)` of the
/// best choice's `q` and that moves, with positive probability, to a target or a state
/// already proper or repaired: a backward search from the proper states, so each repaired
/// state moves closer to them with positive probability and the repaired policy is proper
/// wherever the search reached. The search takes the ready ties best value first (the
/// objective's way), so that of two tied choices that can both leave, a state takes the one
/// whose value is better rather than the one found first (in a flat region where every
/// choice is within the tie, the first found can drift away from the way out). States it
/// does not reach keep their choice. Returns how many states it repaired.
pub(crate) fn repair_improper(
    ctx: &Ctx<'_>,
    values: &[f64],
    policy: &mut [u32],
    active: &[bool],
    is_target: &[bool],
    tie: f64,
) -> Result<usize, SolveError> {
    let chain = build_structure(ctx, policy, active)?;
    let improper = improper_states(&chain, active, is_target);
    drop(chain);
    let mut good: Vec<bool> = (0..ctx.n)
        .map(|s| is_target[s] || active[s] && !improper[s])
        .collect();
    let bad: Vec<usize> = (0..ctx.n).filter(|&s| improper[s]).collect();
    drop(improper);
    // The near-ties of the improper states; for each improper successor, the ties that wait
    // for it; the ties that already move to a good state.
    let mut ties: Vec<(usize, u32)> = Vec::new();
    let mut waiting: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    // Ready ties keyed by their value, the better first (a max-heap of the objective's
    // order: the negated value when minimizing), then by index for a fixed order.
    let sign = match ctx.objective {
        Objective::Minimize => -1.0,
        Objective::Maximize => 1.0,
    };
    let mut key: Vec<f64> = Vec::new();
    let mut ready: BinaryHeap<(OrderedKey, Reverse<usize>)> = BinaryHeap::new();
    let mut buf = Vec::new();
    let obj = ctx.objective;
    let mut qs: Vec<(u32, f64)> = Vec::new();
    for &s in &bad {
        qs.clear();
        for c in 0..ctx.k as u32 {
            if let Some(q) = choice_value(ctx, values, s, c, &mut buf)? {
                qs.push((c, q));
            }
        }
        let Some(best) = qs
            .iter()
            .map(|e| e.1)
            .reduce(|a, b| if obj.better(b, a) { b } else { a })
        else {
            continue;
        };
        for &(c, q) in &qs {
            if (q - best).abs() > tie * best.abs().max(1.0) {
                continue;
            }
            // The successors as `choice_value` read them.
            ctx.successors_within(s, c, &mut buf, |t| values[t].is_finite())?;
            let tie_index = ties.len();
            ties.push((s, c));
            key.push(sign * q);
            let mut to_good = false;
            for &(t, _) in buf.iter().filter(|e| e.1 > 0.0 && e.0 != s) {
                if good[t] {
                    to_good = true;
                } else {
                    waiting.entry(t).or_default().push(tie_index);
                }
            }
            if to_good {
                ready.push((OrderedKey(key[tie_index]), Reverse(tie_index)));
            }
        }
    }
    let mut repaired = 0;
    while let Some((_, Reverse(i))) = ready.pop() {
        let (s, c) = ties[i];
        if good[s] {
            continue;
        }
        good[s] = true;
        policy[s] = c;
        repaired += 1;
        for j in waiting.remove(&s).unwrap_or_default() {
            ready.push((OrderedKey(key[j]), Reverse(j)));
        }
    }
    Ok(repaired)
}

/// A finite value ordered totally (`f64::total_cmp`), for the heap of ready ties.
#[derive(Clone, Copy, PartialEq)]
struct OrderedKey(f64);

impl Eq for OrderedKey {}

impl PartialOrd for OrderedKey {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OrderedKey {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Replaces the policy's choice by the attractor choice wherever the policy is improper and
/// returns the chain of the result, which is proper: an unchanged state keeps a path to a
/// target through unchanged states, and an attractor choice stays among feasible states and
/// moves closer to a target with positive probability.
pub(crate) fn make_proper(
    ctx: &Ctx<'_>,
    policy: &mut [u32],
    qual: &Qualitative,
    active: &[bool],
    is_target: &[bool],
) -> Result<Chain, SolveError> {
    let chain = build_chain(ctx, policy, active)?;
    let improper = improper_states(&chain, active, is_target);
    if !improper.iter().any(|&b| b) {
        return Ok(chain);
    }
    for (s, p) in policy.iter_mut().enumerate() {
        if improper[s] {
            *p = qual.attractor[s];
        }
    }
    let chain = build_chain(ctx, policy, active)?;
    if let Some(s) = improper_states(&chain, active, is_target)
        .iter()
        .position(|&b| b)
    {
        return Err(SolveError::Unsupported(format!(
            "internal error: the attractor policy is improper at {}",
            ctx.state(s)
        )));
    }
    Ok(chain)
}

/// How an evaluation ended.
pub(crate) struct Evaluation {
    /// Gauss-Seidel sweeps run (0 for a dense solve).
    pub sweeps: u64,
    /// The last sweep's residual (0 for a dense solve).
    pub residual: f64,
    /// Whether the residual reached the tolerance.
    pub converged: bool,
    /// A state where a dense solve's expected steps are out of range, so that its values
    /// cannot be trusted (a chain singular to working precision); the caller decides (policy
    /// iteration refuses them, interval iteration's certificate checks its bound anyway).
    pub untrusted: Option<usize>,
}

/// Evaluates a proper chain: writes its values at the active states of `values` (whose other
/// entries hold the fixed values, and whose active entries are the starting guess), and, when
/// `steps` is given, the expected number of steps before a target is reached or a discount
/// applies (`N = 1 + bPN`, 0 at fixed states). Dense LU when at most `exact_threshold` states
/// are active, else Gauss-Seidel sweeps to relative residual `tolerance`.
pub(crate) fn evaluate(
    ctx: &Ctx<'_>,
    chain: &Chain,
    active: &[bool],
    values: &mut [f64],
    steps: Option<&mut [f64]>,
    tolerance: f64,
) -> Result<Evaluation, SolveError> {
    let num_active = active.iter().filter(|&&a| a).count();
    if num_active <= ctx.opts.exact_threshold {
        let untrusted = dense(ctx, chain, active, values, steps)?;
        return Ok(Evaluation {
            sweeps: 0,
            residual: 0.0,
            converged: true,
            untrusted,
        });
    }
    let mut read = vec![0.0; ctx.n];
    let mut total = Evaluation {
        sweeps: 0,
        residual: 0.0,
        converged: true,
        untrusted: None,
    };
    let mut run = |x: &mut [f64], unit: bool| -> Result<(), SolveError> {
        let mut residual = f64::INFINITY;
        let mut sweeps = 0u64;
        while residual > tolerance && sweeps < ctx.opts.max_iterations && !ctx.stopped() {
            residual = chain_sweep(
                ctx,
                chain,
                x,
                &mut read,
                unit,
                sweeps.is_multiple_of(2),
                sweeps + 1,
            )?;
            sweeps += 1;
            ctx.report(crate::Phase::PolicyEvaluation, sweeps, residual);
        }
        total.sweeps += sweeps;
        total.residual = total.residual.max(residual);
        total.converged &= residual <= tolerance;
        Ok(())
    };
    run(values, false)?;
    if let Some(steps) = steps {
        run(steps, true)?;
    }
    Ok(total)
}

/// One Gauss-Seidel sweep of a chain (blocks in parallel, snapshot between blocks).
fn chain_sweep(
    ctx: &Ctx<'_>,
    chain: &Chain,
    x: &mut [f64],
    read: &mut [f64],
    unit: bool,
    forward: bool,
    sweeps: u64,
) -> Result<f64, SolveError> {
    let bs = ctx.block_size;
    read.par_chunks_mut(bs)
        .zip(x.par_chunks(bs))
        .for_each(|(r, v)| r.copy_from_slice(v));
    let read: &[f64] = read;
    let results: Vec<Result<f64, SolveError>> = x
        .par_chunks_mut(bs)
        .enumerate()
        .map(|(b, vals)| {
            let first = b * bs;
            let len = vals.len();
            let mut residual = 0.0f64;
            for step in 0..len {
                let i = if forward { step } else { len - 1 - step };
                let s = first + i;
                let (a, e) = (chain.row_start[s], chain.row_start[s + 1]);
                if a == e {
                    continue;
                }
                let mut acc = 0.0;
                for j in a..e {
                    let t = chain.col[j] as usize;
                    let v = if t.wrapping_sub(first) < len {
                        vals[t - first]
                    } else {
                        read[t]
                    };
                    acc += chain.prob[j] * v;
                }
                let new = (if unit { 1.0 } else { chain.cost[s] }) + chain.disc[s] * acc;
                check_value(ctx, s, new, sweeps)?;
                residual = residual.max(relative_change(new, vals[i]));
                vals[i] = new;
            }
            Ok(residual)
        })
        .collect();
    let mut residual = 0.0f64;
    for r in results {
        residual = residual.max(r?);
    }
    Ok(residual)
}

/// The most expected steps to a target that a dense evaluation trusts (about where `I - bP`
/// becomes singular to double precision).
const MAX_DENSE_STEPS: f64 = 1e10;

/// Dense LU evaluation of `(I - bP) v = g + b P_fixed v_fixed` over the active states, with
/// the expected steps `N = 1 + bPN` beside it (kept where `steps` is given). Returns a state
/// whose expected steps are out of range, if any (see [`Evaluation::untrusted`]).
fn dense(
    ctx: &Ctx<'_>,
    chain: &Chain,
    active: &[bool],
    values: &mut [f64],
    steps: Option<&mut [f64]>,
) -> Result<Option<usize>, SolveError> {
    let vars: Vec<usize> = (0..ctx.n).filter(|&s| active[s]).collect();
    if vars.is_empty() {
        return Ok(None);
    }
    let mut index = vec![u32::MAX; ctx.n];
    for (i, &s) in vars.iter().enumerate() {
        index[s] = i as u32;
    }
    let nv = vars.len();
    let cols = 2;
    let mut a = DMatrix::<f64>::identity(nv, nv);
    let mut b = DMatrix::<f64>::zeros(nv, cols);
    for (i, &s) in vars.iter().enumerate() {
        let beta = chain.disc[s];
        let mut rhs = chain.cost[s];
        for j in chain.row_start[s]..chain.row_start[s + 1] {
            let t = chain.col[j] as usize;
            let p = chain.prob[j];
            if index[t] != u32::MAX {
                a[(i, index[t] as usize)] -= beta * p;
            } else {
                rhs += beta * p * values[t];
            }
        }
        b[(i, 0)] = rhs;
        b[(i, 1)] = 1.0;
    }
    let x = a.lu().solve(&b).ok_or_else(|| {
        SolveError::Unsupported(format!(
            "policy evaluation failed: the linear system of the policy is singular \
             (the policy does not reach a target from {} or a state near it)",
            ctx.state(vars[0])
        ))
    })?;
    for (i, &s) in vars.iter().enumerate() {
        let v = x[(i, 0)];
        if !v.is_finite() || v.abs() > VALUE_LIMIT {
            return Err(diverged(ctx, s, v, 0));
        }
    }
    for (i, &s) in vars.iter().enumerate() {
        values[s] = x[(i, 0)];
    }
    if let Some(steps) = steps {
        for (i, &s) in vars.iter().enumerate() {
            steps[s] = x[(i, 1)];
        }
    }
    // The expected steps to a target (column 1) are at least 1; where a proper policy takes
    // so many that `I - bP` is singular to working precision, LU with pivoting returns values
    // of the wrong sign or size without failing (values of -1.6e13 for a model whose values
    // are about 54, the steps as wild).
    let wild = |n: f64| !(0.5..=MAX_DENSE_STEPS).contains(&n);
    Ok((0..nv).find(|&i| wild(x[(i, 1)])).map(|i| vars[i]))
}

/// The refusal of values from a dense solve that [`Evaluation::untrusted`] names.
pub(crate) fn untrusted_values(ctx: &Ctx<'_>, s: usize) -> SolveError {
    SolveError::Unsupported(format!(
        "policy evaluation failed: the linear system of the policy is too close to singular \
         for its values to be trusted (at {}, a policy that reaches a target, or leaks through \
         a discount, only after astronomically many steps: a discount within about 1e-10 of \
         1 a step does this too, and then a coarser time step `dt` helps); use --method \
         value_iteration",
        ctx.state(s)
    ))
}

/// Turns the (approximate) values `v` of a proper chain and its expected step counts `steps`
/// into a certified bound: an upper bound `U = v + eta * steps` with `T_pi U <= U` when
/// `upper`, else a lower bound `L = v - eta * steps` with `T_pi L >= L`.
///
/// Why it works: with the Bellman residuals `rv = v - T_pi v` and `rN = N - (1 + bPN)`,
/// `U - T_pi U = rv + eta * (1 + rN)`, which is >= 0 once `eta >= max(-rv) / (1 + rN)`; the
/// choice of `eta` doubles that and adds rounding slack, and the inequality is then checked in
/// floating point at every active state (growing `eta` tenfold on failure). Since the chain is
/// proper, `T_pi U <= U` gives `V_pi <= U`, and for minimization `V* <= V_pi`; by monotonicity
/// `T U <= T_pi U <= U`, so `U` is a super-solution. Mirror for the lower bound.
pub(crate) fn certify(
    ctx: &Ctx<'_>,
    chain: &Chain,
    active: &[bool],
    v: &[f64],
    steps: &[f64],
    upper: bool,
) -> Result<Vec<f64>, SolveError> {
    let sigma = if upper { 1.0 } else { -1.0 };
    let mut eta = 0.0f64;
    let mut scale = 1.0f64;
    for s in (0..ctx.n).filter(|&s| active[s]) {
        let rv = v[s] - chain.apply(v, s, false);
        let rn = steps[s] - chain.apply(steps, s, true);
        if 1.0 + rn < 0.5 || !rv.is_finite() {
            return Err(SolveError::Unsupported(format!(
                "interval iteration could not certify a bound: the policy evaluation at {} \
                 is not accurate enough (try a smaller tolerance)",
                ctx.state(s)
            )));
        }
        eta = eta.max((-sigma * rv).max(0.0) / (1.0 + rn));
        scale = scale.max(v[s].abs());
    }
    eta = 2.0 * eta + 16.0 * f64::EPSILON * scale;
    for _ in 0..12 {
        let mut bound = v.to_vec();
        for s in (0..ctx.n).filter(|&s| active[s]) {
            bound[s] = v[s] + sigma * eta * steps[s];
        }
        let ok = (0..ctx.n)
            .filter(|&s| active[s])
            .all(|s| sigma * (bound[s] - chain.apply(&bound, s, false)) >= 0.0);
        if ok && bound.iter().all(|b| !b.is_nan()) {
            return Ok(bound);
        }
        eta *= 10.0;
    }
    Err(SolveError::Unsupported(
        "interval iteration could not certify a bound from the policy's values \
         (rounding errors are too large for this model)"
            .into(),
    ))
}

/// One greedy improvement of `policy` with respect to `values` at the active states: a
/// state switches only when another choice is better than its current one by more than
/// `tie * max(|q_old|, 1)`; among the best choices the lowest index wins. Returns how many
/// states switched and the relative Bellman residual `max |T v - v| / max(|T v|, 1)`.
pub(crate) fn improve(
    ctx: &Ctx<'_>,
    values: &[f64],
    policy: &mut [u32],
    active: &[bool],
    tie: f64,
) -> Result<(usize, f64), SolveError> {
    let bs = ctx.block_size;
    let obj = ctx.objective;
    let results: Vec<Result<(usize, f64), SolveError>> = policy
        .par_chunks_mut(bs)
        .enumerate()
        .map_init(Vec::new, |buf, (b, pol)| {
            let first = b * bs;
            let mut changed = 0usize;
            let mut residual = 0.0f64;
            for (i, p) in pol.iter_mut().enumerate() {
                let s = first + i;
                if !active[s] {
                    continue;
                }
                let old = *p;
                let mut best = (NO_CHOICE, obj.infeasible());
                let mut q_old = None;
                for c in 0..ctx.k as u32 {
                    let Some(q) = choice_value(ctx, values, s, c, buf)? else {
                        continue;
                    };
                    if best.0 == NO_CHOICE || obj.better(q, best.1) {
                        best = (c, q);
                    }
                    if c == old {
                        q_old = Some(q);
                    }
                }
                let keep = q_old.is_some_and(|qo| {
                    !(obj.better(best.1, qo) && (best.1 - qo).abs() > tie * qo.abs().max(1.0))
                });
                if !keep && best.0 != NO_CHOICE {
                    *p = best.0;
                    changed += 1;
                }
                residual = residual.max(relative_change(best.1, values[s]));
            }
            Ok((changed, residual))
        })
        .collect();
    let mut changed = 0;
    let mut residual = 0.0f64;
    for r in results {
        let (c, res) = r?;
        changed += c;
        residual = residual.max(res);
    }
    Ok((changed, residual))
}

/// The value `cost + discount * sum p V(t)` of choice `c` at `s`, reading only the successors
/// whose value is finite (renormalized where the choice is interpolated); `None` where the
/// choice is not allowed there or reaches no finite value. A NaN is an error naming the
/// choice and the state.
pub(crate) fn choice_value(
    ctx: &Ctx<'_>,
    values: &[f64],
    s: usize,
    c: u32,
    buf: &mut Vec<(usize, f64)>,
) -> Result<Option<f64>, SolveError> {
    let Some(step) = ctx.successors_within(s, c, buf, |t| values[t].is_finite())? else {
        return Ok(None);
    };
    let mut acc = 0.0;
    for &(t, p) in buf.iter().filter(|e| e.1 != 0.0) {
        acc += p * values[t];
    }
    let q = step.cost + step.discount * acc;
    if q.is_nan() {
        return Err(SolveError::NotANumber {
            state: s,
            message: format!(
                "the model computed NaN (not a number) for choice `{}` at {}",
                ctx.choice(c),
                ctx.state(s)
            ),
        });
    }
    Ok(Some(q))
}
