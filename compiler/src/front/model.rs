//! The checked model: names resolved to indices, expressions typed, constants folded.
//!
//! Input: produced by `check/` from an AST without errors. Output: consumed by the mode
//! graph, the size estimate, lowering and `hybridc emit model` ([`print_model`]).
//! Invariants: every [`TExpr`] is well typed (its `ty` is what it evaluates to; int operands
//! of real operations are wrapped in [`TExprKind::ToReal`]); no constant or `let` name remains;
//! every index (state, control, mode, action) is in range; integer ranges are non-empty and
//! real intervals have `lo < hi`; condition terms (`blocked`, `steps`, ...) appear only in
//! behavior conditions.

use crate::ast::format_real;
use crate::span::Span;
pub use hybridc_ir::expr::{Func, NameTable, TExpr, TExprKind, Type, Value};
pub use hybridc_ir::kernel::Boundary;
use std::fmt::Write;

/// A state variable.
#[derive(Clone, Debug, PartialEq)]
pub struct StateVar {
    /// Its name.
    pub name: String,
    /// Its domain.
    pub domain: Domain,
    /// Where it is declared.
    pub span: Span,
}

/// A state variable's domain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// `real in [lo, hi]` with `points` grid points (from `solve { grid ... }`).
    Real {
        /// Low end.
        lo: f64,
        /// High end.
        hi: f64,
        /// Grid points: endpoints included, or on a periodic axis `lo` and not `hi` (the
        /// same point).
        points: u64,
        /// What a value leaving `[lo, hi]` does (`clamp`, `periodic`; by default the move is
        /// not allowed).
        boundary: Boundary,
    },
    /// `int in lo..hi` (inclusive).
    Int {
        /// Low end.
        lo: i64,
        /// High end.
        hi: i64,
    },
}

impl Domain {
    /// The number of values on this axis (grid points or integers), as u128 so that any
    /// integer range fits without overflow.
    pub fn count(&self) -> u128 {
        match *self {
            Domain::Real { points, .. } => u128::from(points),
            Domain::Int { lo, hi } => (i128::from(hi) - i128::from(lo) + 1) as u128,
        }
    }
}

impl StateVar {
    /// The lowest value of an int variable (0 for a real one, whose axis holds grid indices).
    pub fn domain_lo(&self) -> i64 {
        match self.domain {
            Domain::Int { lo, .. } => lo,
            Domain::Real { .. } => 0,
        }
    }
}

/// A control input.
#[derive(Clone, Debug, PartialEq)]
pub struct Control {
    /// Its name.
    pub name: String,
    /// Its values.
    pub domain: ControlDomain,
    /// Where it is declared.
    pub span: Span,
}

/// A control's values.
#[derive(Clone, Debug, PartialEq)]
pub enum ControlDomain {
    /// `real in [lo, hi]` in `levels` uniform levels.
    Real {
        /// Low end.
        lo: f64,
        /// High end.
        hi: f64,
        /// Levels, endpoints included.
        levels: u64,
    },
    /// A finite set of values.
    Set(Vec<f64>),
}

impl ControlDomain {
    /// The control's values in order.
    pub fn values(&self) -> Vec<f64> {
        match self {
            ControlDomain::Real { lo, hi, levels } => {
                let n = (*levels).max(2);
                (0..n)
                    .map(|i| lo + (hi - lo) * (i as f64) / ((n - 1) as f64))
                    .collect()
            }
            ControlDomain::Set(v) => v.clone(),
        }
    }

    /// A value of the control as text: a level of a real control as its grid's decimal
    /// (`u=0.3`, not `u=0.30000000000000004`), a listed value in readable precision.
    pub fn show(&self, v: f64) -> String {
        match self {
            ControlDomain::Real { lo, hi, levels } => {
                let n = (*levels).max(2);
                hybridc_ir::num::point_on(v, *lo, *hi, (hi - lo) / (n - 1) as f64)
            }
            ControlDomain::Set(_) => hybridc_ir::num::Precision::Readable.show(v),
        }
    }
}

/// Minimize cost or maximize reward.
pub use crate::ast::Sense;

/// How future values are discounted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Discount {
    /// No discount.
    None,
    /// Per step factor in (0, 1].
    Factor(f64),
    /// Continuous rate lambda >= 0: factor exp(-lambda * dt) per flow step.
    Rate(f64),
}

/// A target set with its terminal term.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Where the run ends.
    pub guard: TExpr,
    /// The terminal value (0 when not written).
    pub terminal: Option<TExpr>,
    /// The declaration.
    pub span: Span,
}

