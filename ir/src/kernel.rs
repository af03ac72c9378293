//! The kernel IR: a model discretized on a state-space layout, as the Bellman kernels, the
//! interpreter, the PRISM export and the behaviors see it.
//!
//! Input: built by lowering (`hybridc_compiler::lower`). Output: read by the JIT
//! (`hybridc-jit`), the [`crate::interp::Interpreter`], behaviors, learning and export.
//! Invariants: state index = mode * per_mode + mixed-radix index of the variables, the last
//! variable varying fastest; every expression is a [`GExpr`], over grid coordinates (a real
//! variable's coordinate is its grid index, an int variable's its value); `choices` are
//! grouped by mode; the flow steps of `hold` behaviors follow in `behavior_steps`, with ids
//! after every choice's; every branch's `updates` gives the new coordinate of every variable
//! (unchanged ones read themselves).

use crate::build::{add, compare, real, sub};
use crate::expr::{GExpr, GExprKind, Memo, NameTable, Sub, TExpr, TExprKind, Type, ValueSpace};
use crate::ops::{BinOp, Sense};
use std::sync::Arc;

/// What happens to a real state variable whose new value (a flow step's end, a reset)
/// leaves its interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Boundary {
    /// The move is not allowed (a state constraint): the default.
    #[default]
    Constrained,
    /// `clamp`: the value saturates at the nearer end.
    Clamp,
    /// `periodic`: the value wraps into `[lo, hi)`; `hi` is the same point as `lo`.
    Periodic,
}

impl Boundary {
    /// The modifier as written after the interval (`""` for the default).
    pub fn word(self) -> &'static str {
        match self {
            Boundary::Constrained => "",
            Boundary::Clamp => "clamp",
            Boundary::Periodic => "periodic",
        }
    }

    /// The value `x` after this boundary on `[lo, hi]`, in f64 (the simulator's and the
    /// dynamics' version of the kernels' [`Boundary`] expressions): clamped onto the
    /// interval, or wrapped into `[lo, hi)` as `lo + rem_euclid(x - lo, hi - lo)` (a result
    /// that rounds to `hi` is `lo`; a value already in `[lo, hi)` stays as it is, bit for
    /// bit); unchanged when constrained. A NaN stays NaN.
    pub fn apply(self, x: f64, lo: f64, hi: f64) -> f64 {
        match self {
            Boundary::Constrained => x,
            Boundary::Clamp => {
                if x < lo {
                    lo
                } else if x > hi {
                    hi
                } else {
                    x
                }
            }
            Boundary::Periodic if lo <= x && x < hi => x,
            Boundary::Periodic => {
                let w = lo + (x - lo).rem_euclid(hi - lo);
                if w >= hi { lo } else { w }
            }
        }
    }
}

/// The coordinates of a real axis: value at index `i` is `lo + step * i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RealAxis {
    /// Low end.
    pub lo: f64,
    /// Grid spacing: `(hi - lo) / (points - 1)`, or `(hi - lo) / points` on a periodic axis
    /// (whose `hi` is `lo` again and has no grid point of its own).
    pub step: f64,
    /// Grid points.
    pub points: u64,
    /// What a value leaving the interval does.
    pub boundary: Boundary,
}

impl RealAxis {
    /// The high end of the interval: the last grid point, or on a periodic axis the point one
    /// step after it (the same point as `lo`).
    pub fn hi(&self) -> f64 {
        match self.boundary {
            Boundary::Periodic => self.lo + self.step * self.points as f64,
            _ => self.lo + self.step * (self.points - 1) as f64,
        }
    }
}

/// The names that the IR's indices refer to.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Names {
    /// State variables in declaration order.
    pub states: Vec<String>,
    /// Controls in declaration order.
    pub controls: Vec<String>,
    /// Modes in declaration order.
    pub modes: Vec<String>,
}

impl NameTable for Names {
    fn state_name(&self, i: usize) -> &str {
        &self.states[i]
    }
    fn control_name(&self, i: usize) -> &str {
        &self.controls[i]
    }
    fn mode_name(&self, i: usize) -> &str {
        &self.modes[i]
    }
}

