//! The model scan and the qualitative pre-pass.
//!
//! Input: a model (through [`Ctx`]). Output: [`Stats`] (extreme costs, discounts and terminal
//! values, checked against the [`crate::Model`] contract), optionally the reverse state
//! [`Graph`] (which states can move to which, as `u32` CSR arrays), and the [`Qualitative`]
//! sets.
//!
//! Memory: the graph keeps only predecessor *states*, each once (a few `u32` per state); the
//! (state, choice) pairs are not stored but enumerated again through the model when the
//! pre-pass needs them, and the forward successor lists are listed a group of blocks at a
//! time, twice (to count, then to fill), never held whole; so the pre-pass of a matrix-free
//! model stays small (the slip grid of 10^6 states and 1.2 * 10^7 transitions: about 20 MiB
//! for the graph, 21 bytes per state at the scan's peak). Value iteration needs only the
//! feasible set, and where [`every_state_reaches`] finds in a few sweeps that every state
//! reaches a target it builds no graph at all.
//!
//! Invariants: the graph is the same for every thread count; it leaves out zero-probability
//! successors and self-loops (which never help to reach a target); a target has no pairs.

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
    /// The targets and their terminal values, in increasing state order (only targets are
    /// stored: a model of 10^6 states with one target keeps one entry, not 10^6); read
    /// them with [`Stats::terminal`].
    pub terminals: Vec<(u32, f64)>,
}

impl Stats {
    /// Whether some allowed step is undiscounted.
    pub fn any_undiscounted(&self) -> bool {
        self.discount_max >= 1.0
    }

    /// The terminal value of target `s` (0 where `s` is not a target).
    pub fn terminal(&self, s: usize) -> f64 {
        match self
            .terminals
            .binary_search_by_key(&(s as u32), |&(t, _)| t)
        {
            Ok(i) => self.terminals[i].1,
            Err(_) => 0.0,
        }
    }
}

/// The reverse state graph: which states have an allowed choice that can move to `t`.
#[derive(Default)]
pub(crate) struct Graph {
    /// Predecessors of `t` are `rev[rev_start[t]..rev_start[t + 1]]`.
    pub rev_start: Vec<u32>,
    /// Predecessor states, each once per successor, in increasing order.
    pub rev: Vec<u32>,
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

impl Qualitative {
    /// Every state feasible, with no attractor policy: the answer of [`prob1e`] where
    /// [`every_state_reaches`] holds, for a method that needs no attractor.
    pub fn all_feasible(n: usize) -> Self {
        Qualitative {
            feasible: vec![true; n],
            attractor: Vec::new(),
            infeasible: 0,
        }
    }
}

/// What one block of states contributes to the scan.
struct BlockScan {
    stats: Stats,
    /// Number of distinct successors (other than itself) of each state of the block.
    succ_per_state: Vec<u32>,
    /// Those successors, state by state.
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
        terminals: Vec::new(),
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
            format!("the cost is {}", crate::num::shortest(step.cost)),
        ));
    }
    if !(0.0..=1.0).contains(&step.discount) {
        return Err(invalid(
            ctx,
            s,
            Some(c),
            format!(
                "the discount {} is outside [0, 1]",
                crate::num::Precision::Readable.show(step.discount)
            ),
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
    let mut scan = BlockScan {
        stats: empty_stats(),
        succ_per_state: Vec::new(),
        succ: Vec::new(),
    };
    if build {
        scan.succ_per_state = vec![0; last - first];
    }
    let mut targets_here: Vec<u32> = Vec::new();
    for s in first..last {
        if let Some(t) = ctx.model.terminal(s) {
            if !t.is_finite() {
                return Err(invalid(
                    ctx,
                    s,
                    None,
                    format!("the terminal value is {}", crate::num::shortest(t)),
                ));
            }
            st.targets += 1;
            st.terminal_min = st.terminal_min.min(t);
            st.terminal_max = st.terminal_max.max(t);
            st.is_target[s - first] = true;
            st.terminals.push((s as u32, t));
            continue;
        }
        targets_here.clear();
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
                targets_here.extend(
                    buf.iter()
                        .filter(|e| e.1 > 0.0 && e.0 != s)
                        .map(|e| e.0 as u32),
                );
            }
        }
        if build {
            targets_here.sort_unstable();
            targets_here.dedup();
            scan.succ_per_state[s - first] = targets_here.len() as u32;
            scan.succ.extend_from_slice(&targets_here);
        }
    }
    // The blocks are all held until the reverse graph is filled: no slack from growing.
    scan.succ.shrink_to_fit();
    scan.stats = st;
    Ok(scan)
}

