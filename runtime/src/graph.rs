//! The model scan and the qualitative pre-pass.
//!
//! Input: a model (through [`Ctx`]). Output: [`Stats`] (extreme costs, discounts and terminal
//! values, checked against the [`crate::Model`] contract), optionally a compact successor
//! [`Graph`] (CSR arrays of `u32`/`usize`, with its reverse), and the [`Qualitative`] sets.
//!
//! Invariants: pairs are numbered state by state, choices in increasing order, so the graph is
//! the same for every thread count; successor lists hold each successor once and leave out
//! zero-probability ones; a target has no pairs.

use rayon::prelude::*;

use crate::model::{NO_CHOICE, Step};
use crate::solve::{Ctx, SolveError};

/// Slack allowed on the sum of a step's probabilities.
const PROBABILITY_SLACK: f64 = 1e-6;

/// Facts gathered by one pass over every (state, choice) pair.
#[derive(Clone, Debug)]
pub(crate) struct Stats {
    /// Number of target states.
    pub targets: usize,
    /// Smallest and largest terminal value (`+inf`, `-inf` when there is no target).
    pub terminal_min: f64,
    /// Largest terminal value.
    pub terminal_max: f64,
    /// Smallest and largest step cost (`+inf`, `-inf` when no pair is allowed).
    pub cost_min: f64,
    /// Largest step cost.
    pub cost_max: f64,
    /// Largest discount of an allowed step (0 when none is allowed).
    pub discount_max: f64,
    /// Whether some allowed step has a discount below 1.
    pub any_discounted: bool,
    /// Whether state `s` is a target.
    pub is_target: Vec<bool>,
    /// The terminal value of each target (0 elsewhere).
    pub terminal: Vec<f64>,
}

impl Stats {
    /// Whether some allowed step is undiscounted.
    pub fn any_undiscounted(&self) -> bool {
        self.discount_max >= 1.0
    }
}

/// The successor graph over all allowed pairs, with its reverse.
#[derive(Default)]
pub(crate) struct Graph {
    /// Pairs of state `s` are `state_pairs[s]..state_pairs[s + 1]`.
    pub state_pairs: Vec<usize>,
    /// The choice of each pair.
    pub pair_choice: Vec<u32>,
    /// Whether each pair's discount is below 1.
    pub pair_leaks: Vec<bool>,
    /// The state of each pair.
    pub pair_state: Vec<u32>,
    /// Successors of pair `p` are `succ[pair_succ[p]..pair_succ[p + 1]]`.
    pub pair_succ: Vec<usize>,
    /// Successor states.
    pub succ: Vec<u32>,
    /// Pairs having `t` as successor are `rev_pairs[rev_start[t]..rev_start[t + 1]]`.
    pub rev_start: Vec<usize>,
    /// Reverse edges (pair ids).
    pub rev_pairs: Vec<u32>,
}

/// The result of the qualitative pre-pass.
pub(crate) struct Qualitative {
    /// Whether a state is feasible (targets included).
    pub feasible: Vec<bool>,
    /// At a feasible non-target state, a choice whose successors are all feasible and that
    /// moves closer to a target (or leaks) with positive probability; a policy made of these
    /// choices reaches a target (or leaks) with probability 1.
    pub attractor: Vec<u32>,
    /// Number of infeasible states.
    pub infeasible: usize,
}

/// What one block of states contributes to the scan.
struct BlockScan {
    stats: Stats,
    pairs_per_state: Vec<u32>,
    pair_choice: Vec<u32>,
    pair_leaks: Vec<bool>,
    succ_per_pair: Vec<u32>,
    succ: Vec<u32>,
}

fn empty_stats() -> Stats {
    Stats {
        targets: 0,
        terminal_min: f64::INFINITY,
        terminal_max: f64::NEG_INFINITY,
        cost_min: f64::INFINITY,
        cost_max: f64::NEG_INFINITY,
        discount_max: 0.0,
        any_discounted: false,
        is_target: Vec::new(),
        terminal: Vec::new(),
    }
}

fn invalid(ctx: &Ctx<'_>, s: usize, c: Option<u32>, what: String) -> SolveError {
    let at = match c {
        Some(c) => format!("choice `{}` at {}", ctx.choice(c), ctx.state(s)),
        None => ctx.state(s),
    };
    SolveError::InvalidModel {
        state: s,
        choice: c,
        message: format!("{at}: {what}"),
    }
}

