//! The dynamic programme over a behavior's runs: each state's macro step computed once, from
//! its own step and the macro steps of the states it moves to, and shared by every run that
//! passes through it.
//!
//! Input: a [`Stepper`], the kernel IR and one behavior whose condition reads neither `steps`
//! nor `time` (so whether a run ends after a step depends only on where the step lands and on
//! its `blocked` and `jumped`, not on how the run got there). Output: the [`MacroStep`] of
//! each start asked for.
//!
//! The *running states* are the starts and every state a run reaches without ending. For a
//! running state `u` with step cost `c`, discount `d` and branches `(u', p)`:
//! `C(u) = c + d sum_running p C(u')`, `E(u) = d (sum_ending p [u'] + sum_running p E(u'))`
//! (the discount-weighted end masses) and `N(u) = 1 + sum_running p N(u')`; a running state
//! without a step ends where it is (`E = [u]`, `C = N = 0`). Running states are found by a
//! depth-first search from each start (Tarjan's algorithm); its strongly connected
//! components come out successors first, so each is solved once every state it can leave to
//! is: a component without a cycle directly, a cyclic one by Gauss-Seidel sweeps from zero
//! until the mass still running inside it (bounded by the same sweeps over `R(u) = sum p
//! R(u')` from 1) is at most [`NEGLIGIBLE_MASS`] everywhere in it. A cyclic component that no
//! run leaves (no branch ends or leads out) is solved the same way where some step in it
//! discounts, until the discounted mass (`d sum p R(u')`) is that small (its runs never end,
//! and their discounted cost is finite); where none does, its runs never end at all, and the behavior is no choice at any start whose
//! runs can reach it (as a run worth `inf`, a minimized cost, is none).
//!
//! Cost: the work is the sum over running states of their branches times the size of their
//! successors' end distributions (each state's ends are computed once), and memory is one end
//! distribution per running state, against the enumeration's whole run from every start.
//!
//! Invariants: a component is solved only after every component it can reach; end
//! distributions are kept in increasing state order; the result equals the enumeration's to
//! 1e-12 relative (different summation order, and the enumeration drops runs whose mass is
//! below [`NEGLIGIBLE_MASS`] while this keeps them). A cyclic component that still holds more
//! than [`NEGLIGIBLE_MASS`] after `max_steps` sweeps, and a chain of more than `max_steps`
//! steps (each cycle counted as one), are the run-time error of a run that has not ended,
//! named at the start whose search found them. (The enumeration's limit is the same for a deterministic run, whose steps form a
//! chain; for a probabilistic one it counts steps of runs with more than [`NEGLIGIBLE_MASS`]
//! still running, which the two can count differently near the limit.)

use super::{MacroStep, NEGLIGIBLE_MASS, can_start, never_ends};
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Stepper, behavior_step};
use hybridc_runtime::{ModelError, Step};
use std::ops::Range;

/// No node: a state not (yet) found running.
const NONE: u32 = u32::MAX;

/// One branch of a running state's step.
#[derive(Clone, Copy, Debug)]
struct Branch {
    /// Where it lands.
    to: usize,
    /// Its probability (never 0: those are skipped).
    p: f64,
    /// Whether the run ends there (a target, or the condition holds after this branch).
    ends: bool,
}

/// A running state.
#[derive(Clone, Debug)]
struct Node {
    state: usize,
    /// The behavior's step here, `None` where it has none (the run ends here).
    step: Option<Step>,
    /// Its branches, in `Runs::branches`.
    branches: Range<usize>,
}

/// A node's macro model: final once its component is solved, an estimate during the sweeps.
#[derive(Clone, Debug, Default)]
struct Macro {
    cost: f64,
    steps: f64,
    /// Mass still unaccounted for (0 once solved).
    running: f64,
    /// The same, discounted: what the sweeps of a component that no run leaves, but whose
    /// steps discount, wait to fall below [`NEGLIGIBLE_MASS`] (its `running` stays 1).
    faded: f64,
    /// Longest chain of steps to an end, each cycle among running states counted once.
    depth: u64,
    /// Whether some step of a run from here discounts.
    discounted: bool,
    /// Discount-weighted end masses, in increasing state order.
    ends: Vec<(usize, f64)>,
    /// Whether some of the runs from here never end, undiscounted (they reach a cycle of
    /// running states that no run leaves and whose steps do not discount): the behavior is
    /// then no choice here, as a run worth `inf` (a minimized cost) is none.
    forever: bool,
}

