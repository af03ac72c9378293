//! The mode graph: modes as nodes, jumps and switches as edges.
//!
//! Input: a checked [`Model`]. Output: a petgraph [`DiGraph`], the diagnostics it supports
//! (unreachable modes, Zeno cycles) and its DOT text (`hybridc emit graph`).
//! Invariants: node `i` is mode `i`; edges are added mode by mode, jumps before switches, in
//! declaration order, so the DOT text is deterministic. A cycle is reported as Zeno only when
//! its guards can hold one after another through the resets (checked with interval boxes) and
//! the lower bounds of its costs add up to zero or less.

use crate::diagnostic::{Diagnostic, codes};
use crate::interval::{self, Interval};
use crate::model::{Jump, Model, print_texpr};
use petgraph::graph::{DiGraph, EdgeIndex, NodeIndex};
use petgraph::visit::{Bfs, EdgeRef};
use std::fmt::Write;

/// What an edge of the mode graph is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// An autonomous jump.
    Jump,
    /// A controlled switch.
    Switch,
}

/// One edge: the mode it leaves and the index of its jump or switch there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    /// Jump or switch.
    pub kind: EdgeKind,
    /// The mode it leaves.
    pub from: usize,
    /// Index into that mode's `jumps` or `switches`.
    pub index: usize,
}

/// Most cycles examined for the Zeno check; beyond this the rest are not examined.
pub const MAX_CYCLES: usize = 10_000;

/// The mode graph of a model.
pub struct ModeGraph {
    /// The graph (node weights are mode indices).
    pub graph: DiGraph<usize, Edge>,
}

impl ModeGraph {
    /// Builds the graph.
    pub fn new(model: &Model) -> ModeGraph {
        let mut graph = DiGraph::new();
        let nodes: Vec<NodeIndex> = (0..model.modes.len()).map(|i| graph.add_node(i)).collect();
        for (mi, mode) in model.modes.iter().enumerate() {
            for (kind, list) in [
                (EdgeKind::Jump, &mode.jumps),
                (EdgeKind::Switch, &mode.switches),
            ] {
                for (index, j) in list.iter().enumerate() {
                    graph.add_edge(
                        nodes[mi],
                        nodes[j.target],
                        Edge {
                            kind,
                            from: mi,
                            index,
                        },
                    );
                }
            }
        }
        ModeGraph { graph }
    }