/// One pass over every pair: gathers [`Stats`], checks the contract, and builds the [`Graph`]
/// when `build` is true (else the graph is empty).
///
/// Memory: the blocks are scanned a group at a time (a few per thread), and a group's
/// successor lists are dropped once counted, so that the forward lists are never held whole.
/// Building the graph takes a second pass that lists each group's successors again and files
/// them into the reverse graph: about 20 bytes per state at the peak (the reverse graph) where
/// holding the forward lists beside it took about 40.
pub(crate) fn scan(ctx: &Ctx<'_>, build: bool) -> Result<(Stats, Graph), SolveError> {
    let blocks = ctx.blocks();
    let group = 4 * rayon::current_num_threads().max(1);
    let groups: Vec<(usize, usize)> = (0..blocks)
        .step_by(group)
        .map(|b0| (b0, (b0 + group).min(blocks)))
        .collect();
    let scan_group = |(b0, b1): (usize, usize), build: bool| {
        (b0..b1)
            .into_par_iter()
            .map_init(Vec::new, |buf, b| scan_block(ctx, buf, b, build))
            .collect::<Vec<Result<BlockScan, SolveError>>>()
    };
    let mut stats = empty_stats();
    stats.is_target = Vec::with_capacity(ctx.n);
    // `rev_start[t + 1]` counts the predecessors of `t` in the first pass.
    let mut rev_start = if build {
        vec![0u32; ctx.n + 1]
    } else {
        Vec::new()
    };
    let mut edges = 0usize;
    for &g in &groups {
        for block in scan_group(g, build) {
            let mut block = block?;
            merge_stats(&mut stats, &mut block.stats);
            edges += block.succ.len();
            for &t in &block.succ {
                rev_start[t as usize + 1] += 1;
            }
        }
    }
    if !build {
        return Ok((stats, Graph::default()));
    }
    if edges >= u32::MAX as usize {
        return Err(SolveError::Unsupported(format!(
            "the model has {edges} distinct transitions; the pre-pass supports fewer than {}",
            u32::MAX
        )));
    }
    // Prefix-sum the counts into the end of each state's list, then fill from the last group,
    // block and state backwards, moving each end down to the list's start: each list comes
    // out in increasing order, and no cursor array is needed.
    for i in 0..ctx.n {
        rev_start[i + 1] += rev_start[i];
    }
    rev_start.copy_within(1.., 0);
    let mut rev = vec![0u32; edges];
    let mut s = ctx.n as u32;
    for &g in groups.iter().rev() {
        // The first pass scanned the same pairs without an error.
        let mut parts = scan_group(g, true)
            .into_iter()
            .collect::<Result<Vec<_>, _>>()?;
        while let Some(part) = parts.pop() {
            let mut at = part.succ.len();
            for &count in part.succ_per_state.iter().rev() {
                s -= 1;
                let from = at - count as usize;
                for &t in part.succ[from..at].iter().rev() {
                    rev_start[t as usize] -= 1;
                    rev[rev_start[t as usize] as usize] = s;
                }
                at = from;
            }
        }
    }
    Ok((stats, Graph { rev_start, rev }))
}

