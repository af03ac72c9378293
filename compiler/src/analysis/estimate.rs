//! The size estimate: refuses models whose discretization, kernels or planning table would not
//! fit in memory (or that exceed a documented limit) before anything is allocated.
//!
//! Input: a checked [`Model`], the choice set it will be planned with ([`Use`]) and a memory
//! budget in bytes. Output: the [`Estimate`] and, when a quantity is over its limit or the
//! total over the budget, a diagnostic (H0035) naming the quantity, by how much it is over,
//! and the setting to change. Invariant: computed from the model alone in u128 with
//! saturation, never by materializing a range, a combination or an expression; the counts
//! mirror the lowering (`lower/flows.rs`, `lower/jumps.rs`, `lower/switches.rs`,
//! `lower/behaviors.rs`) without building it.
//!
//! What is counted (see `docs/language.md`, "Memory estimate"):
//! - states = modes x the product of the variables' value counts; `BYTES_PER_STATE` each;
//! - choices, per mode: the actions, plus (with a flow) the control-level combinations times
//!   the jump sequences (those whose guards can hold together, [`crate::chains`], the tree
//!   lowering builds from), plus per switch the product of its destination counts, plus
//!   (without a flow) the same per urgent jump, plus (under `use behaviors`/`all`) the jump
//!   sequences of each `hold` behavior's step;
//! - kernel nodes, per choice = its branches x (variables + 1) + the nodes of its guard, cost
//!   and end point (flow steps: the integrator's end point, counted exactly from the number of
//!   variable occurrences, times the interpolated axes; per jump sequence the guards, costs
//!   and resets of its jumps read at the points before them, each copying the point it
//!   reads, and the guards that can hold at its landing point); a model expression's shared
//!   values count once, each occurrence of a variable as a copy of the value that replaces it
//!   (lowering shares those too, so the count is an upper bound on the nodes built);
//!   `BYTES_PER_NODE` each plus `BYTES_PER_CHOICE` per choice (the IR, its names and the
//!   compiled code);
//! - the behaviors' planning table (under `use behaviors`/`all` with behaviors) = states x
//!   (`TABLE_BYTES_PER_STATE` + primitive choices x (`TABLE_BYTES_PER_SLOT` + `TABLE_ENDS` x
//!   12) + behaviors x `TABLE_BYTES_PER_BEHAVIOR`), assuming `TABLE_ENDS` successors per
//!   primitive choice and each behavior at the most its macro models may take
//!   (`behavior::MACRO_ENTRIES_PER_STATE` end entries per state) before it is planned step by
//!   step (which takes less).

use crate::chains::{Chain, Chains};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::{
    BehaviorBody, Boundary, ControlDomain, Domain, Model, Scheme, TExpr, TExprKind, Update, Use,
};
use crate::span::Span;

/// Bytes the solver keeps per state: value, snapshot copy, policy, plus a second value
/// array for interval iteration.
pub const BYTES_PER_STATE: u128 = 8 + 8 + 4 + 8;

/// Default memory budget: 8 GiB.
pub const DEFAULT_BUDGET: u128 = 8 << 30;

/// Most jumps one instant may chain after a flow step (see [`crate::chains`]).
pub use crate::chains::MAX_JUMP_CHAIN;

/// Most levels (or set members) one control may have.
pub const MAX_CONTROL_LEVELS: u128 = 10_000;

/// Most choices one mode may lower into.
pub const MAX_CHOICES_PER_MODE: u128 = 100_000;

/// Most kernel expression nodes the whole model may lower into.
pub const MAX_KERNEL_NODES: u128 = 200_000_000;

/// Bytes per kernel expression node: the IR node, the compiled code it becomes and the code
/// generator's working memory (calibrated on `examples/gearbox.hyb` with 200 control levels:
/// about 1.6 million estimated nodes, 1.8 GB measured).
pub const BYTES_PER_NODE: u128 = 1200;

/// Bytes per choice beyond its nodes: its name, compiled function and tables.
pub const BYTES_PER_CHOICE: u128 = 4096;

/// Bytes per state of the planning table (`behavior::PlanningModel`): the terminal value and
/// the start of its row.
pub const TABLE_BYTES_PER_STATE: u128 = 16 + 8;

