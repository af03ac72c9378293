//! The abstract syntax tree: what the user wrote, with byte spans, before any checking.
//!
//! Input: produced by `parser.rs`. Output: consumed by `check/` and printed by
//! [`print_file`] (`hybridc emit ast`). Invariants: every node has the span of the text it
//! came from; nothing is resolved, folded or reordered; no pest type appears here.

use crate::span::Span;
pub use hybridc_ir::kernel::Boundary;
pub use hybridc_ir::ops::{BinOp, Sense, UnOp, format_real};
use std::fmt::Write;

/// A name as written, with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    /// The name.
    pub name: String,
    /// Where it is written.
    pub span: Span,
}

/// An expression node.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What it is.
    pub kind: ExprKind,
    /// Where it is written.
    pub span: Span,
}

/// The kinds of expression.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// An integer literal.
    Int(i64),
    /// A real literal.
    Real(f64),
    /// `true` or `false`.
    Bool(bool),
    /// A name: a constant, let, state variable or control.
    Name(String),
    /// A unary operation.
    Unary(UnOp, Box<Expr>),
    /// A binary operation.
    Binary(BinOp, Box<Expr>, Box<Expr>),
    /// `if c then a else b`.
    If(Box<Expr>, Box<Expr>, Box<Expr>),
    /// A function call.
    Call(Ident, Vec<Expr>),
    /// `blocked` (behavior conditions only).
    Blocked,
    /// `jumped` (behavior conditions only).
    Jumped,
    /// `steps` (behavior conditions only).
    Steps,
    /// `time` (behavior conditions only).
    Time,
    /// `in MODE` (behavior conditions only).
    InMode(Ident),
}

/// `cost` or `reward`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TermWord {
    /// `cost`
    Cost,
    /// `reward`
    Reward,
}

impl TermWord {
    /// The word as written.
    pub fn as_str(self) -> &'static str {
        match self {
            TermWord::Cost => "cost",
            TermWord::Reward => "reward",
        }
    }
}

/// A `cost EXPR` or `reward EXPR` clause.
#[derive(Clone, Debug, PartialEq)]
pub struct Term {
    /// Which word was written.
    pub word: TermWord,
    /// Where the word is.
    pub word_span: Span,
    /// The amount.
    pub value: Expr,
}

/// A parsed file.
#[derive(Clone, Debug, PartialEq)]
pub struct File {
    /// `system NAME`.
    pub system: Ident,
    /// Every declaration after the first line, in order.
    pub items: Vec<Item>,
}

/// One declaration with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// What it declares.
    pub kind: ItemKind,
    /// The whole declaration.
    pub span: Span,
}

/// The domain of a state variable.
#[derive(Clone, Debug, PartialEq)]
pub enum StateDomain {
    /// `real in [LO, HI]`.
    Real(Expr, Expr),
    /// `int in LO..HI`.
    Int(Expr, Expr),
}

/// The domain of a control.
#[derive(Clone, Debug, PartialEq)]
pub enum ControlDomain {
    /// `: real in [LO, HI]`.
    Real(Expr, Expr),
    /// `in {V1, V2, ...}`.
    Set(Vec<Expr>),
}

/// The top-level declarations.
#[derive(Clone, Debug, PartialEq)]
pub enum ItemKind {
    /// `const NAME = EXPR`.
    Const(Ident, Expr),
    /// `let NAME = EXPR`.
    Let(Ident, Expr),
    /// `state NAME: ...`, with its boundary modifier (`periodic`, `clamp`) and where it is
    /// written.
    State(Ident, StateDomain, Option<(Boundary, Span)>),
    /// `control NAME ...`.
    Control(Ident, ControlDomain),
    /// `objective minimize cost`.
    Objective {
        /// Minimize or maximize.
        sense: Sense,
        /// Where the sense word is.
        sense_span: Span,
        /// `cost` or `reward`.
        word: TermWord,
        /// Where that word is.
        word_span: Span,
    },
    /// `discount FACTOR`.
    Discount(Expr),
    /// `discount rate LAMBDA`.
    DiscountRate(Expr),
    /// `target GUARD [cost E]`.
    Target(Expr, Option<Term>),
    /// `start GUARD`.
    Start(Expr),
    /// `start in MODE [where GUARD]`.
    StartIn(Ident, Option<Expr>),
    /// `forbid GUARD`.
    Forbid(Expr),
    /// `mode NAME { ... }`.
    Mode(Ident, Vec<ModeItem>),
    /// A mode item written at top level (the implicit mode `main`).
    ModeItem(ModeItem),
    /// `behavior NAME [when G] = ...`.
    Behavior(Behavior),
    /// `solve { ... }`.
    Solve(Vec<Setting>),
    /// `learn { ... }`.
    Learn(Vec<Setting>),
}

