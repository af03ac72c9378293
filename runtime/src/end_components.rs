//! Free end components, and deflating a bound over them (interval iteration).
//!
//! Input: a model whose undiscounted steps cost nothing or pay against the objective (the
//! sign check of interval iteration), and its active states (feasible, not targets). Output:
//! its *free end components*: sets `C` of active states with, at each state of `C`, at least
//! one *free pair* — an allowed choice that costs nothing, is undiscounted and whose positive
//! successors all lie in `C` — such that the free pairs connect `C` strongly. Under such
//! pairs a policy can stay in `C` for ever at no cost, so the Bellman operator has more than
//! one fixpoint there, and a lower bound (minimizing; an upper bound maximizing) started at
//! 0 never moves: interval iteration would not converge.
//!
//! Invariant of [`deflate`]: it keeps a bound a bound. Every state of `C` is feasible, so its
//! value is that of policies reaching a target with probability 1; these leave `C` through a
//! pair that is not one of its free pairs, and pay at least nothing before it; so the value
//! at every state of `C` is at least (minimizing) the best value of such an exit pair, which is
//! at least its value computed from the lower bound. Raising the bound on all of `C` to that
//! best exit value keeps it below the solution (below it maximizing, the mirror image). This
//! is the "deflation" of Kelmendi, Krämer, Křetínský and Weininger (CAV 2018), here for
//! expected total cost.
//!
//! The components come from the usual decomposition: the strongly connected components of
//! the free pairs' graph (petgraph's Tarjan over a compressed-row graph), then each pair with
//! a successor outside its state's component is dropped, and so, in turn, is every pair that
//! can move to a state left without a pair (a worklist over the pairs that move to each
//! state), and the components are found again until a round drops nothing. The cascade
//! makes a round linear: a peel of one layer of states per round (a grid whose free moves all
//! drift towards its target) once took a round per layer, 2N rounds on an N x N grid.
//!
//! Memory: flat arrays, about 4 `u32` per free pair and its successors, and 3 per state.

use petgraph::algo::tarjan_scc;
use petgraph::csr::Csr;
use rayon::prelude::*;

use crate::model::Objective;
use crate::policy::choice_value;
use crate::solve::{Ctx, SolveError};

/// The free end components of a model: their states in component order, and per state the
/// choices that are its free pairs (the other choices are its exits).
pub(crate) struct FreeComponents {
    /// The states of component `i`: `states[start[i] .. start[i + 1]]`.
    start: Vec<u32>,
    /// The states of all components, each component's in increasing order.
    states: Vec<u32>,
    /// The free choices of `states[j]`: `free[free_start[j] .. free_start[j + 1]]`.
    free_start: Vec<u32>,
    /// The free choices, each state's in increasing order.
    free: Vec<u32>,
}

/// The free pairs (state, choice) in state order, with their positive successors in
/// compressed rows.
struct FreePairs {
    state: Vec<u32>,
    choice: Vec<u32>,
    /// The successors of pair `p`: `successors[first[p] .. first[p + 1]]`, sorted, distinct.
    first: Vec<u32>,
    successors: Vec<u32>,
}

impl FreePairs {
    /// The successors of pair `p`.
    fn of(&self, p: usize) -> &[u32] {
        &self.successors[self.first[p] as usize..self.first[p + 1] as usize]
    }
}

impl FreeComponents {
    /// The free end components over the `active` states.
    pub fn find(ctx: &Ctx<'_>, active: &[bool]) -> Result<FreeComponents, SolveError> {
        let pairs = free_pairs(ctx, active)?;
        let count = pairs.state.len();
        let mut alive = vec![true; count];
        let mut live = vec![0u32; ctx.n];
        for &s in &pairs.state {
            live[s as usize] += 1;
        }
        let into = pairs_into(ctx.n, &pairs);
        let mut component = vec![u32::MAX; ctx.n];
        loop {
            assign_components(&pairs, &alive, &live, &mut component);
            let mut orphans = Vec::new();
            let mut dropped = false;
            let mut drop_pair = |p: usize, alive: &mut [bool], orphans: &mut Vec<u32>| {
                alive[p] = false;
                let s = pairs.state[p] as usize;
                live[s] -= 1;
                if live[s] == 0 {
                    orphans.push(s as u32);
                }
            };
            for p in 0..count {
                let c = component[pairs.state[p] as usize];
                if alive[p] && pairs.of(p).iter().any(|&t| component[t as usize] != c) {
                    drop_pair(p, &mut alive, &mut orphans);
                    dropped = true;
                }
            }
            // A state without a pair is in no component: every pair into it goes too.
            while let Some(t) = orphans.pop() {
                let t = t as usize;
                for &p in &into.1[into.0[t] as usize..into.0[t + 1] as usize] {
                    if alive[p as usize] {
                        drop_pair(p as usize, &mut alive, &mut orphans);
                    }
                }
            }
            if !dropped {
                return Ok(FreeComponents::collect(&pairs, &alive, &component));
            }
        }
    }