/// Adds a block's stats to the model's (the blocks come in state order).
fn merge_stats(stats: &mut Stats, bs: &mut Stats) {
    stats.targets += bs.targets;
    stats.terminal_min = stats.terminal_min.min(bs.terminal_min);
    stats.terminal_max = stats.terminal_max.max(bs.terminal_max);
    stats.cost_min = stats.cost_min.min(bs.cost_min);
    stats.cost_max = stats.cost_max.max(bs.cost_max);
    stats.discount_max = stats.discount_max.max(bs.discount_max);
    stats.any_discounted |= bs.any_discounted;
    stats.is_target.append(&mut bs.is_target);
    stats.terminals.append(&mut bs.terminals);
}

/// The successors of choice `c` of `s` that stay within `u`: `Ok(Some(step))` with them in
/// `buf` when the choice is allowed and its positive successors are all in `u` — for a
/// renormalized choice, when some positive successor is in `u` (the others are then dropped,
/// [`crate::model::within_feasible`]).
fn step_within(
    ctx: &Ctx<'_>,
    buf: &mut Vec<(usize, f64)>,
    s: usize,
    c: u32,
    u: &[bool],
) -> Option<Step> {
    let Ok(Some(step)) = ctx.successors_within(s, c, buf, |t| u[t]) else {
        return None;
    };
    let stays = ctx.model.renormalized(c) || buf.iter().all(|e| e.1 <= 0.0 || u[e.0]);
    stays.then_some(step)
}

/// Whether choice `c` of `s` is allowed, stays within `u` ([`step_within`]), and leaks
/// (discount below 1) or can move into `r`. Self-loops count as staying in `u` (the caller
/// only asks about states of `u`).
fn pair_qualifies(
    ctx: &Ctx<'_>,
    buf: &mut Vec<(usize, f64)>,
    s: usize,
    c: u32,
    u: &[bool],
    r: Option<&[bool]>,
) -> bool {
    let Some(step) = step_within(ctx, buf, s, c, u) else {
        return false;
    };
    match r {
        None => step.discount < 1.0,
        Some(r) => buf.iter().any(|e| e.1 > 0.0 && r[e.0]),
    }
}

/// Whether some allowed choice of `s` keeps every successor in `u`.
fn has_safe_pair(ctx: &Ctx<'_>, buf: &mut Vec<(usize, f64)>, s: usize, u: &[bool]) -> bool {
    (0..ctx.k as u32).any(|c| step_within(ctx, buf, s, c, u).is_some())
}

/// Shrinks `u` to its largest subset in which every non-target state has a choice whose
/// successors all stay in the subset (a target always stays): no state outside it can reach a
/// target with probability 1 inside `u`. A worklist over the reverse graph re-checks only the
/// predecessors of the states removed, so removals that cascade over many steps (states that
/// must leave the domain sooner or later) cost one pass, not one round each.
fn keep_safe(ctx: &Ctx<'_>, g: &Graph, is_target: &[bool], u: &mut [bool]) {
    let n = is_target.len();
    let must_leave_now: Vec<bool> = (0..n)
        .into_par_iter()
        .map_init(Vec::new, |buf, s| {
            u[s] && !is_target[s] && !has_safe_pair(ctx, buf, s, u)
        })
        .collect();
    let mut work: Vec<u32> = Vec::new();
    for s in 0..n {
        if must_leave_now[s] {
            u[s] = false;
            work.push(s as u32);
        }
    }
    drop(must_leave_now);
    let mut buf = Vec::new();
    while let Some(t) = work.pop() {
        let t = t as usize;
        let (lo, hi) = (g.rev_start[t] as usize, g.rev_start[t + 1] as usize);
        for &s in &g.rev[lo..hi] {
            let s = s as usize;
            if u[s] && !is_target[s] && !has_safe_pair(ctx, &mut buf, s, u) {
                u[s] = false;
                work.push(s as u32);
            }
        }
    }
}