/// A declaration inside a mode.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeItem {
    /// What it declares.
    pub kind: ModeItemKind,
    /// The whole declaration.
    pub span: Span,
}

/// The declarations a mode may hold.
#[derive(Clone, Debug, PartialEq)]
pub enum ModeItemKind {
    /// `invariant GUARD`.
    Invariant(Expr),
    /// `flow { x' = E; ... }`.
    Flow(Vec<(Ident, Expr)>),
    /// `cost E` (running term).
    Running(Term),
    /// `action NAME [when G] { ... } [cost E]`.
    Action(Action),
    /// `jump [NAME] when G -> MODE ...`.
    Jump(Jump),
    /// `switch [NAME] [when G] -> MODE ...`.
    Switch(Jump),
}

/// A discrete action.
#[derive(Clone, Debug, PartialEq)]
pub struct Action {
    /// Its name.
    pub name: Ident,
    /// `when GUARD`.
    pub guard: Option<Expr>,
    /// Its branches (one branch without a probability for a deterministic move).
    pub branches: Vec<Branch>,
    /// `cost E` of the action.
    pub term: Option<Term>,
}

/// An autonomous jump or a controlled switch.
#[derive(Clone, Debug, PartialEq)]
pub struct Jump {
    /// Optional name.
    pub name: Option<Ident>,
    /// Guard (required for jumps).
    pub guard: Option<Expr>,
    /// Destination mode.
    pub target: Ident,
    /// `{ RESETS }`, as branches (the checker allows one branch without probability).
    pub resets: Vec<Branch>,
    /// `cost E` of the jump.
    pub term: Option<Term>,
}

/// One branch of an update block.
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    /// `P:` before the updates.
    pub probability: Option<Expr>,
    /// The assignments.
    pub updates: Vec<Update>,
    /// The branch's text.
    pub span: Span,
}

/// `x := VALUE`.
#[derive(Clone, Debug, PartialEq)]
pub struct Update {
    /// The variable assigned.
    pub target: Ident,
    /// Its new value.
    pub value: UpdateValue,
    /// The whole assignment.
    pub span: Span,
}

/// The right-hand side of an assignment.
#[derive(Clone, Debug, PartialEq)]
pub enum UpdateValue {
    /// `x := EXPR`.
    Expr(Expr),
    /// `x := any in [A, B]`.
    Any(Expr, Expr),
    /// `x := one of {E1, ...}`.
    OneOf(Vec<Expr>),
}

/// A behavior (option).
#[derive(Clone, Debug, PartialEq)]
pub struct Behavior {
    /// Its name.
    pub name: Ident,
    /// Initiation set.
    pub guard: Option<Expr>,
    /// What it does.
    pub body: BehaviorBody,
}

/// A behavior's body.
#[derive(Clone, Debug, PartialEq)]
pub enum BehaviorBody {
    /// `repeat ACTION until COND`.
    Repeat {
        /// The action repeated.
        action: Ident,
        /// Termination condition.
        until: Expr,
    },
    /// `hold CONTROL = LAW [in MODE] until COND`, or `hold (C1, C2) = (E1, E2) ...`.
    Hold {
        /// The controls held, in the order written.
        controls: Vec<Ident>,
        /// The feedback law.
        law: Law,
        /// The mode it runs in.
        mode: Option<Ident>,
        /// Termination condition.
        until: Expr,
    },
}

/// The law of a `hold` behavior.
#[derive(Clone, Debug, PartialEq)]
pub enum Law {
    /// One expression per held control (`u = E`, `(u, w) = (E1, E2)`).
    Exprs(Vec<Expr>),
    /// `lqr(Q = M, R = M) at (NAME = EXPR, ...)`: a gain the compiler derives.
    Lqr(LqrLaw),
}