/// Bytes per allowed (state, choice) pair of the planning table where no two pairs share a
/// shape (the most it takes): its shape's index, the shape (choice, cost, discount, first
/// probability and count) and its entry in the index of shapes while the table is built
/// (each successor 12 more: a `u32` state, an `f64` probability).
pub const TABLE_BYTES_PER_SLOT: u128 = 4 + 32 + 20;

/// The assumed average number of successors of a primitive choice in the planning table.
pub const TABLE_ENDS: u128 = 4;

/// Bytes per state and behavior: at most 16 end entries per state (the budget of macro
/// models) of 44 bytes each while they are built (the programme's entry, the macro step's and
/// the table's); planning step by step takes about 230 (a running state with its pair and
/// three successors, the hop to it, and the search's lists).
pub const TABLE_BYTES_PER_BEHAVIOR: u128 = 16 * 44;

/// The discretization's size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Estimate {
    /// Modes x grid points x int values (before removing forbidden states).
    pub states: u128,
    /// Bytes of the solver's per-state arrays.
    pub state_bytes: u128,
    /// The choices lowering builds (primitive and behavior steps), all modes.
    pub choices: u128,
    /// The mode with the most choices, and how many.
    pub largest_mode: (usize, u128),
    /// Kernel expression nodes.
    pub nodes: u128,
    /// Bytes of the kernels (IR and compiled code).
    pub kernel_bytes: u128,
    /// Bytes of the behaviors' planning table (0 when it is not built).
    pub table_bytes: u128,
    /// Everything.
    pub bytes: u128,
}

/// `(nodes, occurrences of each state variable)`.
fn shape(e: &TExpr, n: usize) -> (u128, Vec<u128>) {
    let mut occ = vec![0u128; n];
    let mut total = 0u128;
    e.visit(&mut |x| {
        total += 1;
        if let TExprKind::State(i) = x.kind
            && let Some(o) = occ.get_mut(i)
        {
            *o += 1;
        }
    });
    (total, occ)
}

/// The nodes of `shape` with each variable replaced by an expression of `at[v]` nodes.
fn substituted((total, occ): &(u128, Vec<u128>), at: &[u128]) -> u128 {
    occ.iter().zip(at).fold(*total, |acc, (o, a)| {
        acc.saturating_add(o.saturating_mul(a.saturating_sub(1)))
    })
}

/// The nodes of each variable's value over grid coordinates (`lo + step * index` for a real
/// one).
fn grid_values(model: &Model) -> Vec<u128> {
    model
        .states
        .iter()
        .map(|s| match s.domain {
            Domain::Real { .. } => 5,
            Domain::Int { .. } => 1,
        })
        .collect()
}

/// The levels of a control.
pub fn control_levels(d: &ControlDomain) -> u128 {
    match d {
        ControlDomain::Real { levels, .. } => u128::from(*levels).max(2),
        ControlDomain::Set(v) => v.len() as u128,
    }
}

/// The destinations a switch (or urgent jump) expands into (as `lower::switches`).
fn destinations(model: &Model, sw: &crate::model::Jump) -> u128 {
    sw.resets.iter().fold(1u128, |acc, (v, u)| {
        let k = match u {
            Update::Expr(_) => 1,
            Update::OneOf(es) => es.len() as u128,
            Update::Any(..) => model.states[*v].domain.count(),
        };
        acc.saturating_mul(k)
    })
}

/// Nodes of a switch choice (guard, cost, resets over grid coordinates, and its branches).
fn switch_nodes(model: &Model, sw: &crate::model::Jump, at: &[u128]) -> u128 {
    let n = model.states.len();
    let sub = |e: &TExpr| substituted(&shape(e, n), at);
    let mut total = sw
        .guard
        .as_ref()
        .map_or(1, sub)
        .saturating_add(sw.cost.as_ref().map_or(1, sub));
    let mut moved = 0u32;
    for (v, u) in &sw.resets {
        match u {
            Update::Expr(e) => {
                total = total.saturating_add(sub(e).saturating_mul(6));
                if matches!(model.states[*v].domain, Domain::Real { .. }) {
                    moved += 1;
                }
            }
            Update::OneOf(es) => {
                total =
                    total.saturating_add(es.iter().map(sub).max().unwrap_or(1).saturating_mul(6))
            }
            Update::Any(a, b) => {
                total = total.saturating_add(
                    sub(a)
                        .saturating_add(sub(b))
                        .saturating_mul(2)
                        .saturating_add(6),
                )
            }
        }
    }
    let branches = 1u128 << moved.min(100);
    total.saturating_add(branches.saturating_mul(n as u128 + 1))
}