/// The "Prob1E" fixpoint: the states from which some policy reaches a target with
/// probability 1, where a discounted pair counts as reaching a (virtual) target with
/// probability `1 - discount`.
///
/// `u` starts as all states (greatest fixpoint), or as the state-constrained feasible set of a
/// model with interpolated choices ([`crate::feasible`]); each round first shrinks `u` to its safe
/// part ([`keep_safe`]: states without a choice that stays in `u` cannot be in the answer),
/// then computes the least fixpoint `r` of `targets ∪ {s ∈ u : some pair of s has all
/// successors in u and (leaks or has a successor in r)}` by a backward search over the reverse
/// graph, re-enumerating the pairs of a state through the model when one of its successors
/// joins `r`, and replaces `u` by `r` until they are equal. (Without the safe part, a model
/// whose states near the domain's edge must leave it sooner or later took one round per step
/// of that cascade: 145 rounds on a 501 x 501 double integrator, 8.1 s, against one round
/// and 0.1 s with it.) The pair through which the last round reached a state is its
/// attractor choice: its successors stay in `u` and one of them joined `r` earlier, so the
/// attractor policy reaches a target (or leaks) with probability 1.
pub(crate) fn prob1e(ctx: &Ctx<'_>, g: &Graph, is_target: &[bool]) -> Qualitative {
    let n = is_target.len();
    let mut u = ctx.constraint.clone().unwrap_or_else(|| vec![true; n]);
    let mut attractor = vec![NO_CHOICE; n];
    let mut queue: Vec<u32> = Vec::with_capacity(n);
    let mut buf = Vec::new();
    loop {
        keep_safe(ctx, g, is_target, &mut u);
        let u_count = u.iter().filter(|&&x| x).count();
        let mut r = vec![false; n];
        attractor.fill(NO_CHOICE);
        queue.clear();
        // Seeds: the targets, and the states with a leaking pair that stays in `u`.
        let leaks: Vec<u32> = (0..n)
            .into_par_iter()
            .map_init(Vec::new, |buf, s| {
                if is_target[s] || !u[s] {
                    return NO_CHOICE;
                }
                (0..ctx.k as u32)
                    .find(|&c| pair_qualifies(ctx, buf, s, c, &u, None))
                    .unwrap_or(NO_CHOICE)
            })
            .collect();
        for s in 0..n {
            if is_target[s] {
                r[s] = true;
                queue.push(s as u32);
            } else if leaks[s] != NO_CHOICE {
                r[s] = true;
                attractor[s] = leaks[s];
                queue.push(s as u32);
            }
        }
        drop(leaks);
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head] as usize;
            head += 1;
            let (lo, hi) = (g.rev_start[t] as usize, g.rev_start[t + 1] as usize);
            for &s in &g.rev[lo..hi] {
                let s = s as usize;
                if !u[s] || r[s] {
                    continue;
                }
                let found =
                    (0..ctx.k as u32).find(|&c| pair_qualifies(ctx, &mut buf, s, c, &u, Some(&r)));
                if let Some(c) = found {
                    r[s] = true;
                    attractor[s] = c;
                    queue.push(s as u32);
                }
            }
        }
        let r_count = queue.len();
        u = r;
        if r_count == u_count {
            break;
        }
    }
    Qualitative {
        infeasible: n - queue.len(),
        feasible: u,
        attractor,
    }
}

/// The most sweeps [`every_state_reaches`] makes before it leaves the question to the graph.
const REACH_SWEEPS: usize = 4;