/// `lqr(Q = M, R = M) at (NAME = EXPR, ...)`.
#[derive(Clone, Debug, PartialEq)]
pub struct LqrLaw {
    /// The two weights as written: `(name, matrix)`, the name `Q` then `R`.
    pub weights: Vec<(Ident, Matrix)>,
    /// The operating point (state variables) and any given trim controls.
    pub point: Vec<(Ident, Expr)>,
    /// The whole `lqr(...) at (...)` text.
    pub span: Span,
}

/// A matrix literal: `[[a, b], [c, d]]` by rows, or `[a, b]` for a diagonal matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    /// The rows as written (one row for a diagonal).
    pub rows: Vec<Vec<Expr>>,
    /// `[a, b]`: the entries are the diagonal.
    pub diagonal: bool,
    /// The literal's text.
    pub span: Span,
}

impl Law {
    /// The law as written.
    pub fn show(&self) -> String {
        let join = |es: &[Expr]| es.iter().map(print_expr).collect::<Vec<_>>().join(", ");
        match self {
            Law::Exprs(es) if es.len() == 1 => print_expr(&es[0]),
            Law::Exprs(es) => format!("({})", join(es)),
            Law::Lqr(l) => {
                let matrix = |m: &Matrix| {
                    if m.diagonal {
                        format!("[{}]", join(&m.rows[0]))
                    } else {
                        let rows: Vec<String> =
                            m.rows.iter().map(|r| format!("[{}]", join(r))).collect();
                        format!("[{}]", rows.join(", "))
                    }
                };
                let weights: Vec<String> = l
                    .weights
                    .iter()
                    .map(|(n, m)| format!("{} = {}", n.name, matrix(m)))
                    .collect();
                let point: Vec<String> = l
                    .point
                    .iter()
                    .map(|(n, e)| format!("{} = {}", n.name, print_expr(e)))
                    .collect();
                format!("lqr({}) at ({})", weights.join(", "), point.join(", "))
            }
        }
    }
}

/// One line of a `solve` or `learn` block.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// The setting's name (`grid`, `dt`, ...).
    pub name: Ident,
    /// Its value.
    pub value: SettingValue,
    /// The whole line.
    pub span: Span,
}

/// A setting's value.
#[derive(Clone, Debug, PartialEq)]
pub enum SettingValue {
    /// `grid x: 101`.
    Axis(Ident, Expr),
    /// `scheme rk4`.
    Word(Ident),
    /// `dt 0.05`.
    Expr(Expr),
}

// ---------------------------------------------------------------------------------------------
// Printing (`hybridc emit ast`).

/// Prints an expression fully parenthesized, with no spans.
pub fn print_expr(expr: &Expr) -> String {
    let mut out = String::new();
    write_expr(&mut out, expr);
    out
}

fn write_expr(out: &mut String, expr: &Expr) {
    match &expr.kind {
        ExprKind::Int(v) => {
            let _ = write!(out, "{v}");
        }
        ExprKind::Real(v) => out.push_str(&format_real(*v)),
        ExprKind::Bool(b) => {
            let _ = write!(out, "{b}");
        }
        ExprKind::Name(n) => out.push_str(n),
        ExprKind::Unary(op, e) => {
            out.push_str(match op {
                UnOp::Neg => "(-",
                UnOp::Not => "(!",
            });
            write_expr(out, e);
            out.push(')');
        }
        ExprKind::Binary(op, a, b) => {
            out.push('(');
            write_expr(out, a);
            let _ = write!(out, " {} ", op.symbol());
            write_expr(out, b);
            out.push(')');
        }
        ExprKind::If(c, a, b) => {
            out.push_str("(if ");
            write_expr(out, c);
            out.push_str(" then ");
            write_expr(out, a);
            out.push_str(" else ");
            write_expr(out, b);
            out.push(')');
        }
        ExprKind::Call(f, args) => {
            out.push_str(&f.name);
            out.push('(');
            for (i, a) in args.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_expr(out, a);
            }
            out.push(')');
        }
        ExprKind::Blocked => out.push_str("blocked"),
        ExprKind::Jumped => out.push_str("jumped"),
        ExprKind::Steps => out.push_str("steps"),
        ExprKind::Time => out.push_str("time"),
        ExprKind::InMode(m) => {
            let _ = write!(out, "(in {})", m.name);
        }
    }
}