/// The dynamic programme of one behavior; see the module docs.
pub struct Runs<'a> {
    sim: &'a dyn Stepper,
    ir: &'a KernelIr,
    which: usize,
    max_steps: u64,
    /// Per state, its node (numbered in discovery order), or [`NONE`].
    node_of: Vec<u32>,
    nodes: Vec<Node>,
    branches: Vec<Branch>,
    /// Per node, its macro model once its component is solved.
    solved: Vec<Option<Macro>>,
    /// Tarjan's low-link per node and whether the node is on its stack.
    low: Vec<u32>,
    on_stack: Vec<bool>,
    stack: Vec<u32>,
    /// Per node, its place among the members of the component being solved, or [`NONE`].
    slot: Vec<u32>,
    /// Scratch: a dense accumulator over states and the states it touched.
    acc: Vec<f64>,
    touched: Vec<usize>,
    buf: Vec<(usize, f64, bool)>,
    /// End entries computed so far (those of every sweep included: the work done), and the
    /// most the programme may compute.
    work: usize,
    budget: usize,
}

impl<'a> Runs<'a> {
    /// An empty programme for behavior `which` (its condition must not read `steps` or
    /// `time`; [`super::macro_step`] picks the way).
    pub fn new(sim: &'a dyn Stepper, ir: &'a KernelIr, which: usize, max_steps: u64) -> Self {
        let n = sim.num_states();
        Runs {
            sim,
            ir,
            which,
            max_steps,
            node_of: vec![NONE; n],
            nodes: Vec::new(),
            branches: Vec::new(),
            solved: Vec::new(),
            low: Vec::new(),
            on_stack: Vec::new(),
            stack: Vec::new(),
            slot: Vec::new(),
            acc: vec![0.0; n],
            touched: Vec::new(),
            buf: Vec::new(),
            work: 0,
            budget: usize::MAX,
        }
    }

    /// Stops the programme once it has computed more than `budget` end entries in all (the
    /// macro models' and those of the sweeps over cycles): from then on [`Runs::macro_step`]
    /// answers `None` and [`Runs::over_budget`] is true.
    pub fn with_budget(mut self, budget: usize) -> Self {
        self.budget = budget;
        self
    }

    /// Whether the macro models outgrew the budget (see [`Runs::with_budget`]).
    pub fn over_budget(&self) -> bool {
        self.work > self.budget
    }

    /// The macro step from `start`, or `None` where the behavior cannot start there.
    ///
    /// # Errors
    ///
    /// A failure of the stepper, or a run that has not ended (see the module docs).
    pub fn macro_step(&mut self, start: usize) -> Result<Option<MacroStep>, ModelError> {
        if self.over_budget() || !can_start(self.sim, self.ir, self.which, start, &mut self.buf)? {
            return Ok(None);
        }
        let node = self.search(start)?;
        if self.over_budget() {
            return Ok(None);
        }
        let m = self.solved[node as usize]
            .as_ref()
            .expect("the search solves every node it finds");
        if m.forever {
            return Ok(None);
        }
        if m.depth > self.max_steps {
            return Err(never_ends(self.ir, self.which, start, self.max_steps));
        }
        Ok(Some(MacroStep::from_weighted(
            start,
            m.cost,
            m.ends.iter().copied(),
            m.steps,
            m.discounted,
        )))
    }