/// Whether every state reaches a target (or leaks) with positive probability, found by at
/// most [`REACH_SWEEPS`] sweeps over the states (forward, backward, in turn), with no
/// reverse graph: where it is found, the number of steps each state was found to need
/// ([`Steps`]), else `None`. `None` means "not found", not "no": the caller then builds the
/// graph and runs [`prob1e`].
///
/// Where it returns `Some` (and there is no constraint), [`prob1e`] finds every state
/// feasible: with `u` all states, every pair stays in `u`, so its first round's safe part
/// is all states, and its least fixpoint `r` (targets, leaking pairs, and states with a pair
/// that can move into `r`) is the set these sweeps grow: each state they add has such a
/// pair, so the fixpoint contains all states, `r = u` and the round ends the search. The
/// sweeps are sequential, in state order, so the answer is the same for every thread count.
/// Each visits only the states not yet found, through the model's successors; a model whose
/// targets are reached in the sweeps' directions (a grid towards a corner, a queue that
/// empties) is decided in one or two sweeps, at the price of about one scan, where the
/// graph would cost a few `u32` per state (the slip grid: 22 bytes per state).
pub(crate) fn every_state_reaches(ctx: &Ctx<'_>, is_target: &[bool]) -> Option<Steps> {
    if ctx.constraint.is_some() {
        return None;
    }
    let n = is_target.len();
    let mut steps: Vec<u32> = is_target
        .iter()
        .map(|&t| if t { 0 } else { NOT_FOUND })
        .collect();
    let mut missing = steps.iter().filter(|&&d| d == NOT_FOUND).count();
    let mut buf = Vec::new();
    for sweep in 0..REACH_SWEEPS {
        if missing == 0 {
            break;
        }
        let before = missing;
        let mut visit = |s: usize| {
            if steps[s] == NOT_FOUND
                && let Some(d) = steps_through_found(ctx, &mut buf, s, &steps)
            {
                steps[s] = d;
                missing -= 1;
            }
        };
        if sweep % 2 == 0 {
            (0..n).for_each(&mut visit);
        } else {
            (0..n).rev().for_each(&mut visit);
        }
        if missing == before {
            break;
        }
    }
    (missing == 0).then_some(Steps(steps))
}

/// The mark of a state not found yet by [`every_state_reaches`].
const NOT_FOUND: u32 = u32::MAX;

/// For each state, the number of steps of a path with positive probability to a target or
/// a leaking step that [`every_state_reaches`] found (0 at targets): at least the fewest
/// such steps, not always equal to it.
pub(crate) struct Steps(pub Vec<u32>);