/// The end point of one flow step (nodes per variable), as `lower::grid::integrate` builds it
/// from the grid values `x`.
fn end_point(scheme: Scheme, x: &[u128], rhs: &[Option<(u128, Vec<u128>)>]) -> Vec<u128> {
    let f = |at: &[u128]| -> Vec<Option<u128>> {
        rhs.iter()
            .map(|r| r.as_ref().map(|r| substituted(r, at)))
            .collect()
    };
    let shift = |at: &[u128], k: &[Option<u128>]| -> Vec<u128> {
        at.iter()
            .zip(k)
            .map(|(a, k)| k.map_or(*a, |k| a.saturating_add(k).saturating_add(3)))
            .collect()
    };
    let stages = match scheme {
        Scheme::Euler => 1,
        Scheme::Rk2 => 2,
        Scheme::Rk4 => 4,
    };
    let mut ks = vec![f(x)];
    for _ in 1..stages {
        let last = ks.last().cloned().unwrap_or_default();
        ks.push(f(&shift(x, &last)));
    }
    let avg: Vec<Option<u128>> = (0..x.len())
        .map(|v| {
            ks.iter().try_fold(0u128, |acc, k| {
                k[v].map(|k| acc.saturating_add(k).saturating_add(2))
            })
        })
        .collect();
    shift(x, &avg)
}

/// The choices and kernel nodes of mode `mi` for planning with `use_`.
fn mode_size(model: &Model, mi: usize, use_: Use) -> (u128, u128) {
    let mode = &model.modes[mi];
    let n = model.states.len();
    let at = grid_values(model);
    let sub = |e: &TExpr, p: &[u128]| substituted(&shape(e, n), p);
    let mut choices = 0u128;
    let mut total = 0u128;
    // Actions.
    let running = mode.running.as_ref().map_or(1, |e| sub(e, &at));
    for a in &mode.actions {
        choices += 1;
        let mut k = running.saturating_add(a.guard.as_ref().map_or(1, |e| sub(e, &at)));
        k = k.saturating_add(a.cost.as_ref().map_or(1, |e| sub(e, &at)));
        for b in &a.branches {
            k = k
                .saturating_add(sub(&b.probability, &at))
                .saturating_add(n as u128);
            for (_, u) in &b.updates {
                if let Update::Expr(e) = u {
                    k = k.saturating_add(sub(e, &at));
                }
            }
        }
        total = total.saturating_add(k);
    }
    // Flow steps: per control combination, per jump sequence that can happen.
    if !mode.flow.is_empty() {
        let dt = crate::chains::time_step(model).unwrap_or(f64::INFINITY);
        let chains = crate::chains::chains(model, mi, dt, MAX_CHOICES_PER_MODE);
        let mut used = vec![false; model.controls.len()];
        let mut mark = |e: &TExpr| {
            e.visit(&mut |x| {
                if let TExprKind::Control(j) = x.kind
                    && let Some(u) = used.get_mut(j)
                {
                    *u = true
                }
            })
        };
        for (_, e) in &mode.flow {
            mark(e);
        }
        if let Some(r) = &mode.running {
            mark(r);
        }
        let combos = model
            .controls
            .iter()
            .zip(&used)
            .filter(|(_, u)| **u)
            .fold(1u128, |acc, (c, _)| {
                acc.saturating_mul(control_levels(&c.domain))
            });
        let steps = flow_step_nodes(model, mi, &chains, &at);
        let mut kinds = combos;
        if use_ != Use::Actions {
            for b in &model.behaviors {
                if let BehaviorBody::Hold {
                    mode: m, horizon, ..
                } = &b.body
                    && m.is_none_or(|m| m == mi)
                {
                    // A law over `time`: one flow step per step of its run.
                    let phases = horizon.map_or(Some(1), |h| crate::chains::schedule_len(h, dt));
                    kinds = kinds
                        .saturating_add(u128::from(phases.unwrap_or(crate::chains::MAX_SCHEDULE)));
                }
            }
        }
        choices = choices.saturating_add(kinds.saturating_mul(chains.count));
        total = total.saturating_add(kinds.saturating_mul(steps));
    }
    // Switches, and the urgent jumps of a mode without a flow.
    let urgent: &[crate::model::Jump] = if mode.flow.is_empty() {
        &mode.jumps
    } else {
        &[]
    };
    for sw in mode.switches.iter().chain(urgent) {
        let c = destinations(model, sw);
        choices = choices.saturating_add(c);
        total = total.saturating_add(c.saturating_mul(switch_nodes(model, sw, &at)));
    }
    (choices, total)
}