    /// Finds (and solves) every running state reachable from `start` not found before:
    /// Tarjan's algorithm without recursion. Returns `start`'s node.
    fn search(&mut self, start: usize) -> Result<u32, ModelError> {
        if self.node_of[start] != NONE {
            return Ok(self.node_of[start]);
        }
        let root = self.discover(start)?;
        // The call stack: a node and the next of its branches to follow.
        let mut calls: Vec<(u32, usize)> = vec![(root, self.nodes[root as usize].branches.start)];
        while let Some(&(v, next)) = calls.last() {
            let vi = v as usize;
            if next < self.nodes[vi].branches.end {
                calls.last_mut().expect("not empty").1 += 1;
                let branch = self.branches[next];
                if branch.ends {
                    continue;
                }
                match self.node_of[branch.to] {
                    NONE => {
                        let w = self.discover(branch.to)?;
                        calls.push((w, self.nodes[w as usize].branches.start));
                    }
                    w if self.on_stack[w as usize] => self.low[vi] = self.low[vi].min(w),
                    _ => {}
                }
                continue;
            }
            calls.pop();
            if let Some(&(parent, _)) = calls.last() {
                let pi = parent as usize;
                self.low[pi] = self.low[pi].min(self.low[vi]);
            }
            if self.low[vi] == v {
                let at = self
                    .stack
                    .iter()
                    .rposition(|&w| w == v)
                    .expect("on the stack");
                let members = self.stack.split_off(at);
                for &w in &members {
                    self.on_stack[w as usize] = false;
                }
                self.solve_component(&members, start)?;
                if self.over_budget() {
                    // Abandoned: the caller plans this behavior another way.
                    return Ok(root);
                }
            }
        }
        Ok(root)
    }

    /// Numbers a newly found running state and records its step's branches.
    fn discover(&mut self, state: usize) -> Result<u32, ModelError> {
        let id = self.nodes.len() as u32;
        let first = self.branches.len();
        let step = behavior_step(self.sim, self.ir, self.which, state, &mut self.buf)?;
        if let Some((choice, _)) = step {
            let jumped = self.ir.choice(choice).is_some_and(|c| c.jumped);
            for &(to, p, blocked) in &self.buf {
                if p == 0.0 {
                    continue;
                }
                let last = LastStep { blocked, jumped };
                // The condition reads no counter: any step count gives the same answer.
                let ends = self.sim.terminal(to).is_some()
                    || self.sim.until(self.ir, self.which, to, last, 1)?;
                self.branches.push(Branch { to, p, ends });
            }
        }
        self.nodes.push(Node {
            state,
            step: step.map(|(_, s)| s),
            branches: first..self.branches.len(),
        });
        self.node_of[state] = id;
        self.solved.push(None);
        self.low.push(id);
        self.on_stack.push(true);
        self.slot.push(NONE);
        self.stack.push(id);
        Ok(id)
    }

    /// Solves a strongly connected component whose successors outside it are all solved.
    fn solve_component(&mut self, members: &[u32], start: usize) -> Result<(), ModelError> {
        let cyclic = members.len() > 1 || {
            let node = &self.nodes[members[0] as usize];
            self.branches[node.branches.clone()]
                .iter()
                .any(|b| !b.ends && b.to == node.state)
        };
        if !cyclic {
            let m = self.evaluate(members[0], &[]);
            self.solved[members[0] as usize] = Some(m);
            return Ok(());
        }
        for (i, &v) in members.iter().enumerate() {
            self.slot[v as usize] = i as u32;
        }
        let closed = self.is_closed(members);
        if closed && !self.discounts(members) {
            // No run leaves and nothing discounts: the runs here never end.
            for &v in members {
                self.solved[v as usize] = Some(Macro {
                    forever: true,
                    ..Macro::default()
                });
                self.slot[v as usize] = NONE;
            }
            return Ok(());
        }
        // Gauss-Seidel sweeps from zero, with the mass still running from 1.
        let mut estimates: Vec<Macro> = members
            .iter()
            .map(|_| Macro {
                running: 1.0,
                faded: 1.0,
                ..Macro::default()
            })
            .collect();
        let mut sweeps = 0;
        let still = |e: &Macro| if closed { e.faded } else { e.running };
        while estimates.iter().any(|e| still(e) > NEGLIGIBLE_MASS) {
            if sweeps == self.max_steps {
                return Err(never_ends(self.ir, self.which, start, self.max_steps));
            }
            // Forward and backward in turn (symmetric Gauss-Seidel: along a chain of
            // states that move both ways, information travels both ways each pair of sweeps).
            for k in 0..members.len() {
                let i = if sweeps % 2 == 0 {
                    k
                } else {
                    members.len() - 1 - k
                };
                let estimate = self.evaluate(members[i], &estimates);
                estimates[i] = estimate;
            }
            sweeps += 1;
            if self.over_budget() {
                return Ok(());
            }
        }
        for (&v, mut m) in members.iter().zip(estimates) {
            m.running = 0.0;
            m.faded = 0.0;
            if closed {
                // Discounted runs that never end: infinitely many steps.
                m.steps = f64::INFINITY;
            }
            self.solved[v as usize] = Some(m);
            self.slot[v as usize] = NONE;
        }
        Ok(())
    }