/// The fewest steps through an allowed choice of `s` that leaks (discount below 1: one
/// step) or can move into a found state (one more than that state's), if any ([`pair_qualifies`]
/// with every state in `u`).
fn steps_through_found(
    ctx: &Ctx<'_>,
    buf: &mut Vec<(usize, f64)>,
    s: usize,
    steps: &[u32],
) -> Option<u32> {
    let mut best = NOT_FOUND;
    for c in 0..ctx.k as u32 {
        if let Ok(Some(step)) = ctx.successors_within(s, c, buf, |_| true) {
            if step.discount < 1.0 {
                return Some(1);
            }
            for &(t, p) in buf.iter() {
                if p > 0.0 && steps[t] != NOT_FOUND {
                    best = best.min(steps[t].saturating_add(1));
                }
            }
        }
    }
    (best != NOT_FOUND).then_some(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explicit::ExplicitModel;
    use crate::model::{Model, Objective};
    use crate::solve::{SolveOptions, auto_block_size};

    fn ctx<'a>(m: &'a ExplicitModel, opts: &'a SolveOptions) -> Ctx<'a> {
        Ctx {
            model: m,
            opts,
            n: m.num_states(),
            k: m.num_choices(),
            objective: m.objective(),
            block_size: auto_block_size(m.num_states()),
            constraint: None,
        }
    }

    /// `every_state_reaches` and the graph's `prob1e` on one model: `true` from the first
    /// must mean "every state feasible" from the second. Returns both answers.
    fn both(m: &ExplicitModel) -> (bool, usize) {
        let opts = SolveOptions::default();
        let ctx = ctx(m, &opts);
        let (stats, graph) = scan(&ctx, true).expect("a valid model");
        let fast = every_state_reaches(&ctx, &stats.is_target).is_some();
        let infeasible = prob1e(&ctx, &graph, &stats.is_target).infeasible;
        if fast {
            assert_eq!(
                infeasible, 0,
                "the sweeps found every state, the graph did not"
            );
        }
        (fast, infeasible)
    }

    /// A walk on 0..n with the target at `target`: `left` and `right` moves, each slipping
    /// back with probability 0.2 (blocked at the ends).
    fn walk(n: usize, target: usize) -> ExplicitModel {
        let mut m = ExplicitModel::new(n, 2, Objective::Minimize);
        m.set_target(target, 0.0);
        for s in (0..n).filter(|&s| s != target) {
            let (l, r) = (s.saturating_sub(1), (s + 1).min(n - 1));
            m.add_choice(s, 0, 1.0, 1.0, &[(l, 0.8), (r, 0.2)]);
            m.add_choice(s, 1, 1.0, 1.0, &[(r, 0.8), (l, 0.2)]);
        }
        m
    }

    #[test]
    fn a_walk_is_decided_by_the_sweeps_wherever_its_target_is() {
        for target in [0, 7, 999] {
            assert_eq!(both(&walk(1000, target)), (true, 0), "target {target}");
        }
    }

    #[test]
    fn a_trap_or_a_dead_end_is_left_to_the_graph() {
        // State 3 only loops on itself: it never reaches the target, and every other state
        // moves towards it with positive probability whatever it chooses (both moves of 1
        // and 2 can slip right), so none reaches the target with probability 1.
        let mut trap = walk(6, 0);
        trap.add_choice(3, 0, 1.0, 1.0, &[(3, 1.0)]);
        trap.add_choice(3, 1, 1.0, 1.0, &[(3, 1.0)]);
        assert_eq!(both(&trap), (false, 5));
        // State 5 has no choice at all.
        let mut dead = ExplicitModel::new(6, 1, Objective::Minimize);
        dead.set_target(0, 0.0);
        for s in 1..5 {
            dead.add_choice(s, 0, 1.0, 1.0, &[(s - 1, 1.0)]);
        }
        assert_eq!(both(&dead), (false, 1));
    }

    #[test]
    fn a_path_that_turns_back_more_often_than_the_sweeps_is_left_to_the_graph() {
        // A zigzag 0 -> 9 -> 1 -> 8 -> 2 -> ... to the target 5: every feasible, but each
        // forward or backward sweep finds only one or two more states.
        let order = [0, 9, 1, 8, 2, 7, 3, 6, 4, 5];
        let mut m = ExplicitModel::new(10, 1, Objective::Minimize);
        m.set_target(5, 0.0);
        for w in order.windows(2) {
            m.add_choice(w[0], 0, 1.0, 1.0, &[(w[1], 1.0)]);
        }
        assert_eq!(both(&m), (false, 0));
    }

    #[test]
    fn a_leaking_choice_reaches_as_a_target_does() {
        // No target: state 0 stops with probability 0.1 each step (discount 0.9), state 1
        // moves to it.
        let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
        m.add_choice(0, 0, 1.0, 0.9, &[(0, 1.0)]);
        m.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0)]);
        assert_eq!(both(&m), (true, 0));
    }

    #[test]
    fn random_models_agree_with_the_graph() {
        // A small linear congruential generator: the same 300 models every run.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = |bound: usize| {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 33) as usize) % bound
        };
        let (mut decided, mut infeasible_seen) = (0, 0);
        for _ in 0..300 {
            let n = 2 + next(30);
            let k = 1 + next(3);
            let mut m = ExplicitModel::new(n, k, Objective::Minimize);
            m.set_target(next(n), 0.0);
            for s in 0..n {
                for c in 0..k as u32 {
                    if next(5) == 0 {
                        continue; // not allowed
                    }
                    let succ: Vec<(usize, f64)> =
                        (0..1 + next(3)).map(|_| (next(n), 0.5)).collect();
                    let total: f64 = succ.iter().map(|e| e.1).sum();
                    let succ: Vec<(usize, f64)> =
                        succ.iter().map(|&(t, p)| (t, p / total)).collect();
                    m.add_choice(s, c, 1.0, 1.0, &succ);
                }
            }
            let (fast, infeasible) = both(&m);
            decided += usize::from(fast);
            infeasible_seen += usize::from(infeasible > 0);
        }
        // Both answers occur, so the implication above was tested both ways round.
        assert!(
            decided > 0 && infeasible_seen > 0,
            "{decided} {infeasible_seen}"
        );
    }
}