    /// The components of the pairs still `alive`, grouped by `component`.
    fn collect(pairs: &FreePairs, alive: &[bool], component: &[u32]) -> FreeComponents {
        // (component, state, choice) of every live pair, grouped by component.
        let mut live: Vec<(u32, u32, u32)> = (0..alive.len())
            .filter(|&p| alive[p])
            .map(|p| {
                let s = pairs.state[p];
                (component[s as usize], s, pairs.choice[p])
            })
            .collect();
        live.sort_unstable();
        let mut out = FreeComponents {
            start: Vec::new(),
            ..FreeComponents::empty()
        };
        for (i, &(c, s, choice)) in live.iter().enumerate() {
            let new_state = i == 0 || live[i - 1].1 != s;
            if i == 0 || live[i - 1].0 != c {
                out.start.push(out.states.len() as u32);
            }
            if new_state {
                out.free_start.push(out.free.len() as u32);
                out.states.push(s);
            }
            out.free.push(choice);
        }
        out.start.push(out.states.len() as u32);
        out.free_start.push(out.free.len() as u32);
        out
    }

    /// No components (a model whose every step is discounted has none).
    pub fn empty() -> FreeComponents {
        FreeComponents {
            start: vec![0],
            states: Vec::new(),
            free_start: Vec::new(),
            free: Vec::new(),
        }
    }

    /// Whether there is none (nothing to deflate).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The number of components.
    fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// The positions in `states` of component `i`'s states.
    fn members(&self, i: usize) -> std::ops::Range<usize> {
        self.start[i] as usize..self.start[i + 1] as usize
    }

    /// The free choices of the state at position `j` of `states`.
    fn free_of(&self, j: usize) -> &[u32] {
        &self.free[self.free_start[j] as usize..self.free_start[j + 1] as usize]
    }

    /// Moves `bound` (the lower bound when minimizing, the upper when maximizing) on every
    /// component to the best value of its exit pairs computed from `bound`, where that is
    /// tighter (module docs). Returns the largest relative move ([`crate::relative_change`]).
    pub fn deflate(&self, ctx: &Ctx<'_>, bound: &mut [f64]) -> Result<f64, SolveError> {
        let obj = ctx.objective;
        let read: &[f64] = bound;
        let best: Vec<Result<Option<f64>, SolveError>> = (0..self.len())
            .into_par_iter()
            .map_init(Vec::new, |buf, i| {
                let mut best: Option<f64> = None;
                for j in self.members(i) {
                    let (s, free) = (self.states[j] as usize, self.free_of(j));
                    for c in (0..ctx.k as u32).filter(|c| !free.contains(c)) {
                        if let Some(q) = choice_value(ctx, read, s, c, buf)?
                            && best.is_none_or(|b| obj.better(q, b))
                        {
                            best = Some(q);
                        }
                    }
                }
                Ok(best.filter(|b| b.is_finite()))
            })
            .collect();
        let mut moved = 0.0f64;
        for (i, best) in best.into_iter().enumerate() {
            let Some(best) = best? else {
                continue;
            };
            for j in self.members(i) {
                let s = self.states[j] as usize;
                let tighter = match obj {
                    Objective::Minimize => best > bound[s],
                    Objective::Maximize => best < bound[s],
                };
                if tighter {
                    moved = moved.max(crate::relative_change(best, bound[s]));
                    bound[s] = best;
                }
            }
        }
        Ok(moved)
    }
}