    /// Whether some member's step discounts (then even a run that never leaves the
    /// component has a finite discounted cost, and its running mass vanishes).
    fn discounts(&self, members: &[u32]) -> bool {
        members.iter().any(|&v| {
            self.nodes[v as usize]
                .step
                .is_some_and(|step| step.discount != 1.0)
        })
    }

    /// Whether no run can leave the component `members`: every member has a step, and no
    /// branch of one ends or leads outside.
    fn is_closed(&self, members: &[u32]) -> bool {
        members.iter().all(|&v| {
            let node = &self.nodes[v as usize];
            node.step.is_some()
                && self.branches[node.branches.clone()]
                    .iter()
                    .all(|b| !b.ends && self.slot[self.node_of[b.to] as usize] != NONE)
        })
    }

    /// The macro model of node `v` from those of its successors: solved ones from
    /// `self.solved`, members of the component being solved from `estimates` (at their
    /// `slot`). Its depth counts solved successors only.
    fn evaluate(&mut self, v: u32, estimates: &[Macro]) -> Macro {
        let node = &self.nodes[v as usize];
        let Some(step) = node.step else {
            return Macro {
                ends: vec![(node.state, 1.0)],
                ..Macro::default()
            };
        };
        let (mut cost, mut steps, mut running, mut depth) = (0.0, 0.0, 0.0, 0);
        let mut faded = 0.0;
        let mut discounted = step.discount != 1.0;
        let mut forever = false;
        for branch in &self.branches[node.branches.clone()] {
            if branch.ends {
                add(&mut self.acc, &mut self.touched, branch.to, branch.p);
                continue;
            }
            let w = self.node_of[branch.to];
            let next = match &self.solved[w as usize] {
                Some(m) => m,
                None => &estimates[self.slot[w as usize] as usize],
            };
            cost += branch.p * next.cost;
            steps += branch.p * next.steps;
            running += branch.p * next.running;
            faded += branch.p * next.faded;
            discounted |= next.discounted;
            forever |= next.forever;
            if self.solved[w as usize].is_some() {
                depth = depth.max(next.depth);
            }
            for &(s, mass) in &next.ends {
                add(&mut self.acc, &mut self.touched, s, branch.p * mass);
            }
        }
        self.work += self.touched.len();
        self.touched.sort_unstable();
        let ends = self
            .touched
            .drain(..)
            .map(|s| (s, step.discount * std::mem::take(&mut self.acc[s])))
            .collect();
        Macro {
            cost: step.cost + step.discount * cost,
            steps: 1.0 + steps,
            running,
            faded: step.discount * faded,
            depth: depth + 1,
            discounted,
            ends,
            forever,
        }
    }
}

/// Adds `mass` at `state` to the dense accumulator, noting a newly touched state.
fn add(acc: &mut [f64], touched: &mut Vec<usize>, state: usize, mass: f64) {
    if mass == 0.0 {
        return;
    }
    if acc[state] == 0.0 {
        touched.push(state);
    }
    acc[state] += mass;
}