/// A start declaration.
#[derive(Clone, Debug, PartialEq)]
pub struct Start {
    /// The mode, for `start in MODE`.
    pub mode: Option<usize>,
    /// Where the start states are.
    pub guard: TExpr,
    /// The declaration.
    pub span: Span,
}

/// One branch of an action or reset.
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    /// Probability (real; 1 for a single deterministic branch).
    pub probability: TExpr,
    /// `(state variable, new value)` in the order written; all read the old state.
    pub updates: Vec<(usize, Update)>,
    /// The branch's text.
    pub span: Span,
}

/// A variable's new value.
#[derive(Clone, Debug, PartialEq)]
pub enum Update {
    /// `x := EXPR`.
    Expr(TExpr),
    /// `x := any in [A, B]` (switches only).
    Any(TExpr, TExpr),
    /// `x := one of {...}` (switches only).
    OneOf(Vec<TExpr>),
}

/// A discrete action.
#[derive(Clone, Debug, PartialEq)]
pub struct Action {
    /// Its name.
    pub name: String,
    /// When it is allowed (always when `None`).
    pub guard: Option<TExpr>,
    /// Its branches; probabilities sum to 1.
    pub branches: Vec<Branch>,
    /// The action's own cost (the mode's running cost is added).
    pub cost: Option<TExpr>,
    /// The declaration.
    pub span: Span,
}

/// An autonomous jump or controlled switch.
#[derive(Clone, Debug, PartialEq)]
pub struct Jump {
    /// Its name (given, or `to_MODE`).
    pub name: String,
    /// Where it holds (everywhere when `None`, switches only).
    pub guard: Option<TExpr>,
    /// Destination mode.
    pub target: usize,
    /// Resets (one branch).
    pub resets: Vec<(usize, Update)>,
    /// Its cost.
    pub cost: Option<TExpr>,
    /// The declaration.
    pub span: Span,
}

/// A mode of the automaton.
#[derive(Clone, Debug, PartialEq)]
pub struct Mode {
    /// Its name (`main` for the implicit mode).
    pub name: String,
    /// Its domain within the state ranges.
    pub invariant: Option<TExpr>,
    /// `(real state variable, derivative)`; variables not listed have derivative 0.
    pub flow: Vec<(usize, TExpr)>,
    /// Running cost: a rate under a flow, per step for actions.
    pub running: Option<TExpr>,
    /// Discrete actions.
    pub actions: Vec<Action>,
    /// Autonomous jumps.
    pub jumps: Vec<Jump>,
    /// Controlled switches.
    pub switches: Vec<Jump>,
    /// The declaration (or the file start for `main`).
    pub span: Span,
}

/// A behavior.
#[derive(Clone, Debug, PartialEq)]
pub struct Behavior {
    /// Its name.
    pub name: String,
    /// Initiation set.
    pub guard: Option<TExpr>,
    /// What it does.
    pub body: BehaviorBody,
    /// The declaration.
    pub span: Span,
}

/// A behavior's body.
#[derive(Clone, Debug, PartialEq)]
pub enum BehaviorBody {
    /// Repeat the action of this name (looked up in the current mode) until the condition.
    Repeat {
        /// The action's name.
        action: String,
        /// Termination condition (may use condition terms).
        until: TExpr,
    },
    /// Hold controls at a feedback law until the condition.
    Hold {
        /// The held controls' indices, distinct, in the order written.
        controls: Vec<usize>,
        /// The law of each held control (real), in the same order; it may read `time` (the
        /// time since the behavior started, at the step's start). Empty for an `lqr` law
        /// until `analysis::lqr` derives it (the front end does before anything reads it).
        laws: Vec<TExpr>,
        /// The controller the laws are derived from, for `lqr(...)`.
        lqr: Option<Box<Lqr>>,
        /// The mode it runs in.
        mode: Option<usize>,
        /// Termination condition.
        until: TExpr,
        /// For laws that read `time`: the `T` of the `time >= T` (or `time > T`, `.1` true)
        /// that the condition ends the behavior by, at its top level.
        horizon: Option<(f64, bool)>,
    },
}