/// Nodes of the choices of one flow step of mode `mi`, one per jump sequence of `chains`:
/// the end point of the integrator, then per sequence the guards, resets and costs of its
/// jumps read at the points before them (each copies the point it reads, as lowering builds
/// it), and at its landing point the other jumps' guards, the interpolation of each branch,
/// the domain and invariant checks; plus the running cost.
fn flow_step_nodes(model: &Model, mi: usize, chains: &Chains, at: &[u128]) -> u128 {
    let mode = &model.modes[mi];
    let n = model.states.len();
    let mut rhs: Vec<Option<(u128, Vec<u128>)>> = vec![None; n];
    for (v, e) in &mode.flow {
        if let Some(r) = rhs.get_mut(*v) {
            *r = Some(shape(e, n));
        }
    }
    let mut end = end_point(model.solve.scheme, at, &rhs);
    // A `clamp` or `periodic` axis brings the end back (`lower::grid::bound`): a clamp reads
    // the end once, a wrap twice.
    for (v, _) in &mode.flow {
        if let (Some(e), Some(s)) = (end.get_mut(*v), model.states.get(*v))
            && let Domain::Real { boundary, .. } = s.domain
        {
            *e = match boundary {
                Boundary::Constrained => *e,
                Boundary::Clamp => e.saturating_add(3),
                Boundary::Periodic => e.saturating_mul(2).saturating_add(8),
            };
        }
    }
    let mut moved = vec![false; n];
    for (v, _) in &mode.flow {
        if let Some(m) = moved.get_mut(*v) {
            *m = true;
        }
    }
    let running = mode
        .running
        .as_ref()
        .map_or(1, |e| substituted(&shape(e, n), at));
    let landing = Landing {
        mode: mi,
        point: end,
        moved,
        prefix: running,
    };
    sequence_nodes(model, &landing, (&chains.can_follow, &chains.roots))
}

/// Where a jump sequence has got to: its mode, the nodes of each variable's value there and
/// whether it moved, and the nodes of the sequence so far (guards, costs, the running cost).
struct Landing {
    mode: usize,
    point: Vec<u128>,
    moved: Vec<bool>,
    prefix: u128,
}

/// The nodes of the choice of the sequence that ends at `here` plus those of the sequences
/// that go on through `chains`; the guards of the jumps in `can_follow` are read there.
fn sequence_nodes(
    model: &Model,
    here: &Landing,
    (can_follow, chains): (&[usize], &[Chain]),
) -> u128 {
    let n = model.states.len();
    let mode = &model.modes[here.mode];
    let sub = |e: &TExpr| substituted(&shape(e, n), &here.point);
    let holds: Vec<u128> = mode
        .jumps
        .iter()
        .enumerate()
        .map(|(ji, j)| {
            if can_follow.contains(&ji) {
                j.guard.as_ref().map_or(1, sub)
            } else {
                0
            }
        })
        .collect();
    let real_moved =
        |v: usize| here.moved[v] && matches!(model.states[v].domain, Domain::Real { .. });
    let moved_total = (0..n)
        .filter(|&v| here.moved[v])
        .fold(0u128, |acc, v| acc.saturating_add(here.point[v]));
    let branches = 1u128 << (0..n).filter(|&v| real_moved(v)).count().min(100);
    let mut k = here
        .prefix
        .saturating_add(
            holds
                .iter()
                .filter(|h| **h > 0)
                .fold(0u128, |a, h| a.saturating_add(h + 2)),
        )
        .saturating_add(moved_total.saturating_mul(branches.saturating_mul(3).saturating_add(3)))
        .saturating_add(branches.saturating_mul(n as u128 + 1))
        .saturating_add(mode.invariant.as_ref().map_or(1, sub));
    for c in chains {
        let j = &mode.jumps[c.jump];
        let mut next = Landing {
            mode: c.mode,
            point: here.point.clone(),
            moved: here.moved.clone(),
            prefix: here
                .prefix
                .saturating_add(holds[c.jump].saturating_mul(2))
                .saturating_add(j.cost.as_ref().map_or(1, sub)),
        };
        for (v, u) in &j.resets {
            if let Update::Expr(e) = u {
                next.point[*v] = sub(e);
                next.moved[*v] = true;
            }
        }
        k = k.saturating_add(sequence_nodes(model, &next, (&c.can_follow, &c.children)));
    }
    k
}