/// One axis of the layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The variable's name.
    pub name: String,
    /// Its lowest value.
    pub lo: i64,
    /// Its number of values.
    pub count: u64,
    /// Index distance between neighbouring values.
    pub stride: u64,
    /// For a real variable, its grid (the axis then holds grid indices `0..count`).
    pub real: Option<RealAxis>,
}

impl Axis {
    /// The value at (integer) coordinate `v` as text: for a real axis the grid point as the
    /// grid's own decimal ([`crate::num::grid_point`]: `0.3`, not `0.30000000000000004`).
    pub fn show(&self, v: i64) -> String {
        match &self.real {
            Some(r) => crate::num::grid_point(r, v),
            None => v.to_string(),
        }
    }
}

/// The mixed-radix layout of the state space.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Mode names (index = mode number).
    pub modes: Vec<String>,
    /// One axis per state variable, in declaration order.
    pub axes: Vec<Axis>,
    /// States per mode.
    pub per_mode: u64,
    /// All states (modes x per_mode).
    pub num_states: u64,
}

impl Layout {
    /// Decodes a state index into (mode, variable values).
    pub fn decode(&self, s: u64) -> (usize, Vec<i64>) {
        let mode = (s / self.per_mode) as usize;
        let r = s % self.per_mode;
        let vals = self
            .axes
            .iter()
            .map(|a| a.lo + ((r / a.stride) % a.count) as i64)
            .collect();
        (mode, vals)
    }

    /// Encodes (mode, values) as a state index; `None` when a value is out of range.
    pub fn encode(&self, mode: usize, vals: &[i64]) -> Option<u64> {
        let mut s = mode as u64 * self.per_mode;
        for (a, v) in self.axes.iter().zip(vals) {
            let off = v.checked_sub(a.lo)?;
            if off < 0 || off as u64 >= a.count {
                return None;
            }
            s += off as u64 * a.stride;
        }
        Some(s)
    }

    /// The state's display name, `(x=3, z=2)` with the mode first when there are several.
    pub fn state_name(&self, s: u64) -> String {
        let (m, vals) = self.decode(s);
        let mut parts: Vec<String> = Vec::new();
        if self.modes.len() > 1 {
            parts.push(format!("mode={}", self.modes[m]));
        }
        parts.extend(
            self.axes
                .iter()
                .zip(&vals)
                .map(|(a, v)| format!("{}={}", a.name, a.show(*v))),
        );
        format!("({})", parts.join(", "))
    }
}

/// One branch of a choice.
#[derive(Clone, Debug, PartialEq)]
pub struct BranchIr {
    /// Its probability (real).
    pub probability: GExpr,
    /// The mode it lands in.
    pub to_mode: usize,
    /// The new value of every variable (int), evaluated on the old state.
    pub updates: Vec<GExpr>,
}

/// What kind of model element a choice comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChoiceKind {
    /// A discrete action.
    Action,
    /// A flow step at fixed control levels.
    Flow,
    /// A controlled switch.
    Switch,
}

/// One choice: allowed in one mode where its guard holds.
#[derive(Clone, Debug, PartialEq)]
pub struct ChoiceIr {
    /// Display name (`up`, `switch:to_on`).
    pub name: String,
    /// Action or switch.
    pub kind: ChoiceKind,
    /// The mode it belongs to.
    pub mode: usize,
    /// Where it is allowed (bool).
    pub guard: GExpr,
    /// Immediate cost (real): the action's cost plus the mode's running cost.
    pub cost: GExpr,
    /// Discount of its successors' values.
    pub discount: f64,
    /// Its branches.
    pub branches: Vec<BranchIr>,
    /// True when some probability is not a constant (checked to sum to 1 at run time).
    pub dynamic_probabilities: bool,
    /// True for a flow step that ends with autonomous jumps (the `jumped` condition term).
    pub jumped: bool,
    /// True when the branches are the corners of an interpolation (a flow step, a reset of
    /// real variables): the Bellman update reads them through
    /// [`hybridc_runtime::renormalized_mean`], so that an infeasible corner is dropped and the
    /// rest renormalized instead of making the whole step infeasible.
    pub renormalized: bool,
}