/// `lqr(Q = ..., R = ...) at (...)`: a linear-quadratic regulator about an operating point.
#[derive(Clone, Debug, PartialEq)]
pub struct Lqr {
    /// The state weight, square, over the variables the gains are derived for.
    pub q: Vec<Vec<f64>>,
    /// The control weight, square, over the held controls.
    pub r: Vec<Vec<f64>>,
    /// The operating point: `(state variable, value)` as written.
    pub point: Vec<(usize, f64)>,
    /// Trim values given in `at`: `(control, value)`.
    pub trim: Vec<(usize, f64)>,
    /// The `lqr(...) at (...)` text.
    pub span: Span,
    /// The text of `Q` and `R`.
    pub weight_spans: [Span; 2],
    /// What `analysis::lqr` computed (`None` before it runs).
    pub gains: Option<Gains>,
}

/// An LQR law's computed gains.
#[derive(Clone, Debug, PartialEq)]
pub struct Gains {
    /// The mode whose flow was linearized.
    pub mode: usize,
    /// The regulated state variables (the mode's flowing variables, in declaration order):
    /// the rows and columns of `Q` and `P`, the columns of `K`.
    pub vars: Vec<usize>,
    /// The operating point of `vars`.
    pub x0: Vec<f64>,
    /// The trim of the held controls: `f(x0, u0) = 0` solved, or as given.
    pub u0: Vec<f64>,
    /// The linearization `A = df/dx` (rows: `vars`).
    pub a: Vec<Vec<f64>>,
    /// The linearization `B = df/du` (columns: the held controls).
    pub b: Vec<Vec<f64>>,
    /// The gain `K = R^-1 B^T P`, one row per held control.
    pub k: Vec<Vec<f64>>,
    /// The stabilizing solution of the Riccati equation.
    pub p: Vec<Vec<f64>>,
    /// The Riccati residual `|A^T P + P A - P B R^-1 B^T P + Q|` (Frobenius), relative to
    /// `|Q| + |A^T P| + ...` (the largest term).
    pub residual: f64,
    /// The largest real part of the closed loop's eigenvalues (negative: stable).
    pub decay: f64,
}

/// Integrators for one flow step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    /// Forward Euler.
    Euler,
    /// Heun's second-order method.
    Rk2,
    /// Classical fourth-order Runge-Kutta.
    Rk4,
}

/// Solver methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Value iteration.
    ValueIteration,
    /// Policy iteration.
    PolicyIteration,
    /// Linear programming.
    LinearProgram,
    /// Interval iteration (certified bounds).
    IntervalIteration,
    /// Fast marching / label setting.
    FastMarching,
}

impl Method {
    /// The method's name as written.
    pub fn name(self) -> &'static str {
        match self {
            Method::ValueIteration => "value_iteration",
            Method::PolicyIteration => "policy_iteration",
            Method::LinearProgram => "linear_program",
            Method::IntervalIteration => "interval_iteration",
            Method::FastMarching => "fast_marching",
        }
    }
}

/// What the planner may choose from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Use {
    /// Primitive actions, flows, jumps and switches.
    Actions,
    /// Behaviors only.
    Behaviors,
    /// Both.
    All,
}

impl Use {
    /// The word as written.
    pub fn name(self) -> &'static str {
        match self {
            Use::Actions => "actions",
            Use::Behaviors => "behaviors",
            Use::All => "all",
        }
    }
}

/// Learning algorithms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// TD(0) evaluation of a policy.
    Td0,
    /// TD(0) control: state values learned with exploration, choices made greedily through
    /// the model's one-step lookahead.
    Td0Control,
    /// Q-learning.
    QLearning,
    /// SARSA.
    Sarsa,
    /// SMDP Q-learning over behaviors.
    SmdpQ,
    /// Intra-option Q-learning.
    IntraOption,
}

impl Algorithm {
    /// The word as written.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Td0 => "td0",
            Algorithm::Td0Control => "td0_control",
            Algorithm::QLearning => "q_learning",
            Algorithm::Sarsa => "sarsa",
            Algorithm::SmdpQ => "smdp_q",
            Algorithm::IntraOption => "intra_option",
        }
    }
}

/// `solve { ... }` with defaults filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveSettings {
    /// Time step for flows (`None`: chosen by the compiler).
    pub dt: Option<f64>,
    /// Flow integrator.
    pub scheme: Scheme,
    /// Solver method.
    pub method: Method,
    /// Convergence tolerance (largest relative change in one sweep).
    pub tolerance: f64,
    /// Sweep limit.
    pub max_iterations: u64,
    /// What the planner may use.
    pub use_: Use,
    /// Step limit of one behavior.
    pub max_steps: u64,
}