/// Checks one allowed step against the contract.
fn check_step(
    ctx: &Ctx<'_>,
    s: usize,
    c: u32,
    step: Step,
    out: &[(usize, f64)],
) -> Result<(), SolveError> {
    if !step.cost.is_finite() {
        return Err(invalid(
            ctx,
            s,
            Some(c),
            format!("the cost is {}", step.cost),
        ));
    }
    if !(0.0..=1.0).contains(&step.discount) {
        return Err(invalid(
            ctx,
            s,
            Some(c),
            format!("the discount {} is outside [0, 1]", step.discount),
        ));
    }
    if out.is_empty() {
        return Err(invalid(ctx, s, Some(c), "the step has no successor".into()));
    }
    let mut sum = 0.0;
    for &(t, p) in out {
        if t >= ctx.n {
            return Err(invalid(
                ctx,
                s,
                Some(c),
                format!("successor index {t} is not a state (there are {})", ctx.n),
            ));
        }
        if !(p >= 0.0 && p.is_finite()) {
            return Err(invalid(
                ctx,
                s,
                Some(c),
                format!(
                    "the probability {p} of moving to {} is not in [0, 1]",
                    ctx.state(t)
                ),
            ));
        }
        sum += p;
    }
    if (sum - 1.0).abs() > PROBABILITY_SLACK {
        return Err(invalid(
            ctx,
            s,
            Some(c),
            format!("the successor probabilities sum to {}, not 1", short(sum)),
        ));
    }
    Ok(())
}