/// The allowed pairs of active states that cost nothing, are undiscounted and move only to
/// active states, in state order.
fn free_pairs(ctx: &Ctx<'_>, active: &[bool]) -> Result<FreePairs, SolveError> {
    let mut pairs = FreePairs {
        state: Vec::new(),
        choice: Vec::new(),
        first: vec![0],
        successors: Vec::new(),
    };
    let mut buf = Vec::new();
    for s in (0..ctx.n).filter(|&s| active[s]) {
        for c in 0..ctx.k as u32 {
            let Some(step) = ctx.successors_within(s, c, &mut buf, |t| active[t])? else {
                continue;
            };
            let positive = || buf.iter().filter(|e| e.1 > 0.0);
            if step.cost == 0.0 && step.discount >= 1.0 && positive().all(|e| active[e.0]) {
                let from = pairs.successors.len();
                pairs.successors.extend(positive().map(|e| e.0 as u32));
                pairs.successors[from..].sort_unstable();
                let mut kept = from;
                for i in from..pairs.successors.len() {
                    if i == from || pairs.successors[i] != pairs.successors[kept - 1] {
                        pairs.successors[kept] = pairs.successors[i];
                        kept += 1;
                    }
                }
                pairs.successors.truncate(kept);
                pairs.state.push(s as u32);
                pairs.choice.push(c);
                pairs.first.push(kept as u32);
            }
        }
    }
    Ok(pairs)
}

/// For each state `t`, the pairs with `t` among their successors, in compressed rows:
/// `(start, pairs)` with those of `t` at `pairs[start[t] .. start[t + 1]]`.
fn pairs_into(n: usize, pairs: &FreePairs) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &t in &pairs.successors {
        start[t as usize + 1] += 1;
    }
    for t in 0..n {
        start[t + 1] += start[t];
    }
    let mut next = start.clone();
    let mut into = vec![0u32; pairs.successors.len()];
    for p in 0..pairs.state.len() {
        for &t in pairs.of(p) {
            into[next[t as usize] as usize] = p as u32;
            next[t as usize] += 1;
        }
    }
    (start, into)
}