/// Computes the estimate for planning with `use_`.
pub fn estimate(model: &Model, use_: Use) -> Estimate {
    let per_mode = model
        .states
        .iter()
        .fold(1u128, |acc, s| acc.saturating_mul(s.domain.count()));
    let states = per_mode.saturating_mul(model.modes.len() as u128);
    let mut choices = 0u128;
    let mut node_count = 0u128;
    let mut largest_mode = (0, 0);
    for mi in 0..model.modes.len() {
        let (c, k) = mode_size(model, mi, use_);
        choices = choices.saturating_add(c);
        node_count = node_count.saturating_add(k);
        if c > largest_mode.1 {
            largest_mode = (mi, c);
        }
    }
    let kernel_bytes = node_count
        .saturating_mul(BYTES_PER_NODE)
        .saturating_add(choices.saturating_mul(BYTES_PER_CHOICE));
    let table_bytes = if use_ != Use::Actions && !model.behaviors.is_empty() {
        let k = if use_ == Use::Behaviors { 0 } else { choices };
        let slot = TABLE_BYTES_PER_SLOT + TABLE_ENDS * 12;
        let behaviors = (model.behaviors.len() as u128).saturating_mul(TABLE_BYTES_PER_BEHAVIOR);
        let per_state = TABLE_BYTES_PER_STATE
            .saturating_add(k.saturating_mul(slot))
            .saturating_add(behaviors);
        states.saturating_mul(per_state)
    } else {
        0
    };
    let state_bytes = states.saturating_mul(BYTES_PER_STATE);
    Estimate {
        states,
        state_bytes,
        choices,
        largest_mode,
        nodes: node_count,
        kernel_bytes,
        table_bytes,
        bytes: state_bytes
            .saturating_add(kernel_bytes)
            .saturating_add(table_bytes),
    }
}