/// Per mode: which states exist and which are targets.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeIr {
    /// The state is a start state: a `start` line holds there (bool). Every state where
    /// there is no `start` line.
    pub start: GExpr,
    /// The state exists (not forbidden, inside the invariant) (bool).
    pub exists: GExpr,
    /// The state is a target (bool).
    pub target: GExpr,
    /// The terminal value at a target (real).
    pub terminal: GExpr,
    /// Indices into `choices` of this mode's choices.
    pub choices: std::ops::Range<usize>,
}

/// The kernel IR of a whole model.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelIr {
    /// The model's name.
    pub name: String,
    /// The time step of flows (`None` without flows).
    pub dt: Option<f64>,
    /// Minimize or maximize.
    pub sense: Sense,
    /// The layout.
    pub layout: Layout,
    /// Per mode.
    pub modes: Vec<ModeIr>,
    /// All choices, grouped by mode.
    pub choices: Vec<ChoiceIr>,
    /// The steps of `hold` behaviors: flow steps under a feedback law, which the planner does
    /// not choose on their own. Their choice ids follow the choices' (`choices.len() + i`).
    pub behavior_steps: Vec<ChoiceIr>,
    /// The behaviors the planner may use (empty under `use actions`).
    pub behaviors: Vec<BehaviorIr>,
    /// Whether the planner may use the primitive choices (not under `use behaviors`).
    pub primitives: bool,
    /// The names of state variables, controls and modes, for printing expressions.
    pub names: Names,
}

impl KernelIr {
    /// The IR of this model's stay-probability model (`hybridc_runtime::feasible`): the same
    /// states and primitive choices, each paying `1 - discount` instead of its cost and never
    /// renormalized, and a last choice `give up` in each mode (worth 0: discount 0, staying);
    /// targets worth 1; maximized; no behaviors. Its value at a state is the largest
    /// probability that the interpolation chain reaches a target or leaks through a discount
    /// before it is stuck, which decides the state-constrained feasible set.
    pub fn stay_probability(&self) -> KernelIr {
        let mut choices = Vec::new();
        let mut modes = self.modes.clone();
        let vars = self.layout.axes.len();
        for (mi, mode) in modes.iter_mut().enumerate() {
            let first = choices.len();
            for c in &self.choices[mode.choices.clone()] {
                choices.push(ChoiceIr {
                    cost: real(1.0 - c.discount),
                    renormalized: false,
                    ..c.clone()
                });
            }
            choices.push(ChoiceIr {
                name: "give up".into(),
                kind: ChoiceKind::Action,
                mode: mi,
                guard: crate::build::boolean(true),
                cost: real(0.0),
                discount: 0.0,
                branches: vec![BranchIr {
                    probability: real(1.0),
                    to_mode: mi,
                    updates: (0..vars)
                        .map(|i| GExpr::new(GExprKind::State(crate::expr::Coord(i)), Type::Int))
                        .collect(),
                }],
                dynamic_probabilities: false,
                jumped: false,
                renormalized: false,
            });
            mode.choices = first..choices.len();
            mode.terminal = real(1.0);
        }
        KernelIr {
            name: format!("{} (stay probability)", self.name),
            sense: Sense::Maximize,
            modes,
            choices,
            behavior_steps: Vec::new(),
            behaviors: Vec::new(),
            primitives: true,
            ..self.clone()
        }
    }

    /// Whether some planner choice is interpolated ([`ChoiceIr::renormalized`]): the model
    /// then has a state-constrained feasible set, found by its [`KernelIr::stay_probability`].
    pub fn has_interpolated(&self) -> bool {
        self.choices.iter().any(|c| c.renormalized)
    }

    /// The choice with id `id`: one of `choices`, or one of `behavior_steps` after them.
    pub fn choice(&self, id: usize) -> Option<&ChoiceIr> {
        self.choices
            .get(id)
            .or_else(|| self.behavior_steps.get(id - self.choices.len()))
    }

    /// The length of a row of the layout for the row sweep orders: the number of values of
    /// the last state variable when there are two or more (1, no rows, otherwise: a 1-D
    /// layout gains little from them and saves compiling a second Bellman function).
    pub fn row_len(&self) -> usize {
        match self.layout.axes.as_slice() {
            [_, .., last] => last.count as usize,
            _ => 1,
        }
    }