    fn jump<'m>(&self, model: &'m Model, e: EdgeIndex) -> &'m Jump {
        let w = self.graph[e];
        let mode = &model.modes[w.from];
        match w.kind {
            EdgeKind::Jump => &mode.jumps[w.index],
            EdgeKind::Switch => &mode.switches[w.index],
        }
    }

    /// Modes that some start state can reach through jumps and switches.
    pub fn reachable(&self, model: &Model) -> Vec<bool> {
        let mut roots: Vec<usize> = Vec::new();
        if model.starts.is_empty() || model.starts.iter().any(|s| s.mode.is_none()) {
            roots.extend(0..model.modes.len());
        } else {
            roots.extend(model.starts.iter().filter_map(|s| s.mode));
        }
        let mut seen = vec![false; model.modes.len()];
        for r in roots {
            let mut bfs = Bfs::new(&self.graph, NodeIndex::new(r));
            while let Some(n) = bfs.next(&self.graph) {
                seen[n.index()] = true;
            }
        }
        seen
    }

    /// Unreachable-mode warnings and Zeno-cycle errors.
    pub fn diagnostics(&self, model: &Model) -> Vec<Diagnostic> {
        let mut out = Vec::new();
        for (i, r) in self.reachable(model).into_iter().enumerate() {
            if !r {
                let m = &model.modes[i];
                out.push(
                    Diagnostic::warning(
                        codes::UNREACHABLE_MODE,
                        format!("mode `{}` cannot be reached from any start state", m.name),
                        m.span,
                    )
                    .with_label("never entered")
                    .with_help("add a jump or switch into it, or a `start in` it"),
                );
            }
        }
        if let Some(cycle) = self.zeno_cycle(model) {
            let names: Vec<String> = cycle
                .iter()
                .map(|e| model.modes[self.graph[*e].from].name.clone())
                .chain(std::iter::once(
                    model.modes[self.graph[cycle[0]].from].name.clone(),
                ))
                .collect();
            let first = self.jump(model, cycle[0]);
            let switches = cycle
                .iter()
                .filter(|e| self.graph[**e].kind == EdgeKind::Switch)
                .count();
            let (what, one) = match switches {
                0 => ("jumps", "jump"),
                k if k == cycle.len() => ("switches", "switch"),
                _ => ("jumps and switches", "jump or switch"),
            };
            let first_kind = match self.graph[cycle[0]].kind {
                EdgeKind::Jump => "jump",
                EdgeKind::Switch => "switch",
            };
            let mut d = Diagnostic::error(
                codes::ZENO,
                format!(
                    "the {what} {} can repeat forever at no cost (a Zeno cycle)",
                    names.join(" -> ")
                ),
                first.span,
            )
            .with_label(format!("this {first_kind} starts the cycle"));
            for e in cycle.iter().skip(1) {
                d = d.with_secondary(self.jump(model, *e).span, "then this one");
            }
            d = d.with_note("jumps and switches take no time, so a cycle of them whose costs add up to zero or less could be taken infinitely often in one instant")
                .with_help(format!("give a {one} of the cycle a positive cost, or guards that cannot hold again right after its reset"));
            out.push(d);
        }
        out
    }

    /// The first Zeno cycle found, as its edges in order.
    pub fn zeno_cycle(&self, model: &Model) -> Option<Vec<EdgeIndex>> {
        let domain = interval::domain_box(model);
        let mut found = None;
        let mut examined = 0usize;
        let n = self.graph.node_count();
        // Simple cycles whose smallest node is `start`, found by depth-first search.
        for start in 0..n {
            let mut path: Vec<EdgeIndex> = Vec::new();
            let mut on_path = vec![false; n];
            self.cycles_from(
                model,
                &domain,
                NodeIndex::new(start),
                NodeIndex::new(start),
                &mut path,
                &mut on_path,
                &mut examined,
                &mut found,
            );
            if found.is_some() || examined >= MAX_CYCLES {
                break;
            }
        }
        found
    }

    #[allow(clippy::too_many_arguments)]
    fn cycles_from(
        &self,
        model: &Model,
        domain: &[Interval],
        start: NodeIndex,
        at: NodeIndex,
        path: &mut Vec<EdgeIndex>,
        on_path: &mut [bool],
        examined: &mut usize,
        found: &mut Option<Vec<EdgeIndex>>,
    ) {
        if found.is_some() || *examined >= MAX_CYCLES || path.len() > model.modes.len() {
            return;
        }
        on_path[at.index()] = true;
        for e in self.graph.edges(at) {
            let to = e.target();
            if to.index() < start.index() {
                continue;
            }
            path.push(e.id());
            if to == start {
                *examined += 1;
                if self.is_zeno(model, domain, path) {
                    *found = Some(path.clone());
                }
            } else if !on_path[to.index()] {
                self.cycles_from(model, domain, start, to, path, on_path, examined, found);
            }
            path.pop();
            if found.is_some() {
                break;
            }
        }
        on_path[at.index()] = false;
    }

    fn is_zeno(&self, model: &Model, domain: &[Interval], cycle: &[EdgeIndex]) -> bool {
        let mut b = domain.to_vec();
        let mut cost_lo = 0.0;
        for e in cycle {
            let j = self.jump(model, *e);
            if let Some(g) = &j.guard {
                b = interval::narrow(g, &b);
            }
            if interval::box_empty(&b) {
                return false;
            }
            if let Some(c) = &j.cost {
                let mut c = interval::eval(c, &b).lo;
                if model.sense == crate::ast::Sense::Maximize {
                    c = -interval::eval(j.cost.as_ref().expect("cost"), &b).hi;
                }
                cost_lo += c;
            }
            b = interval::bounded(model, interval::reset(&j.resets, &b));
            for (x, d) in b.iter_mut().zip(domain) {
                *x = x.meet(*d);
            }
        }
        // The cycle repeats only if its first guard can hold again.
        if let Some(g) = &self.jump(model, cycle[0]).guard {
            b = interval::narrow(g, &b);
        }
        !interval::box_empty(&b) && cost_lo <= 0.0
    }

    /// The graph as DOT text.
    pub fn to_dot(&self, model: &Model) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "digraph \"{}\" {{", model.name);
        let reachable = self.reachable(model);
        for (i, m) in model.modes.iter().enumerate() {
            let style = if reachable[i] { "" } else { ", style=dashed" };
            let kind = if m.flow.is_empty() {
                "discrete"
            } else {
                "flow"
            };
            let _ = writeln!(
                o,
                "  m{i} [label=\"{}\\n({kind}, {} actions)\"{style}];",
                m.name,
                m.actions.len()
            );
        }
        for e in self.graph.edge_references() {
            let j = self.jump(model, e.id());
            let w = e.weight();
            let (word, style) = match w.kind {
                EdgeKind::Jump => ("jump", "solid"),
                EdgeKind::Switch => ("switch", "dashed"),
            };
            let guard = j
                .guard
                .as_ref()
                .map(|g| format!(" when {}", print_texpr(model, g)))
                .unwrap_or_default();
            let cost = j
                .cost
                .as_ref()
                .map(|c| format!(" cost {}", print_texpr(model, c)))
                .unwrap_or_default();
            let label = format!("{word} {}{guard}{cost}", j.name).replace('"', "\\\"");
            let _ = writeln!(
                o,
                "  m{} -> m{} [label=\"{label}\", style={style}];",
                e.source().index(),
                e.target().index()
            );
        }
        o.push_str("}\n");
        o
    }
}