/// `learn { ... }` with defaults filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnSettings {
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Episodes.
    pub episodes: u64,
    /// Learning rate.
    pub alpha: f64,
    /// Exploration rate.
    pub epsilon: f64,
    /// Random seed.
    pub seed: u64,
    /// Step limit of one episode.
    pub max_steps: u64,
}

/// The checked model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// `system NAME`.
    pub name: String,
    /// Minimize or maximize.
    pub sense: Sense,
    /// Constants with their folded values, in declaration order.
    pub consts: Vec<(String, Value)>,
    /// State variables in declaration order.
    pub states: Vec<StateVar>,
    /// Controls in declaration order.
    pub controls: Vec<Control>,
    /// Discounting.
    pub discount: Discount,
    /// Where the discount is declared (empty without one).
    pub discount_span: Span,
    /// Target sets.
    pub targets: Vec<Target>,
    /// Start declarations (none: every state starts).
    pub starts: Vec<Start>,
    /// Forbidden states.
    pub forbids: Vec<TExpr>,
    /// Modes (at least one).
    pub modes: Vec<Mode>,
    /// Behaviors.
    pub behaviors: Vec<Behavior>,
    /// Solve settings.
    pub solve: SolveSettings,
    /// Learn settings.
    pub learn: LearnSettings,
}

impl Model {
    /// Index of the mode with this name.
    pub fn mode_index(&self, name: &str) -> Option<usize> {
        self.modes.iter().position(|m| m.name == name)
    }

    /// True when some mode has a flow (the model has continuous dynamics).
    pub fn has_flows(&self) -> bool {
        self.modes.iter().any(|m| !m.flow.is_empty())
    }
}

// ---------------------------------------------------------------------------------------------
// Printing (`hybridc emit model`).

impl NameTable for Model {
    fn state_name(&self, i: usize) -> &str {
        &self.states[i].name
    }
    fn control_name(&self, i: usize) -> &str {
        &self.controls[i].name
    }
    fn mode_name(&self, i: usize) -> &str {
        &self.modes[i].name
    }
}

/// Prints a value-space expression with the model's names, conversions shown as `real(..)`.
pub fn print_texpr(model: &Model, e: &TExpr) -> String {
    hybridc_ir::expr::print_expr(model, e)
}

fn typed(m: &Model, e: &TExpr) -> String {
    format!("{} : {}", print_texpr(m, e), e.ty.name())
}

fn print_update(m: &Model, var: usize, u: &Update) -> String {
    let v = match u {
        Update::Expr(e) => print_texpr(m, e),
        Update::Any(a, b) => format!("any in [{}, {}]", print_texpr(m, a), print_texpr(m, b)),
        Update::OneOf(vs) => {
            let vs: Vec<String> = vs.iter().map(|e| print_texpr(m, e)).collect();
            format!("one of {{{}}}", vs.join(", "))
        }
    };
    format!("{} := {v}", m.states[var].name)
}

/// Prints the checked model: every declaration resolved, typed and folded.
pub fn print_model(m: &Model) -> String {
    let mut o = String::new();
    print_header(&mut o, m);
    print_variables(&mut o, m);
    print_sets(&mut o, m);
    for (mi, mode) in m.modes.iter().enumerate() {
        print_mode(&mut o, m, mi, mode);
    }
    for b in &m.behaviors {
        print_behavior(&mut o, m, b);
    }
    print_settings(&mut o, m);
    o
}

/// The word of the model's running and instant terms: `cost`, or `reward` under maximize.
fn objective_word(m: &Model) -> &'static str {
    match m.sense {
        Sense::Minimize => "cost",
        Sense::Maximize => "reward",
    }
}

/// The `system`, `objective`, `discount` and `const` lines.
fn print_header(o: &mut String, m: &Model) {
    let _ = writeln!(o, "system {}", m.name);
    let sense = match m.sense {
        Sense::Minimize => "minimize cost",
        Sense::Maximize => "maximize reward",
    };
    let _ = writeln!(o, "objective {sense}");
    match m.discount {
        Discount::None => o.push_str("discount none\n"),
        Discount::Factor(f) => {
            let _ = writeln!(o, "discount {}", format_real(f));
        }
        Discount::Rate(r) => {
            let _ = writeln!(o, "discount rate {}", format_real(r));
        }
    }
    for (n, v) in &m.consts {
        let _ = writeln!(o, "const {n} = {} : {}", v.show(), v.ty().name());
    }
}