    /// Choice ids in use: the choices and the behaviors' steps.
    pub fn num_step_ids(&self) -> usize {
        self.choices.len() + self.behavior_steps.len()
    }
}

/// A behavior, lowered: `repeat ACTION until COND` or `hold CONTROL = LAW until COND`.
#[derive(Clone, Debug, PartialEq)]
pub struct BehaviorIr {
    /// Its name.
    pub name: String,
    /// Initiation set (bool).
    pub guard: GExpr,
    /// Per mode, the choice ids the behavior steps with: the repeated action, or the flow
    /// steps of a feedback law (one per sequence of jumps at the step's end, their guards
    /// mutually exclusive). At each state the first one allowed is taken; where none is,
    /// the behavior cannot start or continue.
    pub steps: Vec<Vec<usize>>,
    /// For a law over `time`: per step of the run (`k` steps taken before it), per mode, the
    /// choice ids of that step (the law at time `k * step_time`); `steps` is the first. Empty
    /// for a law that does not read `time`.
    pub schedule: Vec<Vec<Vec<usize>>>,
    /// The time one step takes, for the `time` condition term: 1 for `repeat`, `dt` for
    /// `hold`.
    pub step_time: f64,
    /// Termination condition, evaluated after each step (may use condition terms).
    pub until: GExpr,
}

impl BehaviorIr {
    /// The step choices in `mode` after `k` steps of the run: `steps`, or the schedule's
    /// `k`-th (its last past the end, where the run has ended by its time bound).
    pub fn steps_at(&self, mode: usize, k: u64) -> &[usize] {
        match self.schedule.len() {
            0 => &self.steps[mode],
            n => &self.schedule[usize::try_from(k).unwrap_or(usize::MAX).min(n - 1)][mode],
        }
    }
}

/// A value-space condition as the grid sees it: each comparison of reals that reads a real
/// variable widened by a billionth of the finest cell among the real variables it reads, so
/// that a grid point whose coordinate `lo + step * i` rounds (0.30000000000000004) still
/// satisfies `x == 0.3`. Start sets (lowering) and targets reached off the grid
/// (`hybridc simulate`) use it. `reals[i]` is variable `i`'s real axis.
pub fn within_cells(e: &TExpr, reals: &[Option<RealAxis>]) -> TExpr {
    within_cells_in(e, reals, &mut Memo::new())
}

fn within_cells_in(
    e: &TExpr,
    reals: &[Option<RealAxis>],
    memo: &mut Memo<Sub<ValueSpace>>,
) -> TExpr {
    let mut rec = |x: &Sub<ValueSpace>| memo.get(x, |m, x| Arc::new(within_cells_in(x, reals, m)));
    let TExprKind::Binary(op, a, b) = &e.kind else {
        return TExpr {
            kind: e.kind.map_children(&mut rec),
            ..e.clone()
        };
    };
    let mut cell = f64::INFINITY;
    if op.is_comparison() && a.ty == Type::Real && b.ty == Type::Real {
        e.visit(&mut |y| {
            if let TExprKind::State(i) = y.kind
                && let Some(r) = reals[i]
            {
                cell = cell.min(r.step);
            }
        });
    }
    let (op, a, b) = (*op, rec(a), rec(b));
    if !cell.is_finite() {
        return TExpr {
            kind: TExprKind::Binary(op, a, b),
            ..e.clone()
        };
    }
    // The operands as nodes: a shallow copy, whose operands stay shared.
    let (a, b) = (Arc::unwrap_or_clone(a), Arc::unwrap_or_clone(b));
    let eps = real(cell * 1e-9);
    let abs = |d: TExpr| TExpr::new(TExprKind::call(crate::expr::Func::Abs, [d]), Type::Real);
    match op {
        BinOp::Eq => compare(BinOp::Le, abs(sub(a, b)), eps),
        BinOp::Ne => compare(BinOp::Gt, abs(sub(a, b)), eps),
        BinOp::Le | BinOp::Lt => {
            let eps = if op == BinOp::Le {
                eps
            } else {
                real(-cell * 1e-9)
            };
            compare(op, a, add(b, eps))
        }
        _ => {
            let eps = if op == BinOp::Ge {
                eps
            } else {
                real(-cell * 1e-9)
            };
            compare(op, add(a, eps), b)
        }
    }
}