/// Prints the whole tree: one declaration per line with its span, nested items indented.
pub fn print_file(file: &File) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "system {} @{}",
        file.system.name,
        span(file.system.span)
    );
    for item in &file.items {
        write_item(&mut out, item);
    }
    out
}

fn span(s: Span) -> String {
    format!("{}..{}", s.start, s.end)
}

fn term(t: &Option<Term>) -> String {
    match t {
        Some(t) => format!(" {} {}", t.word.as_str(), print_expr(&t.value)),
        None => String::new(),
    }
}

/// A state's boundary modifier as printed after its domain: ` periodic @span`, or nothing.
fn modifier(b: &Option<(Boundary, Span)>) -> String {
    match b {
        Some((b, at)) => format!(" {} @{}", b.word(), span(*at)),
        None => String::new(),
    }
}

fn write_item(out: &mut String, item: &Item) {
    let at = span(item.span);
    match &item.kind {
        ItemKind::Const(n, e) => {
            let _ = writeln!(out, "const {} = {} @{at}", n.name, print_expr(e));
        }
        ItemKind::Let(n, e) => {
            let _ = writeln!(out, "let {} = {} @{at}", n.name, print_expr(e));
        }
        ItemKind::State(n, StateDomain::Real(lo, hi), b) => {
            let _ = writeln!(
                out,
                "state {}: real in [{}, {}]{} @{at}",
                n.name,
                print_expr(lo),
                print_expr(hi),
                modifier(b)
            );
        }
        ItemKind::State(n, StateDomain::Int(lo, hi), b) => {
            let _ = writeln!(
                out,
                "state {}: int in {}..{}{} @{at}",
                n.name,
                print_expr(lo),
                print_expr(hi),
                modifier(b)
            );
        }
        ItemKind::Control(n, ControlDomain::Real(lo, hi)) => {
            let _ = writeln!(
                out,
                "control {}: real in [{}, {}] @{at}",
                n.name,
                print_expr(lo),
                print_expr(hi)
            );
        }
        ItemKind::Control(n, ControlDomain::Set(values)) => {
            let vs: Vec<String> = values.iter().map(print_expr).collect();
            let _ = writeln!(out, "control {} in {{{}}} @{at}", n.name, vs.join(", "));
        }
        ItemKind::Objective { sense, word, .. } => {
            let s = match sense {
                Sense::Minimize => "minimize",
                Sense::Maximize => "maximize",
            };
            let _ = writeln!(out, "objective {s} {} @{at}", word.as_str());
        }
        ItemKind::Discount(e) => {
            let _ = writeln!(out, "discount {} @{at}", print_expr(e));
        }
        ItemKind::DiscountRate(e) => {
            let _ = writeln!(out, "discount rate {} @{at}", print_expr(e));
        }
        ItemKind::Target(g, t) => {
            let _ = writeln!(out, "target {}{} @{at}", print_expr(g), term(t));
        }
        ItemKind::Start(g) => {
            let _ = writeln!(out, "start {} @{at}", print_expr(g));
        }
        ItemKind::StartIn(m, g) => {
            let w = g
                .as_ref()
                .map(|g| format!(" where {}", print_expr(g)))
                .unwrap_or_default();
            let _ = writeln!(out, "start in {}{w} @{at}", m.name);
        }
        ItemKind::Forbid(g) => {
            let _ = writeln!(out, "forbid {} @{at}", print_expr(g));
        }
        ItemKind::Mode(name, items) => {
            let _ = writeln!(out, "mode {} @{at}", name.name);
            for mi in items {
                write_mode_item(out, mi, "  ");
            }
        }
        ItemKind::ModeItem(mi) => write_mode_item(out, mi, ""),
        ItemKind::Behavior(b) => {
            let g = b
                .guard
                .as_ref()
                .map(|g| format!(" when {}", print_expr(g)))
                .unwrap_or_default();
            let body = match &b.body {
                BehaviorBody::Repeat { action, until } => {
                    format!("repeat {} until {}", action.name, print_expr(until))
                }
                BehaviorBody::Hold {
                    controls,
                    law,
                    mode,
                    until,
                } => {
                    let m = mode
                        .as_ref()
                        .map(|m| format!(" in {}", m.name))
                        .unwrap_or_default();
                    let names: Vec<&str> = controls.iter().map(|c| c.name.as_str()).collect();
                    let held = match names.as_slice() {
                        [one] => one.to_string(),
                        _ => format!("({})", names.join(", ")),
                    };
                    format!(
                        "hold {held} = {}{m} until {}",
                        law.show(),
                        print_expr(until)
                    )
                }
            };
            let _ = writeln!(out, "behavior {}{g} = {body} @{at}", b.name.name);
        }
        ItemKind::Solve(settings) | ItemKind::Learn(settings) => {
            let word = if matches!(item.kind, ItemKind::Solve(_)) {
                "solve"
            } else {
                "learn"
            };
            let _ = writeln!(out, "{word} @{at}");
            for s in settings {
                let v = match &s.value {
                    SettingValue::Axis(a, e) => format!("{}: {}", a.name, print_expr(e)),
                    SettingValue::Word(w) => w.name.clone(),
                    SettingValue::Expr(e) => print_expr(e),
                };
                let _ = writeln!(out, "  {} {v} @{}", s.name.name, span(s.span));
            }
        }
    }
}