/// A number with at most 9 decimals, trailing zeros removed (`0.8999999999999999` is `0.9`).
fn short(x: f64) -> String {
    let s = format!("{x:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn scan_block(
    ctx: &Ctx<'_>,
    buf: &mut Vec<(usize, f64)>,
    b: usize,
    build: bool,
) -> Result<BlockScan, SolveError> {
    let first = b * ctx.block_size;
    let last = (first + ctx.block_size).min(ctx.n);
    let mut st = empty_stats();
    st.is_target = vec![false; last - first];
    st.terminal = vec![0.0; last - first];
    let mut scan = BlockScan {
        stats: empty_stats(),
        pairs_per_state: Vec::new(),
        pair_choice: Vec::new(),
        pair_leaks: Vec::new(),
        succ_per_pair: Vec::new(),
        succ: Vec::new(),
    };
    if build {
        scan.pairs_per_state = vec![0; last - first];
    }
    let mut targets_here: Vec<u32> = Vec::new();
    for s in first..last {
        if let Some(t) = ctx.model.terminal(s) {
            if !t.is_finite() {
                return Err(invalid(ctx, s, None, format!("the terminal value is {t}")));
            }
            st.targets += 1;
            st.terminal_min = st.terminal_min.min(t);
            st.terminal_max = st.terminal_max.max(t);
            st.is_target[s - first] = true;
            st.terminal[s - first] = t;
            continue;
        }
        for c in 0..ctx.k as u32 {
            let Some(step) = ctx.model.successors(s, c, buf)? else {
                continue;
            };
            check_step(ctx, s, c, step, buf)?;
            st.cost_min = st.cost_min.min(step.cost);
            st.cost_max = st.cost_max.max(step.cost);
            st.discount_max = st.discount_max.max(step.discount);
            st.any_discounted |= step.discount < 1.0;
            if build {
                scan.pairs_per_state[s - first] += 1;
                scan.pair_choice.push(c);
                scan.pair_leaks.push(step.discount < 1.0);
                targets_here.clear();
                targets_here.extend(buf.iter().filter(|e| e.1 > 0.0).map(|e| e.0 as u32));
                targets_here.sort_unstable();
                targets_here.dedup();
                scan.succ_per_pair.push(targets_here.len() as u32);
                scan.succ.extend_from_slice(&targets_here);
            }
        }
    }
    scan.stats = st;
    Ok(scan)
}

/// One pass over every pair: gathers [`Stats`], checks the contract, and builds the [`Graph`]
/// when `build` is true (else the graph is empty).
pub(crate) fn scan(ctx: &Ctx<'_>, build: bool) -> Result<(Stats, Graph), SolveError> {
    let blocks: Vec<Result<BlockScan, SolveError>> = (0..ctx.blocks())
        .into_par_iter()
        .map_init(Vec::new, |buf, b| scan_block(ctx, buf, b, build))
        .collect();
    let mut stats = empty_stats();
    stats.is_target = Vec::with_capacity(ctx.n);
    stats.terminal = Vec::with_capacity(ctx.n);
    let mut parts = Vec::with_capacity(blocks.len());
    for block in blocks {
        let mut block = block?;
        let bs = &mut block.stats;
        stats.targets += bs.targets;
        stats.terminal_min = stats.terminal_min.min(bs.terminal_min);
        stats.terminal_max = stats.terminal_max.max(bs.terminal_max);
        stats.cost_min = stats.cost_min.min(bs.cost_min);
        stats.cost_max = stats.cost_max.max(bs.cost_max);
        stats.discount_max = stats.discount_max.max(bs.discount_max);
        stats.any_discounted |= bs.any_discounted;
        stats.is_target.append(&mut bs.is_target);
        stats.terminal.append(&mut bs.terminal);
        parts.push(block);
    }
    if !build {
        return Ok((stats, Graph::default()));
    }
    let num_pairs: usize = parts.iter().map(|p| p.pair_choice.len()).sum();
    let num_succ: usize = parts.iter().map(|p| p.succ.len()).sum();
    let mut g = Graph {
        state_pairs: Vec::with_capacity(ctx.n + 1),
        pair_choice: Vec::with_capacity(num_pairs),
        pair_leaks: Vec::with_capacity(num_pairs),
        pair_state: Vec::with_capacity(num_pairs),
        pair_succ: Vec::with_capacity(num_pairs + 1),
        succ: Vec::with_capacity(num_succ),
        rev_start: Vec::new(),
        rev_pairs: Vec::new(),
    };
    g.state_pairs.push(0);
    g.pair_succ.push(0);
    let mut s = 0u32;
    for part in parts {
        for &count in &part.pairs_per_state {
            let end = g.state_pairs[g.state_pairs.len() - 1] + count as usize;
            g.state_pairs.push(end);
            g.pair_state.extend(std::iter::repeat_n(s, count as usize));
            s += 1;
        }
        for &count in &part.succ_per_pair {
            let end = g.pair_succ[g.pair_succ.len() - 1] + count as usize;
            g.pair_succ.push(end);
        }
        g.pair_choice.extend_from_slice(&part.pair_choice);
        g.pair_leaks.extend_from_slice(&part.pair_leaks);
        g.succ.extend_from_slice(&part.succ);
    }
    // The reverse graph: count in-degrees, prefix-sum, then fill.
    let mut rev_start = vec![0usize; ctx.n + 1];
    for &t in &g.succ {
        rev_start[t as usize + 1] += 1;
    }
    for i in 0..ctx.n {
        rev_start[i + 1] += rev_start[i];
    }
    let mut cursor = rev_start.clone();
    let mut rev_pairs = vec![0u32; g.succ.len()];
    for p in 0..num_pairs {
        for &t in &g.succ[g.pair_succ[p]..g.pair_succ[p + 1]] {
            rev_pairs[cursor[t as usize]] = p as u32;
            cursor[t as usize] += 1;
        }
    }
    g.rev_start = rev_start;
    g.rev_pairs = rev_pairs;
    Ok((stats, g))
}

/// The "Prob1E" fixpoint: the states from which some policy reaches a target with
/// probability 1, where a discounted pair counts as reaching a (virtual) target with
/// probability `1 - discount`.
///
/// `u` starts as all states (greatest fixpoint); each round computes the least fixpoint `r`
/// of `targets ∪ {s ∈ u : some pair of s has all successors in u and (leaks or has a
/// successor in r)}` by a backward search, and replaces `u` by `r` until they are equal. The
/// pair through which the last round first reached a state is its attractor choice.
pub(crate) fn prob1e(g: &Graph, is_target: &[bool]) -> Qualitative {
    let n = is_target.len();
    let num_pairs = g.pair_choice.len();
    let mut u = vec![true; n];
    let mut u_count = n;
    let mut good = vec![false; num_pairs];
    let mut attractor = vec![NO_CHOICE; n];
    let mut queue: Vec<u32> = Vec::with_capacity(n);
    loop {
        good.par_iter_mut().enumerate().for_each(|(p, ok)| {
            *ok = g.succ[g.pair_succ[p]..g.pair_succ[p + 1]]
                .iter()
                .all(|&t| u[t as usize]);
        });
        let mut r = vec![false; n];
        attractor.fill(NO_CHOICE);
        queue.clear();
        for s in 0..n {
            if is_target[s] {
                r[s] = true;
                queue.push(s as u32);
            } else if u[s] {
                let leaking =
                    (g.state_pairs[s]..g.state_pairs[s + 1]).find(|&p| good[p] && g.pair_leaks[p]);
                if let Some(p) = leaking {
                    r[s] = true;
                    attractor[s] = g.pair_choice[p];
                    queue.push(s as u32);
                }
            }
        }
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head] as usize;
            head += 1;
            for &p in &g.rev_pairs[g.rev_start[t]..g.rev_start[t + 1]] {
                let p = p as usize;
                let s = g.pair_state[p] as usize;
                if u[s] && !r[s] && good[p] {
                    r[s] = true;
                    attractor[s] = g.pair_choice[p];
                    queue.push(s as u32);
                }
            }
        }
        let r_count = queue.len();
        u = r;
        if r_count == u_count {
            break;
        }
        u_count = r_count;
    }
    Qualitative {
        infeasible: n - u_count,
        feasible: u,
        attractor,
    }
}