/// The `state` and `control` lines, numbered.
fn print_variables(o: &mut String, m: &Model) {
    for (i, s) in m.states.iter().enumerate() {
        match s.domain {
            Domain::Real {
                lo,
                hi,
                points,
                boundary,
            } => {
                let modifier = match boundary {
                    Boundary::Constrained => String::new(),
                    b => format!(" {}", b.word()),
                };
                let _ = writeln!(
                    o,
                    "state #{i} {}: real in [{}, {}]{modifier} grid {points}",
                    s.name,
                    format_real(lo),
                    format_real(hi)
                );
            }
            Domain::Int { lo, hi } => {
                let _ = writeln!(o, "state #{i} {}: int in {lo}..{hi}", s.name);
            }
        }
    }
    for (i, c) in m.controls.iter().enumerate() {
        match &c.domain {
            ControlDomain::Real { lo, hi, levels } => {
                let _ = writeln!(
                    o,
                    "control #{i} {}: real in [{}, {}] levels {levels}",
                    c.name,
                    format_real(*lo),
                    format_real(*hi)
                );
            }
            ControlDomain::Set(vs) => {
                let vs: Vec<String> = vs.iter().map(|v| format_real(*v)).collect();
                let _ = writeln!(o, "control #{i} {} in {{{}}}", c.name, vs.join(", "));
            }
        }
    }
}

/// The `target`, `start` and `forbid` lines.
fn print_sets(o: &mut String, m: &Model) {
    for t in &m.targets {
        let term = t
            .terminal
            .as_ref()
            .map(|e| format!(" terminal {}", typed(m, e)))
            .unwrap_or_default();
        let _ = writeln!(o, "target {}{term}", print_texpr(m, &t.guard));
    }
    for s in &m.starts {
        let mode = s
            .mode
            .map(|i| format!(" in {}", m.modes[i].name))
            .unwrap_or_default();
        let _ = writeln!(o, "start{mode} where {}", print_texpr(m, &s.guard));
    }
    for f in &m.forbids {
        let _ = writeln!(o, "forbid {}", print_texpr(m, f));
    }
}

/// Mode `mi`: its line, then indented its invariant, flow, running term, actions (with their
/// branches), jumps and switches.
fn print_mode(o: &mut String, m: &Model, mi: usize, mode: &Mode) {
    let word = objective_word(m);
    let _ = writeln!(o, "mode #{mi} {}", mode.name);
    if let Some(inv) = &mode.invariant {
        let _ = writeln!(o, "  invariant {}", print_texpr(m, inv));
    }
    for (v, e) in &mode.flow {
        let _ = writeln!(o, "  flow {}' = {}", m.states[*v].name, typed(m, e));
    }
    if let Some(r) = &mode.running {
        let _ = writeln!(o, "  running {word} {}", typed(m, r));
    }
    for (ai, a) in mode.actions.iter().enumerate() {
        print_action(o, m, ai, a);
    }
    for (kind, list) in [("jump", &mode.jumps), ("switch", &mode.switches)] {
        for j in list {
            print_jump(o, m, kind, j);
        }
    }
}

/// Action `ai` of a mode and its branches.
fn print_action(o: &mut String, m: &Model, ai: usize, a: &Action) {
    let g = print_guard(m, a.guard.as_ref());
    let c = print_instant_term(m, a.cost.as_ref());
    let _ = writeln!(o, "  action #{ai} {}{g}{c}", a.name);
    for b in &a.branches {
        let ups: Vec<String> = b
            .updates
            .iter()
            .map(|(v, u)| print_update(m, *v, u))
            .collect();
        let _ = writeln!(
            o,
            "    | {}: {}",
            print_texpr(m, &b.probability),
            ups.join("; ")
        );
    }
}

/// A jump or a switch (`kind`) of a mode.
fn print_jump(o: &mut String, m: &Model, kind: &str, j: &Jump) {
    let g = print_guard(m, j.guard.as_ref());
    let c = print_instant_term(m, j.cost.as_ref());
    let ups: Vec<String> = j
        .resets
        .iter()
        .map(|(v, u)| print_update(m, *v, u))
        .collect();
    let r = if ups.is_empty() {
        String::new()
    } else {
        format!(" {{ {} }}", ups.join("; "))
    };
    let _ = writeln!(
        o,
        "  {kind} {}{g} -> {}{r}{c}",
        j.name, m.modes[j.target].name
    );
}

/// ` when GUARD`, or nothing without a guard.
fn print_guard(m: &Model, guard: Option<&TExpr>) -> String {
    guard
        .map(|g| format!(" when {}", print_texpr(m, g)))
        .unwrap_or_default()
}