fn write_branches(out: &mut String, branches: &[Branch], indent: &str) {
    for b in branches {
        let p = b
            .probability
            .as_ref()
            .map(|p| format!("{}: ", print_expr(p)))
            .unwrap_or_default();
        let ups: Vec<String> = b
            .updates
            .iter()
            .map(|u| {
                let v = match &u.value {
                    UpdateValue::Expr(e) => print_expr(e),
                    UpdateValue::Any(a, c) => {
                        format!("any in [{}, {}]", print_expr(a), print_expr(c))
                    }
                    UpdateValue::OneOf(vs) => {
                        let vs: Vec<String> = vs.iter().map(print_expr).collect();
                        format!("one of {{{}}}", vs.join(", "))
                    }
                };
                format!("{} := {v}", u.target.name)
            })
            .collect();
        let _ = writeln!(out, "{indent}  | {p}{} @{}", ups.join("; "), span(b.span));
    }
}

fn write_mode_item(out: &mut String, item: &ModeItem, indent: &str) {
    let at = span(item.span);
    match &item.kind {
        ModeItemKind::Invariant(e) => {
            let _ = writeln!(out, "{indent}invariant {} @{at}", print_expr(e));
        }
        ModeItemKind::Flow(odes) => {
            let _ = writeln!(out, "{indent}flow @{at}");
            for (v, e) in odes {
                let _ = writeln!(out, "{indent}  {}' = {}", v.name, print_expr(e));
            }
        }
        ModeItemKind::Running(t) => {
            let _ = writeln!(
                out,
                "{indent}{} {} @{at}",
                t.word.as_str(),
                print_expr(&t.value)
            );
        }
        ModeItemKind::Action(a) => {
            let g = a
                .guard
                .as_ref()
                .map(|g| format!(" when {}", print_expr(g)))
                .unwrap_or_default();
            let _ = writeln!(
                out,
                "{indent}action {}{g}{} @{at}",
                a.name.name,
                term(&a.term)
            );
            write_branches(out, &a.branches, indent);
        }
        ModeItemKind::Jump(j) | ModeItemKind::Switch(j) => {
            let word = if matches!(item.kind, ModeItemKind::Jump(_)) {
                "jump"
            } else {
                "switch"
            };
            let n = j
                .name
                .as_ref()
                .map(|n| format!(" {}", n.name))
                .unwrap_or_default();
            let g = j
                .guard
                .as_ref()
                .map(|g| format!(" when {}", print_expr(g)))
                .unwrap_or_default();
            let _ = writeln!(
                out,
                "{indent}{word}{n}{g} -> {}{} @{at}",
                j.target.name,
                term(&j.term)
            );
            write_branches(out, &j.resets, indent);
        }
    }
}
