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
//! the free pairs' graph (petgraph's Tarjan), dropping each pair with a successor outside
//! its state's component and each state left without a pair, until nothing changes.

use petgraph::algo::tarjan_scc;
use petgraph::graph::{DiGraph, NodeIndex};
use rayon::prelude::*;

use crate::model::Objective;
use crate::policy::choice_value;
use crate::solve::{Ctx, SolveError};

/// The free end components of a model: each is a list of its states with, per state, the
/// choices that are its free pairs (the other choices are its exits).
pub(crate) struct FreeComponents {
    components: Vec<Vec<(usize, Vec<u32>)>>,
}

/// A free pair: a state, a choice and its positive successors.
struct FreePair {
    state: usize,
    choice: u32,
    successors: Vec<usize>,
}

impl FreeComponents {
    /// The free end components over the `active` states.
    pub fn find(ctx: &Ctx<'_>, active: &[bool]) -> Result<FreeComponents, SolveError> {
        let mut pairs = free_pairs(ctx, active)?;
        let mut component = vec![usize::MAX; ctx.n];
        loop {
            let count = assign_components(ctx.n, &pairs, &mut component);
            let before = pairs.len();
            pairs.retain(|p| {
                let c = component[p.state];
                p.successors.iter().all(|&t| component[t] == c)
            });
            if pairs.len() == before {
                let mut components = vec![Vec::new(); count];
                for p in pairs {
                    let list: &mut Vec<(usize, Vec<u32>)> = &mut components[component[p.state]];
                    match list.last_mut() {
                        Some((s, choices)) if *s == p.state => choices.push(p.choice),
                        _ => list.push((p.state, vec![p.choice])),
                    }
                }
                components.retain(|c| !c.is_empty());
                return Ok(FreeComponents { components });
            }
        }
    }

    /// No components (a model whose every step is discounted has none).
    pub fn empty() -> FreeComponents {
        FreeComponents {
            components: Vec::new(),
        }
    }

    /// Whether there is none (nothing to deflate).
    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    /// Moves `bound` (the lower bound when minimizing, the upper when maximizing) on every
    /// component to the best value of its exit pairs computed from `bound`, where that is
    /// tighter (module docs). Returns the largest relative move ([`crate::relative_change`]).
    pub fn deflate(&self, ctx: &Ctx<'_>, bound: &mut [f64]) -> Result<f64, SolveError> {
        let obj = ctx.objective;
        let read: &[f64] = bound;
        let best: Vec<Result<Option<f64>, SolveError>> = self
            .components
            .par_iter()
            .map_init(Vec::new, |buf, component| {
                let mut best: Option<f64> = None;
                for (s, free) in component {
                    for c in (0..ctx.k as u32).filter(|c| !free.contains(c)) {
                        if let Some(q) = choice_value(ctx, read, *s, c, buf)?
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
        for (component, best) in self.components.iter().zip(best) {
            let Some(best) = best? else {
                continue;
            };
            for (s, _) in component {
                let tighter = match obj {
                    Objective::Minimize => best > bound[*s],
                    Objective::Maximize => best < bound[*s],
                };
                if tighter {
                    moved = moved.max(crate::relative_change(best, bound[*s]));
                    bound[*s] = best;
                }
            }
        }
        Ok(moved)
    }
}

/// The allowed pairs of active states that cost nothing, are undiscounted and move only to
/// active states, in state order.
fn free_pairs(ctx: &Ctx<'_>, active: &[bool]) -> Result<Vec<FreePair>, SolveError> {
    let mut pairs = Vec::new();
    let mut buf = Vec::new();
    for s in (0..ctx.n).filter(|&s| active[s]) {
        for c in 0..ctx.k as u32 {
            let Some(step) = ctx.successors_within(s, c, &mut buf, |t| active[t])? else {
                continue;
            };
            let positive = || buf.iter().filter(|e| e.1 > 0.0);
            if step.cost == 0.0 && step.discount >= 1.0 && positive().all(|e| active[e.0]) {
                let mut successors: Vec<usize> = positive().map(|e| e.0).collect();
                successors.sort_unstable();
                successors.dedup();
                pairs.push(FreePair {
                    state: s,
                    choice: c,
                    successors,
                });
            }
        }
    }
    Ok(pairs)
}

/// Writes the strongly connected component of every state with a pair into `component`
/// (`usize::MAX` for the others) and returns how many there are.
fn assign_components(n: usize, pairs: &[FreePair], component: &mut [usize]) -> usize {
    component.fill(usize::MAX);
    let mut node = vec![u32::MAX; n];
    let mut graph: DiGraph<usize, ()> = DiGraph::new();
    for p in pairs {
        if node[p.state] == u32::MAX {
            node[p.state] = graph.add_node(p.state).index() as u32;
        }
    }
    for p in pairs {
        for &t in &p.successors {
            if node[t] != u32::MAX {
                graph.add_edge(
                    NodeIndex::new(node[p.state] as usize),
                    NodeIndex::new(node[t] as usize),
                    (),
                );
            }
        }
    }
    let sccs = tarjan_scc(&graph);
    for (i, scc) in sccs.iter().enumerate() {
        for &v in scc {
            component[graph[v]] = i;
        }
    }
    sccs.len()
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
        let found = &free.components;
        let mut states: Vec<Vec<usize>> = found
            .iter()
            .map(|c| c.iter().map(|(s, _)| *s).collect())
            .collect();
        states.sort();
        assert_eq!(states, vec![vec![1], vec![2, 3]]);
        assert!(found.iter().flatten().all(|(_, free)| free == &vec![0]));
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