/// Writes the strongly connected component of every state with a live pair into
/// `component` (`u32::MAX` for the others), over the graph of the live pairs' moves.
fn assign_components(pairs: &FreePairs, alive: &[bool], live: &[u32], component: &mut [u32]) {
    component.fill(u32::MAX);
    // The states with a live pair, numbered in state order.
    let mut node = vec![u32::MAX; live.len()];
    let mut states = Vec::new();
    for (s, &count) in live.iter().enumerate() {
        if count > 0 {
            node[s] = states.len() as u32;
            states.push(s as u32);
        }
    }
    // Edges sorted and distinct (as the compressed rows need), to states that still have a
    // pair: the pairs are in state order, so each state's edges are sorted on their own.
    let mut edges: Vec<(u32, u32)> = Vec::new();
    let mut p = 0;
    while p < alive.len() {
        let (s, from) = (pairs.state[p], edges.len());
        while p < alive.len() && pairs.state[p] == s {
            if alive[p] {
                let targets = pairs.of(p).iter().map(|&t| node[t as usize]);
                edges.extend(
                    targets
                        .filter(|&v| v != u32::MAX)
                        .map(|v| (node[s as usize], v)),
                );
            }
            p += 1;
        }
        edges[from..].sort_unstable();
        let mut kept = from;
        for i in from..edges.len() {
            if i == from || edges[i] != edges[kept - 1] {
                edges[kept] = edges[i];
                kept += 1;
            }
        }
        edges.truncate(kept);
    }
    let mut graph: Csr<(), ()> = Csr::from_sorted_edges(&edges).expect("edges in source order");
    while graph.node_count() < states.len() {
        graph.add_node(());
    }
    drop(edges);
    for (i, scc) in tarjan_scc(&graph).iter().enumerate() {
        for &v in scc {
            component[states[v as usize] as usize] = i as u32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explicit::ExplicitModel;
    use crate::solve::{SolveOptions, auto_block_size};

    /// States 0..6, target 5: a free self-loop at 1; a free coin flip between 2 and 3 beside
    /// a paid step on; a free step from 4 to the target (it leaves the active states); at 0
    /// a free move that may go to 1 or on to 2, which no component keeps.
    fn model() -> ExplicitModel {
        let mut m = ExplicitModel::new(6, 2, Objective::Minimize);
        m.set_target(5, 0.0);
        m.add_choice(0, 0, 0.0, 1.0, &[(1, 0.5), (2, 0.5)]);
        m.add_choice(1, 0, 0.0, 1.0, &[(1, 1.0)]);
        m.add_choice(1, 1, 3.0, 1.0, &[(5, 1.0)]);
        m.add_choice(2, 0, 0.0, 1.0, &[(3, 0.5), (2, 0.5)]);
        m.add_choice(3, 0, 0.0, 1.0, &[(2, 1.0)]);
        m.add_choice(3, 1, 2.0, 1.0, &[(4, 1.0)]);
        m.add_choice(4, 0, 0.0, 1.0, &[(5, 1.0)]);
        m
    }

    fn ctx<'a>(m: &'a ExplicitModel, opts: &'a SolveOptions) -> Ctx<'a> {
        Ctx {
            model: m,
            opts,
            n: 6,
            k: 2,
            objective: Objective::Minimize,
            block_size: auto_block_size(6),
            constraint: None,
        }
    }

    #[test]
    fn the_free_loops_are_the_components_and_a_passing_free_move_is_not() {
        let (m, opts) = (model(), SolveOptions::default());
        let active = [true, true, true, true, true, false];
        let free = FreeComponents::find(&ctx(&m, &opts), &active).unwrap();
        let mut states: Vec<Vec<u32>> = (0..free.len())
            .map(|i| free.members(i).map(|j| free.states[j]).collect())
            .collect();
        states.sort();
        assert_eq!(states, vec![vec![1], vec![2, 3]]);
        assert!((0..free.states.len()).all(|j| free.free_of(j) == [0]));
    }

    #[test]
    fn a_free_drift_to_the_target_is_no_component_and_a_free_loop_beside_it_is() {
        // 0 -> 1 -> ... -> 9 -> target 10, each a free coin flip between staying and moving
        // on (which left one layer per round before the cascade); 11 loops for free and
        // pays to leave.
        let mut m = ExplicitModel::new(12, 2, Objective::Minimize);
        m.set_target(10, 0.0);
        for s in 0..10 {
            m.add_choice(s, 0, 0.0, 1.0, &[(s, 0.5), (s + 1, 0.5)]);
        }
        m.add_choice(11, 0, 0.0, 1.0, &[(11, 1.0)]);
        m.add_choice(11, 1, 1.0, 1.0, &[(10, 1.0)]);
        let opts = SolveOptions::default();
        let ctx = Ctx {
            n: 12,
            ..ctx(&m, &opts)
        };
        let active: Vec<bool> = (0..12).map(|s| s != 10).collect();
        let free = FreeComponents::find(&ctx, &active).unwrap();
        assert_eq!(free.len(), 1);
        assert_eq!(free.states, [11]);
        assert_eq!(free.free_of(0), [0]);
    }

    #[test]
    fn deflation_lifts_a_lower_bound_to_the_best_exit_and_no_further() {
        let (m, opts) = (model(), SolveOptions::default());
        let ctx = ctx(&m, &opts);
        let active = [true, true, true, true, true, false];
        let free = FreeComponents::find(&ctx, &active).unwrap();
        // A lower bound: 0 everywhere (the solution is 3, 3, 2, 2, 0 and 0 at the target).
        let mut lower = vec![0.0; 6];
        let moved = free.deflate(&ctx, &mut lower).unwrap();
        // {1} exits at cost 3 to the target; {2, 3} exits through 3's paid step to 4, whose
        // lower bound is still 0.
        assert_eq!(lower, vec![0.0, 3.0, 2.0, 2.0, 0.0, 0.0]);
        assert_eq!(moved, 1.0, "relative to the new values: 3 / 3 and 2 / 2");
        // Already at the exits' values: nothing moves.
        assert_eq!(free.deflate(&ctx, &mut lower).unwrap(), 0.0);
    }
}