/// Human-readable bytes.
pub fn show_bytes(b: u128) -> String {
    const UNITS: [&str; 7] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// `x` times over `limit`, for a message ("3.2 times").
fn times(x: u128, limit: u128) -> String {
    format!("{:.1} times", x as f64 / limit.max(1) as f64)
}

/// The diagnostic for a model over a limit or the budget (planning with its own `use`), if
/// it is.
pub fn check_size(model: &Model, budget: u128) -> Option<Diagnostic> {
    check_size_for(model, model.solve.use_, budget)
}

/// The diagnostic for a model over a limit or the budget when planned with `use_`, if it is.
pub fn check_size_for(model: &Model, use_: Use, budget: u128) -> Option<Diagnostic> {
    // Limits that hold whatever the budget, first: they bound the work of the estimate's
    // own callers and name the culprit directly.
    for c in &model.controls {
        let levels = control_levels(&c.domain);
        if levels > MAX_CONTROL_LEVELS {
            let help = match c.domain {
                ControlDomain::Real { .. } => format!(
                    "use fewer levels: `solve {{ control {}: N }}` with N at most {MAX_CONTROL_LEVELS}",
                    c.name
                ),
                ControlDomain::Set(_) => {
                    format!("give `{}` at most {MAX_CONTROL_LEVELS} values", c.name)
                }
            };
            return Some(
                Diagnostic::error(
                    codes::TOO_LARGE,
                    format!(
                        "control `{}` has {levels} levels, {} the limit of {MAX_CONTROL_LEVELS} levels per control",
                        c.name,
                        times(levels, MAX_CONTROL_LEVELS)
                    ),
                    c.span,
                )
                .with_label(format!("{levels} levels"))
                .with_help(help),
            );
        }
    }
    let e = estimate(model, use_);
    let (mi, per_mode) = e.largest_mode;
    if per_mode > MAX_CHOICES_PER_MODE {
        let mode = &model.modes[mi];
        return Some(
            Diagnostic::error(
                codes::TOO_LARGE,
                format!(
                    "mode `{}` would lower into {per_mode} choices, {} the limit of {MAX_CHOICES_PER_MODE} choices per mode",
                    mode.name,
                    times(per_mode, MAX_CHOICES_PER_MODE)
                ),
                mode.span,
            )
            .with_label(format!(
                "{} control-level combinations and jump sequences",
                per_mode
            ))
            .with_help(
                "use fewer control levels, fewer jumps whose guards can hold together (each sequence of up to 4 jumps after a flow step is a choice), or fewer destinations in switches",
            ),
        );
    }
    if e.nodes > MAX_KERNEL_NODES {
        return Some(
            Diagnostic::error(
                codes::TOO_LARGE,
                format!(
                    "the kernels would have about {} expression nodes, {} the limit of {MAX_KERNEL_NODES}",
                    e.nodes,
                    times(e.nodes, MAX_KERNEL_NODES)
                ),
                model.modes[mi].span,
            )
            .with_label(format!("mode `{}` has the most choices", model.modes[mi].name))
            .with_help("use fewer control levels or jumps, smaller expressions, or `scheme euler`"),
        );
    }
    if e.bytes <= budget {
        return None;
    }
    let over = format!(
        "over the limit of {} ({})",
        show_bytes(budget),
        times(e.bytes, budget)
    );
    let parts = format!(
        "states {}, kernels {}, planning table {}",
        show_bytes(e.state_bytes),
        show_bytes(e.kernel_bytes),
        show_bytes(e.table_bytes)
    );
    if e.state_bytes >= e.kernel_bytes && e.state_bytes >= e.table_bytes {
        // The axis with the most values is the one to shrink.
        let big = model.states.iter().max_by_key(|s| s.domain.count())?;
        let help = match big.domain {
            Domain::Real { .. } => {
                format!("use fewer grid points: `solve {{ grid {}: N }}`", big.name)
            }
            Domain::Int { .. } => format!(
                "narrow the range of `{}` (or lower the constant it uses, e.g. with `--set`)",
                big.name
            ),
        };
        return Some(
            Diagnostic::error(
                codes::TOO_LARGE,
                format!(
                    "the discretized state space has {} states and the model needs about {} ({parts}), {over}",
                    e.states,
                    show_bytes(e.bytes),
                ),
                big.span,
            )
            .with_label(format!("`{}` has {} values", big.name, big.domain.count()))
            .with_help(help),
        );
    }
    if e.table_bytes >= e.kernel_bytes {
        let span = model.behaviors.first().map_or(Span::default(), |b| b.span);
        return Some(
            Diagnostic::error(
                codes::TOO_LARGE,
                format!(
                    "the behaviors' planning table ({} states x {} choices) needs about {} (the model about {}: {parts}), {over}",
                    e.states,
                    if use_ == Use::Behaviors { 0 } else { e.choices } + model.behaviors.len() as u128,
                    show_bytes(e.table_bytes),
                    show_bytes(e.bytes),
                ),
                span,
            )
            .with_label("planned over every state")
            .with_help("use fewer grid points, `use behaviors` instead of `use all`, or `use actions`"),
        );
    }
    Some(
        Diagnostic::error(
            codes::TOO_LARGE,
            format!(
                "the kernels ({} choices, about {} expression nodes) need about {} (the model about {}: {parts}), {over}",
                e.choices,
                e.nodes,
                show_bytes(e.kernel_bytes),
                show_bytes(e.bytes),
            ),
            model.modes[mi].span,
        )
        .with_label(format!("mode `{}` has {per_mode} choices", model.modes[mi].name))
        .with_help("use fewer control levels or jumps, or smaller expressions"),
    )
}