/// ` cost EXPR : TYPE` (`reward` under maximize), or nothing without a term.
fn print_instant_term(m: &Model, cost: Option<&TExpr>) -> String {
    cost.map(|c| format!(" {} {}", objective_word(m), typed(m, c)))
        .unwrap_or_default()
}

/// A `behavior` line.
fn print_behavior(o: &mut String, m: &Model, b: &Behavior) {
    let g = print_guard(m, b.guard.as_ref());
    let body = match &b.body {
        BehaviorBody::Repeat { action, until } => {
            format!("repeat {action} until {}", print_texpr(m, until))
        }
        BehaviorBody::Hold {
            controls,
            laws,
            mode,
            until,
            ..
        } => {
            let held: Vec<&str> = controls
                .iter()
                .map(|c| m.controls[*c].name.as_str())
                .collect();
            let laws: Vec<String> = laws.iter().map(|l| typed(m, l)).collect();
            let (held, laws) = match (held.as_slice(), laws.as_slice()) {
                ([one], [law]) => (one.to_string(), law.clone()),
                _ => (
                    format!("({})", held.join(", ")),
                    format!("({})", laws.join(", ")),
                ),
            };
            format!(
                "hold {held} = {laws}{} until {}",
                mode.map(|i| format!(" in {}", m.modes[i].name))
                    .unwrap_or_default(),
                print_texpr(m, until)
            )
        }
    };
    let _ = writeln!(o, "behavior {}{g} = {body}", b.name);
    if let BehaviorBody::Hold {
        lqr: Some(lqr),
        controls,
        ..
    } = &b.body
    {
        print_lqr(o, m, lqr, controls);
    }
}

/// An `lqr` law's weights and, once derived, its operating point, linearization, gains and
/// the Riccati solution's residual.
fn print_lqr(o: &mut String, m: &Model, lqr: &Lqr, controls: &[usize]) {
    let _ = writeln!(o, "  lqr Q {} R {}", matrix(&lqr.q), matrix(&lqr.r));
    let Some(g) = &lqr.gains else {
        return;
    };
    let point = |names: Vec<&str>, vals: &[f64]| {
        let parts: Vec<String> = names
            .iter()
            .zip(vals)
            .map(|(n, v)| format!("{n} = {}", format_real(*v)))
            .collect();
        parts.join(", ")
    };
    let vars: Vec<&str> = g.vars.iter().map(|v| m.states[*v].name.as_str()).collect();
    let ctls: Vec<&str> = controls
        .iter()
        .map(|c| m.controls[*c].name.as_str())
        .collect();
    let _ = writeln!(
        o,
        "  at ({}) trim ({}) in mode {}",
        point(vars, &g.x0),
        point(ctls, &g.u0),
        m.modes[g.mode].name
    );
    let _ = writeln!(o, "  A {} B {}", matrix(&g.a), matrix(&g.b));
    let _ = writeln!(o, "  K {} P {}", matrix(&g.k), matrix(&g.p));
    let _ = writeln!(
        o,
        "  riccati residual {:.1e}, closed-loop decay rate {}",
        g.residual,
        format_real(-g.decay)
    );
}

/// A matrix as `[[a, b], [c, d]]`.
fn matrix(rows: &[Vec<f64>]) -> String {
    let rows: Vec<String> = rows
        .iter()
        .map(|r| {
            let r: Vec<String> = r.iter().map(|v| format_real(*v)).collect();
            format!("[{}]", r.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// The `solve` and `learn` settings lines.
fn print_settings(o: &mut String, m: &Model) {
    let s = &m.solve;
    let dt = s.dt.map(format_real).unwrap_or_else(|| "auto".to_string());
    let scheme = match s.scheme {
        Scheme::Euler => "euler",
        Scheme::Rk2 => "rk2",
        Scheme::Rk4 => "rk4",
    };
    let _ = writeln!(
        o,
        "solve method {} tolerance {:e} max_iterations {} use {} dt {dt} scheme {scheme} max_steps {}",
        s.method.name(),
        s.tolerance,
        s.max_iterations,
        s.use_.name(),
        s.max_steps
    );
    let l = &m.learn;
    let _ = writeln!(
        o,
        "learn algorithm {} episodes {} alpha {} epsilon {} seed {} max_steps {}",
        l.algorithm.name(),
        l.episodes,
        format_real(l.alpha),
        format_real(l.epsilon),
        l.seed,
        l.max_steps
    );
}
