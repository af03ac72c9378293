//! The checker: AST to checked model, with every diagnostic it can find.
//!
//! Input: an [`ast::File`] and the `--set NAME=VALUE` overrides of constants. Output: the
//! [`Model`] when there is no error, and all diagnostics (errors and warnings) in source order.
//! Invariants: the checker never stops at the first error; a declaration with an error is
//! left out of the model but its names stay declared, so one mistake does not cascade into
//! "unknown name" errors; nothing is allocated in proportion to an integer range.

use crate::ast::{self, BinOp, ExprKind, Ident, ItemKind, ModeItemKind, Sense, TermWord, UnOp};
use crate::diagnostic::{Diagnostic, codes};
use crate::eval::{self, Arith};
use crate::model::*;
use crate::span::Span;
use std::collections::HashMap;

/// Default grid points of a real axis without a `grid` setting.
pub const DEFAULT_GRID: u64 = 51;
/// Default levels of a real control without a `control` setting.
pub const DEFAULT_LEVELS: u64 = 5;

/// A `--set NAME=VALUE` override of a constant.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The constant's name.
    pub name: String,
    /// The value as written on the command line.
    pub value: String,
}

/// Checks a parsed file.
pub fn check(file: &ast::File, overrides: &[Override]) -> (Option<Model>, Vec<Diagnostic>) {
    let mut c = Checker::new(overrides);
    let model = c.run(file);
    let mut diags = c.diags;
    diags.sort_by_key(|d| (d.span.start, d.span.end));
    let ok = !crate::diagnostic::has_errors(&diags);
    (model.filter(|_| ok), diags)
}

#[derive(Clone, Debug)]
enum Name {
    /// A declaration with an error: uses of it report nothing more.
    Poisoned,
    Const(Value),
    Let(Option<TExpr>),
    State(usize),
    Control(usize),
}

#[derive(Clone, Copy)]
struct Scope {
    state: bool,
    control: bool,
    condition: bool,
    what: &'static str,
}

const CONST: Scope = Scope {
    state: false,
    control: false,
    condition: false,
    what: "a constant expression",
};
const GUARD: Scope = Scope {
    state: true,
    control: false,
    condition: false,
    what: "a guard",
};
const DYNAMIC: Scope = Scope {
    state: true,
    control: true,
    condition: false,
    what: "an expression over the state and controls",
};
const CONDITION: Scope = Scope {
    state: true,
    control: false,
    condition: true,
    what: "a behavior condition",
};

struct Checker<'o> {
    diags: Vec<Diagnostic>,
    names: HashMap<String, (Name, Span)>,
    overrides: &'o [Override],
    used_overrides: Vec<bool>,
    mode_names: Vec<(String, Span)>,
    sense: Sense,
    sense_span: Option<Span>,
    state_types: Vec<Type>,
    /// Names of lets, states and controls, known before they are declared, so that a
    /// constant using one gets the right message.
    later: HashMap<String, &'static str>,
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The candidate closest to `name` by edit distance, when close enough to be a typo.
pub(crate) fn closest<'a>(
    name: &str,
    candidates: impl Iterator<Item = &'a str>,
) -> Option<&'a str> {
    // Ties go to the longer common prefix (`stat` is `state` rather than `start`).
    let prefix = |c: &str| {
        name.chars()
            .zip(c.chars())
            .take_while(|(a, b)| a == b)
            .count()
    };
    candidates
        .map(|c| (edit_distance(name, c), std::cmp::Reverse(prefix(c)), c))
        .filter(|(d, _, c)| *d <= (name.len().max(c.len()) / 3).max(1))
        .min()
        .map(|(_, _, c)| c)
}

fn lit(v: Value, span: Span) -> TExpr {
    let kind = match v {
        Value::Int(i) => TExprKind::Int(i),
        Value::Real(r) => TExprKind::Real(r),
        Value::Bool(b) => TExprKind::Bool(b),
    };
    TExpr {
        kind,
        ty: v.ty(),
        span,
    }
}

fn to_real(e: TExpr) -> TExpr {
    match e.ty {
        Type::Int => {
            let span = e.span;
            if let TExprKind::Int(v) = e.kind {
                return lit(Value::Real(v as f64), span);
            }
            TExpr {
                kind: TExprKind::ToReal(Box::new(e)),
                ty: Type::Real,
                span,
            }
        }
        _ => e,
    }
}

impl<'o> Checker<'o> {
    fn new(overrides: &'o [Override]) -> Self {
        Checker {
            diags: Vec::new(),
            names: HashMap::new(),
            overrides,
            used_overrides: vec![false; overrides.len()],
            mode_names: Vec::new(),
            sense: Sense::Minimize,
            sense_span: None,
            state_types: Vec::new(),
            later: HashMap::new(),
        }
    }

    fn err(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    fn declare(&mut self, id: &Ident, name: Name) {
        if let Some((_, first)) = self.names.get(&id.name) {
            let first = *first;
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_NAME,
                    format!("`{}` is declared twice", id.name),
                    id.span,
                )
                .with_label("declared again here")
                .with_secondary(first, "first declared here")
                .with_help(
                    "constants, lets, state variables and controls share one namespace; rename one",
                ),
            );
            return;
        }
        self.names.insert(id.name.clone(), (name, id.span));
    }

    // -----------------------------------------------------------------------------------------
    // Expressions

    fn expr(&mut self, e: &ast::Expr, scope: Scope) -> Option<TExpr> {
        let span = e.span;
        let t = match &e.kind {
            ExprKind::Int(v) => lit(Value::Int(*v), span),
            ExprKind::Real(v) => lit(Value::Real(*v), span),
            ExprKind::Bool(v) => lit(Value::Bool(*v), span),
            ExprKind::Name(n) => return self.name(n, span, scope),
            ExprKind::Unary(op, a) => {
                let a = self.expr(a, scope)?;
                match op {
                    UnOp::Neg if a.ty == Type::Bool => {
                        return self.mismatch(span, "a number", &a, "use `!` to negate a bool");
                    }
                    UnOp::Not if a.ty != Type::Bool => {
                        return self.mismatch(span, "a bool", &a, "compare it, e.g. `x != 0`");
                    }
                    _ => {}
                }
                let ty = a.ty;
                self.fold(TExpr {
                    kind: TExprKind::Unary(*op, Box::new(a)),
                    ty,
                    span,
                })?
            }
            ExprKind::Binary(op, a, b) => {
                let a = self.expr(a, scope);
                let b = self.expr(b, scope);
                let (a, b) = (a?, b?);
                self.binary(*op, a, b, span)?
            }
            ExprKind::If(c, a, b) => {
                let c = self.expr(c, scope);
                let a = self.expr(a, scope);
                let b = self.expr(b, scope);
                let (c, a, b) = (c?, a?, b?);
                if c.ty != Type::Bool {
                    return self.mismatch(
                        c.span,
                        "a bool condition",
                        &c,
                        "compare it, e.g. `x > 0`",
                    );
                }
                let (a, b, ty) = match (a.ty, b.ty) {
                    (x, y) if x == y => (a, b, x),
                    (Type::Int, Type::Real) | (Type::Real, Type::Int) => {
                        (to_real(a), to_real(b), Type::Real)
                    }
                    _ => {
                        let (at, bt) = (a.ty, b.ty);
                        self.err(
                            Diagnostic::error(
                                codes::TYPE_MISMATCH,
                                format!(
                                    "the branches of `if` have different types: {} and {}",
                                    at.name(),
                                    bt.name()
                                ),
                                span,
                            )
                            .with_secondary(a.span, format!("this is {}", at.name()))
                            .with_secondary(b.span, format!("this is {}", bt.name())),
                        );
                        return None;
                    }
                };
                if let Some(Value::Bool(v)) = c.constant() {
                    return Some(if v { a } else { b });
                }
                TExpr {
                    kind: TExprKind::If(Box::new(c), Box::new(a), Box::new(b)),
                    ty,
                    span,
                }
            }
            ExprKind::Call(f, args) => self.call(f, args, span, scope)?,
            ExprKind::Blocked
            | ExprKind::Jumped
            | ExprKind::Steps
            | ExprKind::Time
            | ExprKind::InMode(_) => {
                if !scope.condition {
                    let word = match &e.kind {
                        ExprKind::Blocked => "blocked",
                        ExprKind::Jumped => "jumped",
                        ExprKind::Steps => "steps",
                        ExprKind::Time => "time",
                        _ => "in MODE",
                    };
                    self.err(
                        Diagnostic::error(
                            codes::CONDITION_ONLY,
                            format!(
                                "`{word}` is only meaningful in a behavior's `until` condition"
                            ),
                            span,
                        )
                        .with_label(format!("not allowed in {}", scope.what)),
                    );
                    return None;
                }
                match &e.kind {
                    ExprKind::Blocked => TExpr {
                        kind: TExprKind::Blocked,
                        ty: Type::Bool,
                        span,
                    },
                    ExprKind::Jumped => TExpr {
                        kind: TExprKind::Jumped,
                        ty: Type::Bool,
                        span,
                    },
                    ExprKind::Steps => TExpr {
                        kind: TExprKind::Steps,
                        ty: Type::Int,
                        span,
                    },
                    ExprKind::Time => TExpr {
                        kind: TExprKind::Time,
                        ty: Type::Real,
                        span,
                    },
                    ExprKind::InMode(m) => {
                        let i = self.mode_ref(m)?;
                        TExpr {
                            kind: TExprKind::InMode(i),
                            ty: Type::Bool,
                            span,
                        }
                    }
                    _ => return None,
                }
            }
        };
        Some(t)
    }

    fn mismatch(&mut self, span: Span, expected: &str, found: &TExpr, help: &str) -> Option<TExpr> {
        self.err(
            Diagnostic::error(
                codes::TYPE_MISMATCH,
                format!("expected {expected}, found {}", found.ty.name()),
                span,
            )
            .with_secondary(found.span, format!("this is {}", found.ty.name()))
            .with_help(help.to_string()),
        );
        None
    }

    fn name(&mut self, n: &str, span: Span, scope: Scope) -> Option<TExpr> {
        let Some((name, _)) = self.names.get(n).cloned() else {
            if let Some(kind) = self.later.get(n) {
                self.err(
                    Diagnostic::error(codes::NOT_CONSTANT, format!("`{n}` is a {kind}, which {} cannot use", scope.what), span)
                        .with_label("not a constant")
                        .with_help("constants are evaluated before the model's variables; use a `let` for expressions over the state"),
                );
                return None;
            }
            let suggestion = closest(n, self.names.keys().map(String::as_str)).map(str::to_string);
            let mut d = Diagnostic::error(codes::UNKNOWN_NAME, format!("unknown name `{n}`"), span)
                .with_label("not declared");
            if let Some(s) = suggestion {
                d = d.with_help(format!("did you mean `{s}`?"));
            } else {
                d = d.with_help(
                    "declare it with `const`, `let`, `state` or `control` before its use",
                );
            }
            self.err(d);
            return None;
        };
        match name {
            Name::Poisoned => None,
            Name::Const(v) => Some(lit(v, span)),
            Name::Let(None) => None,
            Name::Let(Some(e)) => {
                if !scope.state && !is_constant_free(&e) {
                    self.err(
                        Diagnostic::error(
                            codes::NOT_CONSTANT,
                            format!(
                                "`{n}` depends on the state, but {} is needed here",
                                scope.what
                            ),
                            span,
                        )
                        .with_help("use a `const` here"),
                    );
                    return None;
                }
                if !scope.control && e.uses_control() {
                    self.err(
                        Diagnostic::error(
                            codes::TYPE_MISMATCH,
                            format!(
                                "`{n}` uses a control, which is not available in {}",
                                scope.what
                            ),
                            span,
                        )
                        .with_help("controls may appear in flows and running costs only"),
                    );
                    return None;
                }
                let mut e = e;
                e.span = span;
                Some(e)
            }
            Name::State(i) => {
                if !scope.state {
                    self.err(
                        Diagnostic::error(
                            codes::NOT_CONSTANT,
                            format!("state variable `{n}` cannot be used in {}", scope.what),
                            span,
                        )
                        .with_label("not a constant")
                        .with_help("use a `const` here"),
                    );
                    return None;
                }
                let ty = self.state_types.get(i).copied().unwrap_or(Type::Real);
                Some(TExpr {
                    kind: TExprKind::State(i),
                    ty,
                    span,
                })
            }
            Name::Control(i) => {
                if !scope.control {
                    self.err(
                        Diagnostic::error(
                            codes::TYPE_MISMATCH,
                            format!("control `{n}` cannot be used in {}", scope.what),
                            span,
                        )
                        .with_label("controls are not available here")
                        .with_help("controls may appear in flows and running costs only"),
                    );
                    return None;
                }
                Some(TExpr {
                    kind: TExprKind::Control(i),
                    ty: Type::Real,
                    span,
                })
            }
        }
    }
}

fn with_article(t: Type) -> &'static str {
    match t {
        Type::Int => "an int",
        Type::Real => "a real",
        Type::Bool => "a bool",
    }
}

/// `None` (not written) is fine, `Some(None)` (written, with an error) is not.
fn lift<T>(o: Option<Option<T>>) -> Option<Option<T>> {
    o.map_or(Some(None), |x| x.map(Some))
}

fn is_constant_free(e: &TExpr) -> bool {
    let mut free = true;
    e.visit(&mut |x| {
        if matches!(
            x.kind,
            TExprKind::State(_)
                | TExprKind::Control(_)
                | TExprKind::Blocked
                | TExprKind::Jumped
                | TExprKind::Steps
                | TExprKind::Time
                | TExprKind::InMode(_)
        ) {
            free = false;
        }
    });
    free
}

impl Checker<'_> {
    fn binary(&mut self, op: BinOp, a: TExpr, b: TExpr, span: Span) -> Option<TExpr> {
        use BinOp::*;
        let (a, b, ty) = match op {
            Or | And => {
                for x in [&a, &b] {
                    if x.ty != Type::Bool {
                        let sym = op.symbol();
                        return self.mismatch(
                            x.span,
                            &format!("a bool operand of `{sym}`"),
                            x,
                            "compare it, e.g. `x > 0`",
                        );
                    }
                }
                (a, b, Type::Bool)
            }
            Eq | Ne | Lt | Le | Gt | Ge => {
                let ordered = !matches!(op, Eq | Ne);
                match (a.ty, b.ty) {
                    (Type::Bool, Type::Bool) if !ordered => (a, b, Type::Bool),
                    (Type::Int, Type::Int) => (a, b, Type::Bool),
                    (Type::Bool, _) | (_, Type::Bool) => {
                        let x = if a.ty == Type::Bool { a } else { b };
                        let sym = op.symbol();
                        return self.mismatch(
                            x.span,
                            &format!("a number operand of `{sym}`"),
                            &x,
                            "bools can only be compared with `==` and `!=` to bools",
                        );
                    }
                    _ => (to_real(a), to_real(b), Type::Bool),
                }
            }
            Add | Sub | Mul | Div | Pow => {
                for x in [&a, &b] {
                    if x.ty == Type::Bool {
                        let sym = op.symbol();
                        return self.mismatch(
                            x.span,
                            &format!("a number operand of `{sym}`"),
                            x,
                            "write `if c then 1 else 0` to turn a bool into a number",
                        );
                    }
                }
                if matches!(op, Div | Pow) || a.ty == Type::Real || b.ty == Type::Real {
                    (to_real(a), to_real(b), Type::Real)
                } else {
                    (a, b, Type::Int)
                }
            }
        };
        self.fold(TExpr {
            kind: TExprKind::Binary(op, Box::new(a), Box::new(b)),
            ty,
            span,
        })
    }

    fn call(&mut self, f: &Ident, args: &[ast::Expr], span: Span, scope: Scope) -> Option<TExpr> {
        let Some((func, _, arity)) = Func::ALL.iter().find(|(_, n, _)| *n == f.name).copied()
        else {
            let names = Func::ALL.iter().map(|(_, n, _)| *n);
            let mut d = Diagnostic::error(
                codes::BAD_CALL,
                format!("unknown function `{}`", f.name),
                f.span,
            )
            .with_label("not a built-in function");
            d = match closest(&f.name, names) {
                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                None => d.with_note("the functions are abs min max sqrt exp ln sin cos tan atan2 tanh floor ceil round clamp sign"),
            };
            self.err(d);
            return None;
        };
        if args.len() != arity {
            self.err(
                Diagnostic::error(
                    codes::BAD_CALL,
                    format!(
                        "`{}` takes {arity} argument{}, but {} {} given",
                        f.name,
                        if arity == 1 { "" } else { "s" },
                        args.len(),
                        if args.len() == 1 { "was" } else { "were" }
                    ),
                    span,
                )
                .with_label("wrong number of arguments"),
            );
            return None;
        }
        let checked: Vec<Option<TExpr>> = args.iter().map(|a| self.expr(a, scope)).collect();
        let mut args: Vec<TExpr> = checked.into_iter().collect::<Option<_>>()?;
        for a in &args {
            if a.ty == Type::Bool {
                return self.mismatch(
                    a.span,
                    &format!("a number argument of `{}`", f.name),
                    a,
                    "functions take numbers",
                );
            }
        }
        let polymorphic = matches!(
            func,
            Func::Abs | Func::Min | Func::Max | Func::Clamp | Func::Sign
        );
        let all_int = args.iter().all(|a| a.ty == Type::Int);
        let ty = match func {
            Func::Floor | Func::Ceil | Func::Round => Type::Int,
            _ if polymorphic && all_int => Type::Int,
            _ => Type::Real,
        };
        let rounding = matches!(func, Func::Floor | Func::Ceil | Func::Round);
        if !(all_int && (polymorphic || rounding)) {
            args = args.into_iter().map(to_real).collect();
        }
        self.fold(TExpr {
            kind: TExprKind::Call(func, args),
            ty,
            span,
        })
    }

    /// Folds a node whose operands are all constants.
    fn fold(&mut self, e: TExpr) -> Option<TExpr> {
        let span = e.span;
        let result = match &e.kind {
            TExprKind::Unary(op, a) => match a.constant() {
                Some(v) => eval::unary(*op, v, Arith::Checked),
                None => return Some(e),
            },
            TExprKind::Binary(op, a, b) => match (a.constant(), b.constant()) {
                (Some(x), Some(y)) => eval::binary(*op, x, y, Arith::Checked),
                _ => return Some(e),
            },
            TExprKind::Call(f, args) => {
                let vals: Option<Vec<Value>> = args.iter().map(TExpr::constant).collect();
                match vals {
                    Some(vs) => eval::call(*f, &vs, Arith::Checked),
                    None => return Some(e),
                }
            }
            _ => return Some(e),
        };
        match result {
            Ok(v) => Some(lit(v, span)),
            Err(eval::EvalError(msg)) => {
                self.err(
                    Diagnostic::error(
                        codes::CONST_EVAL,
                        format!("cannot evaluate this constant: {msg}"),
                        span,
                    )
                    .with_label(msg),
                );
                None
            }
        }
    }

    fn constant(&mut self, e: &ast::Expr) -> Option<Value> {
        let t = self.expr(e, CONST)?;
        match t.constant() {
            Some(v) => Some(v),
            None => {
                self.err(
                    Diagnostic::error(
                        codes::NOT_CONSTANT,
                        "expected a constant expression",
                        e.span,
                    )
                    .with_help("only constants and numbers may appear here"),
                );
                None
            }
        }
    }

    fn const_real(&mut self, e: &ast::Expr) -> Option<f64> {
        match self.constant(e)? {
            Value::Bool(_) => {
                self.err(Diagnostic::error(
                    codes::TYPE_MISMATCH,
                    "expected a number, found bool",
                    e.span,
                ));
                None
            }
            v => Some(v.as_f64()),
        }
    }

    fn const_int(&mut self, e: &ast::Expr, what: &str) -> Option<i64> {
        match self.constant(e)? {
            Value::Int(v) => Some(v),
            v => {
                self.err(
                    Diagnostic::error(
                        codes::TYPE_MISMATCH,
                        format!("{what} must be an int, found {}", v.ty().name()),
                        e.span,
                    )
                    .with_help("write a whole number, or use `floor`/`round`"),
                );
                None
            }
        }
    }

    fn typed(&mut self, e: &ast::Expr, scope: Scope, want: Type, what: &str) -> Option<TExpr> {
        let t = self.expr(e, scope)?;
        match (want, t.ty) {
            (a, b) if a == b => Some(t),
            (Type::Real, Type::Int) => Some(to_real(t)),
            _ => {
                let help = match want {
                    Type::Bool => "write a comparison, e.g. `x > 0`",
                    _ => "write a number-valued expression",
                };
                self.mismatch(t.span, &format!("{what} of type {}", want.name()), &t, help)
            }
        }
    }

    fn term(&mut self, t: &ast::Term, scope: Scope) -> Option<TExpr> {
        self.word(t.word, t.word_span);
        self.typed(&t.value, scope, Type::Real, "a cost")
    }

    fn word(&mut self, word: TermWord, span: Span) {
        let expected = match self.sense {
            Sense::Minimize => TermWord::Cost,
            Sense::Maximize => TermWord::Reward,
        };
        if word != expected {
            let objective = match self.sense {
                Sense::Minimize => "objective minimize cost",
                Sense::Maximize => "objective maximize reward",
            };
            let mut d = Diagnostic::error(
                codes::OBJECTIVE_WORD,
                format!("`{}` under `{objective}`", word.as_str()),
                span,
            )
            .with_label(format!("write `{}` here", expected.as_str()))
            .with_help(format!(
                "the objective is `{objective}`, so every term says `{}`",
                expected.as_str()
            ));
            if let Some(s) = self.sense_span {
                d = d.with_secondary(s, "the objective is declared here");
            } else {
                d = d.with_note("without an `objective` line the objective is `minimize cost`");
            }
            self.err(d);
        }
    }

    fn mode_ref(&mut self, m: &Ident) -> Option<usize> {
        if let Some(i) = self.mode_names.iter().position(|(n, _)| *n == m.name) {
            return Some(i);
        }
        let s =
            closest(&m.name, self.mode_names.iter().map(|(n, _)| n.as_str())).map(str::to_string);
        let mut d = Diagnostic::error(
            codes::UNKNOWN_MODE,
            format!("unknown mode `{}`", m.name),
            m.span,
        )
        .with_label("no mode has this name");
        if let Some(s) = s {
            d = d.with_help(format!("did you mean `{s}`?"));
        } else {
            let all: Vec<&str> = self.mode_names.iter().map(|(n, _)| n.as_str()).collect();
            d = d.with_note(format!("the modes are: {}", all.join(", ")));
        }
        self.err(d);
        None
    }

    fn state_var(&mut self, id: &Ident, what: &str) -> Option<usize> {
        match self.names.get(&id.name) {
            Some((Name::State(i), _)) => Some(*i),
            Some(_) => {
                self.err(
                    Diagnostic::error(
                        codes::BAD_UPDATE,
                        format!("`{}` is not a state variable, so {what}", id.name),
                        id.span,
                    )
                    .with_label("not a state variable"),
                );
                None
            }
            None => {
                self.name(&id.name, id.span, GUARD);
                None
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Declarations

struct Settings {
    grid: HashMap<usize, u64>,
    levels: HashMap<usize, u64>,
    solve: SolveSettings,
    learn: LearnSettings,
}

impl Checker<'_> {
    fn run(&mut self, file: &ast::File) -> Option<Model> {
        // Objective first: the cost/reward word rule applies to every term.
        let mut objective_seen: Option<Span> = None;
        for item in &file.items {
            if let ItemKind::Objective {
                sense,
                sense_span,
                word,
                word_span,
            } = &item.kind
            {
                if let Some(first) = objective_seen {
                    self.err(
                        Diagnostic::error(
                            codes::DUPLICATE_DECL,
                            "the objective is declared twice",
                            item.span,
                        )
                        .with_secondary(first, "first declared here"),
                    );
                    continue;
                }
                objective_seen = Some(item.span);
                self.sense = *sense;
                self.sense_span = Some(*sense_span);
                self.word(*word, *word_span);
            }
        }

        // Modes: names first, so that jumps may point forward.
        let explicit_modes: Vec<(&Ident, &Vec<ast::ModeItem>)> = file
            .items
            .iter()
            .filter_map(|i| match &i.kind {
                ItemKind::Mode(n, items) => Some((n, items)),
                _ => None,
            })
            .collect();
        let top_items: Vec<&ast::ModeItem> = file
            .items
            .iter()
            .filter_map(|i| match &i.kind {
                ItemKind::ModeItem(mi) => Some(mi),
                _ => None,
            })
            .collect();
        if !explicit_modes.is_empty() {
            for mi in &top_items {
                self.err(
                    Diagnostic::error(
                        codes::MISPLACED,
                        "this declaration belongs inside a `mode` block",
                        mi.span,
                    )
                    .with_label("written at top level")
                    .with_help(
                        "a model with `mode` blocks has no implicit mode; move it into one of them",
                    ),
                );
            }
        }
        if explicit_modes.is_empty() {
            self.mode_names.push(("main".to_string(), file.system.span));
        }
        for (n, _) in &explicit_modes {
            if let Some((_, first)) = self.mode_names.iter().find(|(m, _)| *m == n.name) {
                let first = *first;
                self.err(
                    Diagnostic::error(
                        codes::DUPLICATE_NAME,
                        format!("mode `{}` is declared twice", n.name),
                        n.span,
                    )
                    .with_secondary(first, "first declared here"),
                );
            }
            self.mode_names.push((n.name.clone(), n.span));
        }

        // Constants, lets, states and controls, in declaration order.
        let mut consts = Vec::new();
        let mut states = Vec::new();
        let mut controls = Vec::new();
        for item in &file.items {
            let (n, kind) = match &item.kind {
                ItemKind::Let(n, _) => (n, "`let`"),
                ItemKind::State(n, _) => (n, "state variable"),
                ItemKind::Control(n, _) => (n, "control"),
                _ => continue,
            };
            self.later.entry(n.name.clone()).or_insert(kind);
        }
        // Constants first (each may use the ones before it), so that every later declaration
        // and setting may use any constant.
        for item in &file.items {
            if let ItemKind::Const(n, e) = &item.kind {
                let v = self.const_value(n, e);
                if let Some(v) = v {
                    consts.push((n.name.clone(), v));
                }
                self.declare(n, v.map_or(Name::Poisoned, Name::Const));
            }
        }
        let settings = self.settings(file);
        for item in &file.items {
            match &item.kind {
                ItemKind::Let(n, e) => {
                    let t = self.expr(e, DYNAMIC);
                    self.declare(n, Name::Let(t));
                }
                ItemKind::State(n, d) => {
                    let domain = match d {
                        ast::StateDomain::Int(lo, hi) => {
                            let lo_v = self.const_int(lo, "the low end of an int range");
                            let hi_v = self.const_int(hi, "the high end of an int range");
                            match (lo_v, hi_v) {
                                (Some(l), Some(h)) if l > h => {
                                    self.err(
                                        Diagnostic::error(
                                            codes::EMPTY_RANGE,
                                            format!("the range {l}..{h} of `{}` is empty", n.name),
                                            lo.span.to(hi.span),
                                        )
                                        .with_label("low end above high end")
                                        .with_help("ranges are inclusive and written low..high"),
                                    );
                                    None
                                }
                                (Some(lo), Some(hi)) => Some(Domain::Int { lo, hi }),
                                _ => None,
                            }
                        }
                        ast::StateDomain::Real(lo, hi) => {
                            let idx = states.len();
                            let points = settings.grid.get(&idx).copied().unwrap_or(DEFAULT_GRID);
                            self.interval(n, lo, hi)
                                .map(|(lo, hi)| Domain::Real { lo, hi, points })
                        }
                    };
                    let ty = match d {
                        ast::StateDomain::Int(..) => Type::Int,
                        ast::StateDomain::Real(..) => Type::Real,
                    };
                    if !self.names.contains_key(&n.name) {
                        self.state_types.push(ty);
                        let i = states.len();
                        states.push(StateVar {
                            name: n.name.clone(),
                            domain: domain.unwrap_or(match ty {
                                Type::Int => Domain::Int { lo: 0, hi: 0 },
                                _ => Domain::Real {
                                    lo: 0.0,
                                    hi: 1.0,
                                    points: 2,
                                },
                            }),
                            span: n.span,
                        });
                        self.declare(n, Name::State(i));
                    } else {
                        self.declare(n, Name::State(0));
                    }
                }
                ItemKind::Control(n, d) => {
                    let idx = controls.len();
                    let domain = match d {
                        ast::ControlDomain::Real(lo, hi) => {
                            let levels =
                                settings.levels.get(&idx).copied().unwrap_or(DEFAULT_LEVELS);
                            self.interval(n, lo, hi)
                                .map(|(lo, hi)| ControlDomain::Real { lo, hi, levels })
                        }
                        ast::ControlDomain::Set(vs) => {
                            let vals: Vec<Option<f64>> =
                                vs.iter().map(|v| self.const_real(v)).collect();
                            let vals: Option<Vec<f64>> = vals.into_iter().collect();
                            vals.map(ControlDomain::Set)
                        }
                    };
                    if !self.names.contains_key(&n.name) {
                        controls.push(Control {
                            name: n.name.clone(),
                            domain: domain.unwrap_or(ControlDomain::Set(vec![0.0])),
                            span: n.span,
                        });
                        self.declare(n, Name::Control(idx));
                    } else {
                        self.declare(n, Name::Control(0));
                    }
                }
                _ => {}
            }
        }
        for (i, o) in self.overrides.iter().enumerate() {
            if !self.used_overrides[i] {
                let known: Vec<&str> = consts.iter().map(|(n, _)| n.as_str()).collect();
                let mut d = Diagnostic::error(
                    codes::BAD_OVERRIDE,
                    format!(
                        "`--set {}={}` names no constant of this model",
                        o.name, o.value
                    ),
                    file.system.span,
                )
                .with_label("in this model");
                d = if known.is_empty() {
                    d.with_note("the model declares no `const`")
                } else {
                    d.with_note(format!("its constants are: {}", known.join(", ")))
                };
                self.err(d);
            }
        }

        // Model-level declarations.
        let mut discount = Discount::None;
        let mut discount_seen: Option<Span> = None;
        let mut targets = Vec::new();
        let mut starts = Vec::new();
        let mut forbids = Vec::new();
        let mut behaviors = Vec::new();
        for item in &file.items {
            match &item.kind {
                ItemKind::Discount(e) | ItemKind::DiscountRate(e) => {
                    if let Some(first) = discount_seen {
                        self.err(
                            Diagnostic::error(
                                codes::DUPLICATE_DECL,
                                "the discount is declared twice",
                                item.span,
                            )
                            .with_secondary(first, "first declared here"),
                        );
                        continue;
                    }
                    discount_seen = Some(item.span);
                    let rate = matches!(item.kind, ItemKind::DiscountRate(_));
                    if let Some(v) = self.const_real(e) {
                        if rate && v < 0.0 {
                            self.err(
                                Diagnostic::error(
                                    codes::DISCOUNT_RANGE,
                                    format!("the discount rate {v} is negative"),
                                    e.span,
                                )
                                .with_help("a rate lambda >= 0 discounts by exp(-lambda * t)"),
                            );
                        } else if !(rate || v > 0.0 && v <= 1.0) {
                            self.err(
                                Diagnostic::error(
                                    codes::DISCOUNT_RANGE,
                                    format!("the discount factor {v} is outside (0, 1]"),
                                    e.span,
                                )
                                .with_label("must be above 0 and at most 1")
                                .with_help(
                                    "for a continuous-time rate write `discount rate LAMBDA`",
                                ),
                            );
                        } else {
                            discount = if rate {
                                Discount::Rate(v)
                            } else {
                                Discount::Factor(v)
                            };
                        }
                    }
                }
                ItemKind::Target(g, t) => {
                    let guard = self.typed(g, GUARD, Type::Bool, "a target condition");
                    let terminal = t.as_ref().map(|t| self.term(t, GUARD));
                    if let (Some(guard), Some(terminal)) = (guard, lift(terminal)) {
                        targets.push(Target {
                            guard,
                            terminal,
                            span: item.span,
                        });
                    }
                }
                ItemKind::Start(g) => {
                    if let Some(guard) = self.typed(g, GUARD, Type::Bool, "a start condition") {
                        starts.push(Start {
                            mode: None,
                            guard,
                            span: item.span,
                        });
                    }
                }
                ItemKind::StartIn(m, g) => {
                    let mode = self.mode_ref(m);
                    let guard = match g {
                        Some(g) => self.typed(g, GUARD, Type::Bool, "a start condition"),
                        None => Some(lit(Value::Bool(true), m.span)),
                    };
                    if let (Some(mode), Some(guard)) = (mode, guard) {
                        starts.push(Start {
                            mode: Some(mode),
                            guard,
                            span: item.span,
                        });
                    }
                }
                ItemKind::Forbid(g) => {
                    if let Some(f) = self.typed(g, GUARD, Type::Bool, "a forbid condition") {
                        forbids.push(f);
                    }
                }
                _ => {}
            }
        }

        // Modes.
        let mut modes = Vec::new();
        if explicit_modes.is_empty() {
            modes.push(self.mode("main", file.system.span, &top_items, &states));
        } else {
            for (n, items) in &explicit_modes {
                let refs: Vec<&ast::ModeItem> = items.iter().collect();
                modes.push(self.mode(&n.name, n.span, &refs, &states));
            }
        }

        // Behaviors.
        let mut behavior_names: Vec<(String, Span)> = Vec::new();
        for item in &file.items {
            if let ItemKind::Behavior(b) = &item.kind {
                if let Some((_, first)) = behavior_names.iter().find(|(n, _)| *n == b.name.name) {
                    let first = *first;
                    self.err(
                        Diagnostic::error(
                            codes::DUPLICATE_NAME,
                            format!("behavior `{}` is declared twice", b.name.name),
                            b.name.span,
                        )
                        .with_secondary(first, "first declared here"),
                    );
                    continue;
                }
                behavior_names.push((b.name.name.clone(), b.name.span));
                if let Some(beh) = self.behavior(b, item.span, &modes) {
                    behaviors.push(beh);
                }
            }
        }

        if discount == Discount::None && targets.is_empty() && discount_seen.is_none() {
            self.err(
                Diagnostic::warning(
                    codes::MAY_DIVERGE,
                    "this model has neither a discount nor a target: its values may diverge",
                    file.system.span,
                )
                .with_label("in this system")
                .with_help(
                    "add `discount 0.95` (or `discount rate LAMBDA` for flows) or a `target`",
                ),
            );
        }

        let model = Model {
            name: file.system.name.clone(),
            sense: self.sense,
            consts,
            states,
            controls,
            discount,
            targets,
            starts,
            forbids,
            modes,
            behaviors,
            solve: settings.solve,
            learn: settings.learn,
        };
        if crate::diagnostic::has_errors(&self.diags) {
            return None;
        }
        let graph = crate::graph::ModeGraph::new(&model);
        self.diags.extend(graph.diagnostics(&model));
        Some(model)
    }

    fn const_value(&mut self, n: &Ident, e: &ast::Expr) -> Option<Value> {
        if let Some(i) = self.overrides.iter().position(|o| o.name == n.name) {
            self.used_overrides[i] = true;
            let text = self.overrides[i].value.trim().to_string();
            let parsed = if text.contains(['.', 'e', 'E']) || text.contains("inf") {
                text.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .map(Value::Real)
            } else if text == "true" || text == "false" {
                Some(Value::Bool(text == "true"))
            } else {
                text.parse::<i64>().ok().map(Value::Int)
            };
            // The declared expression is still checked, so its errors are not hidden.
            let declared = self.constant(e);
            return match (parsed, declared) {
                (Some(v), Some(d))
                    if v.ty() != d.ty() && !(v.ty() == Type::Int && d.ty() == Type::Real) =>
                {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_OVERRIDE,
                            format!(
                                "`--set {}={text}` gives {}, but `{}` is {}",
                                n.name,
                                with_article(v.ty()),
                                n.name,
                                with_article(d.ty())
                            ),
                            n.span,
                        )
                        .with_label("declared here"),
                    );
                    None
                }
                (Some(Value::Int(v)), Some(Value::Real(_))) => Some(Value::Real(v as f64)),
                (Some(v), _) => Some(v),
                (None, _) => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_OVERRIDE,
                            format!("`--set {}={text}`: `{text}` is not a number", n.name),
                            n.span,
                        )
                        .with_label("the constant overridden")
                        .with_help("write `--set NAME=VALUE` with a number, e.g. `--set N=30`"),
                    );
                    None
                }
            };
        }
        self.constant(e)
    }

    fn interval(&mut self, n: &Ident, lo: &ast::Expr, hi: &ast::Expr) -> Option<(f64, f64)> {
        let l = self.const_real(lo);
        let h = self.const_real(hi);
        let (l, h) = (l?, h?);
        if l >= h {
            self.err(
                Diagnostic::error(
                    codes::EMPTY_RANGE,
                    format!("the interval [{l}, {h}] of `{}` is empty", n.name),
                    lo.span.to(hi.span),
                )
                .with_label("the low end must be below the high end"),
            );
            return None;
        }
        Some((l, h))
    }
}

impl Checker<'_> {
    fn mode(
        &mut self,
        name: &str,
        span: Span,
        items: &[&ast::ModeItem],
        states: &[StateVar],
    ) -> Mode {
        let mut mode = Mode {
            name: name.to_string(),
            invariant: None,
            flow: Vec::new(),
            running: None,
            actions: Vec::new(),
            jumps: Vec::new(),
            switches: Vec::new(),
            span,
        };
        let mut seen: HashMap<&'static str, Span> = HashMap::new();
        let mut once = |c: &mut Self, what: &'static str, at: Span| -> bool {
            if let Some(first) = seen.get(what) {
                c.err(
                    Diagnostic::error(
                        codes::DUPLICATE_DECL,
                        format!("mode `{name}` has a second `{what}`"),
                        at,
                    )
                    .with_secondary(*first, "the first one")
                    .with_help(format!("a mode has at most one `{what}`; combine them")),
                );
                return false;
            }
            seen.insert(what, at);
            true
        };
        for item in items {
            match &item.kind {
                ModeItemKind::Invariant(g) => {
                    if once(self, "invariant", item.span) {
                        mode.invariant = self.typed(g, GUARD, Type::Bool, "an invariant");
                    }
                }
                ModeItemKind::Flow(odes) => {
                    if !once(self, "flow", item.span) {
                        continue;
                    }
                    for (v, e) in odes {
                        let rhs = self.typed(e, DYNAMIC, Type::Real, "a derivative");
                        let var = match self.names.get(&v.name) {
                            Some((Name::State(i), _))
                                if states
                                    .get(*i)
                                    .is_some_and(|s| matches!(s.domain, Domain::Real { .. })) =>
                            {
                                Some(*i)
                            }
                            Some((Name::State(_), _)) => {
                                self.err(
                                    Diagnostic::error(codes::BAD_FLOW, format!("`{}` is an int state variable; flows apply to real state only", v.name), v.span)
                                        .with_label("declared `int`")
                                        .with_help("declare it `real in [LO, HI]`, or change it with discrete `action`s"),
                                );
                                None
                            }
                            Some(_) => {
                                self.err(
                                    Diagnostic::error(
                                        codes::BAD_FLOW,
                                        format!(
                                            "`{}` is not a state variable, so it has no derivative",
                                            v.name
                                        ),
                                        v.span,
                                    )
                                    .with_label("not a state variable"),
                                );
                                None
                            }
                            None => {
                                self.name(&v.name, v.span, GUARD);
                                None
                            }
                        };
                        if let Some(var) = var {
                            if mode.flow.iter().any(|(x, _)| *x == var) {
                                self.err(Diagnostic::error(
                                    codes::BAD_FLOW,
                                    format!("`{}'` is given twice in this flow", v.name),
                                    v.span,
                                ));
                            } else if let Some(rhs) = rhs {
                                mode.flow.push((var, rhs));
                            }
                        }
                    }
                }
                ModeItemKind::Running(t) => {
                    if once(self, "cost", item.span) {
                        mode.running = self.term(t, DYNAMIC);
                    }
                }
                ModeItemKind::Action(a) => {
                    if let Some(first) = mode.actions.iter().find(|x| x.name == a.name.name) {
                        let first = first.span;
                        self.err(
                            Diagnostic::error(
                                codes::DUPLICATE_NAME,
                                format!(
                                    "action `{}` is declared twice in mode `{name}`",
                                    a.name.name
                                ),
                                a.name.span,
                            )
                            .with_secondary(first, "first declared here"),
                        );
                        continue;
                    }
                    let guard = a
                        .guard
                        .as_ref()
                        .map(|g| self.typed(g, GUARD, Type::Bool, "a guard"));
                    let cost = a.term.as_ref().map(|t| self.term(t, GUARD));
                    let branches = self.branches(&a.branches, item.span, false);
                    if let (Some(guard), Some(cost), Some(branches)) =
                        (lift(guard), lift(cost), branches)
                    {
                        mode.actions.push(Action {
                            name: a.name.name.clone(),
                            guard,
                            branches,
                            cost,
                            span: item.span,
                        });
                    } else {
                        // Keep the name so that behaviors repeating it do not report it missing.
                        mode.actions.push(Action {
                            name: a.name.name.clone(),
                            guard: None,
                            branches: Vec::new(),
                            cost: None,
                            span: item.span,
                        });
                    }
                }
                ModeItemKind::Jump(j) | ModeItemKind::Switch(j) => {
                    let is_switch = matches!(item.kind, ModeItemKind::Switch(_));
                    let target = self.mode_ref(&j.target);
                    let guard = j
                        .guard
                        .as_ref()
                        .map(|g| self.typed(g, GUARD, Type::Bool, "a guard"));
                    let cost = j.term.as_ref().map(|t| self.term(t, GUARD));
                    let resets = self.resets(&j.resets, item.span, is_switch);
                    let default_name = format!("to_{}", j.target.name);
                    let jname = j.name.as_ref().map_or(default_name, |n| n.name.clone());
                    let list = if is_switch {
                        &mode.switches
                    } else {
                        &mode.jumps
                    };
                    if let Some(first) = list.iter().find(|x| x.name == jname) {
                        let first = first.span;
                        let what = if is_switch { "switch" } else { "jump" };
                        self.err(
                            Diagnostic::error(
                                codes::DUPLICATE_NAME,
                                format!("two {what}es of mode `{name}` are named `{jname}`"),
                                item.span,
                            )
                            .with_secondary(first, "the first one")
                            .with_help(format!("name them: `{what} NAME when ...`")),
                        );
                        continue;
                    }
                    if let (Some(target), Some(guard), Some(cost), Some(resets)) =
                        (target, lift(guard), lift(cost), resets)
                    {
                        let jump = Jump {
                            name: jname,
                            guard,
                            target,
                            resets,
                            cost,
                            span: item.span,
                        };
                        if is_switch {
                            mode.switches.push(jump);
                        } else {
                            mode.jumps.push(jump);
                        }
                    }
                }
            }
        }
        mode
    }

    fn resets(
        &mut self,
        branches: &[ast::Branch],
        span: Span,
        allow_sets: bool,
    ) -> Option<Vec<(usize, Update)>> {
        if branches.len() > 1 || branches.iter().any(|b| b.probability.is_some()) {
            let at = branches.first().map_or(span, |b| b.span);
            self.err(
                Diagnostic::error(
                    codes::BAD_RESET,
                    "resets of a jump or switch cannot have probabilities",
                    at,
                )
                .with_label("probabilistic branch")
                .with_help("jumps are deterministic: write `{ x := E; y := F }`"),
            );
            return None;
        }
        let mut b = self.branches(branches, span, allow_sets)?;
        Some(b.pop().map(|b| b.updates).unwrap_or_default())
    }

    fn branches(
        &mut self,
        branches: &[ast::Branch],
        span: Span,
        allow_sets: bool,
    ) -> Option<Vec<Branch>> {
        let mut out = Vec::new();
        let mut ok = true;
        let many = branches.len() > 1;
        let mut constant_sum = Some(0.0);
        for b in branches {
            let probability = match &b.probability {
                Some(p) => {
                    let t = self.typed(p, GUARD, Type::Real, "a probability");
                    if let Some(t) = &t {
                        match t.constant() {
                            Some(v) => {
                                let v = v.as_f64();
                                if !(0.0..=1.0).contains(&v) {
                                    self.err(
                                        Diagnostic::error(
                                            codes::PROBABILITY_RANGE,
                                            format!("the probability {v} is outside [0, 1]"),
                                            p.span,
                                        )
                                        .with_label("not a probability"),
                                    );
                                    ok = false;
                                }
                                constant_sum = constant_sum.map(|s| s + v);
                            }
                            None => {
                                constant_sum = None;
                            }
                        }
                    }
                    t
                }
                None if many => {
                    self.err(
                        Diagnostic::error(codes::PROBABILITY_SUM, "this branch has no probability", b.span)
                            .with_label("write `P: ` before its updates")
                            .with_help("every branch of a probabilistic move says its probability: `{ 0.8: x := x + 1 | 0.2: y := y + 1 }`"),
                    );
                    ok = false;
                    None
                }
                None => Some(lit(Value::Real(1.0), b.span)),
            };
            let mut updates: Vec<(usize, Update)> = Vec::new();
            for u in &b.updates {
                let Some(var) = self.state_var(&u.target, "it cannot be assigned") else {
                    ok = false;
                    continue;
                };
                if updates.iter().any(|(v, _)| *v == var) {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_UPDATE,
                            format!("`{}` is assigned twice in one branch", u.target.name),
                            u.span,
                        )
                        .with_help(
                            "updates happen at once from the old state; assign each variable once",
                        ),
                    );
                    ok = false;
                    continue;
                }
                let ty = self.state_types[var];
                let value = match &u.value {
                    ast::UpdateValue::Expr(e) => {
                        self.update_expr(e, ty, &u.target).map(Update::Expr)
                    }
                    ast::UpdateValue::Any(..) | ast::UpdateValue::OneOf(_) if !allow_sets => None,
                    ast::UpdateValue::Any(a, c) => {
                        let x = self.update_expr(a, ty, &u.target);
                        let y = self.update_expr(c, ty, &u.target);
                        match (x, y) {
                            (Some(x), Some(y)) => Some(Update::Any(x, y)),
                            _ => None,
                        }
                    }
                    ast::UpdateValue::OneOf(vs) => {
                        let vs: Vec<Option<TExpr>> = vs
                            .iter()
                            .map(|v| self.update_expr(v, ty, &u.target))
                            .collect();
                        vs.into_iter()
                            .collect::<Option<Vec<_>>>()
                            .map(Update::OneOf)
                    }
                };
                if !allow_sets
                    && matches!(
                        u.value,
                        ast::UpdateValue::Any(..) | ast::UpdateValue::OneOf(_)
                    )
                {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_RESET,
                            "a destination set is only allowed in a `switch` reset",
                            u.span,
                        )
                        .with_label("the controller picks from a set only when it switches")
                        .with_help("write a single value: `x := EXPR`"),
                    );
                }
                match value {
                    Some(v) => updates.push((var, v)),
                    None => ok = false,
                }
            }
            if let Some(probability) = probability {
                out.push(Branch {
                    probability,
                    updates,
                    span: b.span,
                });
            }
        }
        if let Some(sum) = constant_sum
            && many
            && ok
            && (sum - 1.0).abs() > 1e-9
        {
            let all = branches
                .first()
                .map_or(span, |b| b.span)
                .to(branches.last().map_or(span, |b| b.span));
            self.err(
                Diagnostic::error(
                    codes::PROBABILITY_SUM,
                    format!("the probabilities sum to {sum}, not 1"),
                    all,
                )
                .with_label("these branches")
                .with_help("make the branch probabilities add up to 1"),
            );
            ok = false;
        }
        // `{ }` is a move that changes nothing: one branch that stays put.
        if ok && out.is_empty() {
            out.push(Branch {
                probability: lit(Value::Real(1.0), span),
                updates: Vec::new(),
                span,
            });
        }
        ok.then_some(out)
    }

    fn update_expr(&mut self, e: &ast::Expr, ty: Type, target: &Ident) -> Option<TExpr> {
        let t = self.expr(e, GUARD)?;
        match (ty, t.ty) {
            (Type::Int, Type::Int) | (Type::Real, Type::Real) => Some(t),
            (Type::Real, Type::Int) => Some(to_real(t)),
            (Type::Int, Type::Real) => {
                self.err(
                    Diagnostic::error(
                        codes::INT_UPDATE,
                        format!("`{}` is an int, but this value is real", target.name),
                        t.span,
                    )
                    .with_label("real-valued")
                    .with_help("round it: `floor(...)`, `round(...)` or `ceil(...)` give an int"),
                );
                None
            }
            _ => self.mismatch(
                t.span,
                &format!("a value for `{}`", target.name),
                &t,
                "assign a number",
            ),
        }
    }

    fn behavior(&mut self, b: &ast::Behavior, span: Span, modes: &[Mode]) -> Option<Behavior> {
        let guard = b
            .guard
            .as_ref()
            .map(|g| self.typed(g, GUARD, Type::Bool, "an initiation condition"));
        let body = match &b.body {
            ast::BehaviorBody::Repeat { action, until } => {
                let until = self.typed(until, CONDITION, Type::Bool, "a termination condition");
                if !modes
                    .iter()
                    .any(|m| m.actions.iter().any(|a| a.name == action.name))
                {
                    let all: Vec<&str> = modes
                        .iter()
                        .flat_map(|m| m.actions.iter().map(|a| a.name.as_str()))
                        .collect();
                    let mut d = Diagnostic::error(
                        codes::BAD_BEHAVIOR,
                        format!(
                            "behavior `{}` repeats `{}`, which is not an action",
                            b.name.name, action.name
                        ),
                        action.span,
                    )
                    .with_label("no action has this name");
                    d = match closest(&action.name, all.iter().copied()) {
                        Some(s) => d.with_help(format!("did you mean `{s}`?")),
                        None if all.is_empty() => d.with_note("the model declares no `action`"),
                        None => d.with_note(format!("the actions are: {}", all.join(", "))),
                    };
                    self.err(d);
                    return None;
                }
                BehaviorBody::Repeat {
                    action: action.name.clone(),
                    until: until?,
                }
            }
            ast::BehaviorBody::Hold {
                control,
                law,
                mode,
                until,
            } => {
                let c = match self.names.get(&control.name) {
                    Some((Name::Control(i), _)) => Some(*i),
                    _ => {
                        self.err(
                            Diagnostic::error(
                                codes::BAD_BEHAVIOR,
                                format!(
                                    "behavior `{}` holds `{}`, which is not a control",
                                    b.name.name, control.name
                                ),
                                control.span,
                            )
                            .with_label("not a control")
                            .with_help("declare it with `control NAME: real in [LO, HI]`"),
                        );
                        None
                    }
                };
                let law = self.typed(law, GUARD, Type::Real, "a feedback law");
                let m = match mode {
                    Some(m) => self.mode_ref(m).map(Some),
                    None => Some(None),
                };
                let until = self.typed(until, CONDITION, Type::Bool, "a termination condition");
                BehaviorBody::Hold {
                    control: c?,
                    law: law?,
                    mode: m?,
                    until: until?,
                }
            }
        };
        Some(Behavior {
            name: b.name.name.clone(),
            guard: lift(guard)?,
            body,
            span,
        })
    }
}

const SOLVE_SETTINGS: [&str; 9] = [
    "grid",
    "control",
    "dt",
    "scheme",
    "method",
    "tolerance",
    "max_iterations",
    "use",
    "max_steps",
];
const LEARN_SETTINGS: [&str; 6] = [
    "algorithm",
    "episodes",
    "alpha",
    "epsilon",
    "seed",
    "max_steps",
];

impl Checker<'_> {
    fn settings(&mut self, file: &ast::File) -> Settings {
        let mut s = Settings {
            grid: HashMap::new(),
            levels: HashMap::new(),
            solve: SolveSettings {
                dt: None,
                scheme: Scheme::Rk2,
                method: Method::ValueIteration,
                tolerance: 1e-6,
                max_iterations: 100_000,
                use_: Use::All,
                max_steps: 10_000,
            },
            learn: LearnSettings {
                algorithm: Algorithm::QLearning,
                episodes: 500,
                alpha: 0.1,
                epsilon: 0.1,
                seed: 1,
                max_steps: 1000,
            },
        };
        // Axis names, in declaration order, for `grid x:` and `control u:`.
        let mut state_axes: Vec<(&str, bool)> = Vec::new();
        let mut control_axes: Vec<(&str, bool)> = Vec::new();
        for item in &file.items {
            match &item.kind {
                ItemKind::State(n, d) if !state_axes.iter().any(|(x, _)| *x == n.name) => {
                    state_axes.push((&n.name, matches!(d, ast::StateDomain::Real(..))));
                }
                ItemKind::Control(n, d) if !control_axes.iter().any(|(x, _)| *x == n.name) => {
                    control_axes.push((&n.name, matches!(d, ast::ControlDomain::Real(..))));
                }
                _ => {}
            }
        }
        let mut block_seen: HashMap<&str, Span> = HashMap::new();
        for item in &file.items {
            let (settings, block, allowed): (&Vec<ast::Setting>, &str, &[&str]) = match &item.kind {
                ItemKind::Solve(v) => (v, "solve", &SOLVE_SETTINGS),
                ItemKind::Learn(v) => (v, "learn", &LEARN_SETTINGS),
                _ => continue,
            };
            if let Some(first) = block_seen.get(block) {
                self.err(
                    Diagnostic::error(
                        codes::DUPLICATE_DECL,
                        format!("a second `{block}` block"),
                        item.span,
                    )
                    .with_secondary(*first, "the first one")
                    .with_help("put all settings into one block"),
                );
                continue;
            }
            block_seen.insert(block, item.span);
            let mut seen: Vec<(String, Span)> = Vec::new();
            for st in settings {
                let name = st.name.name.as_str();
                if !allowed.contains(&name) {
                    let mut d = Diagnostic::error(
                        codes::BAD_SETTING,
                        format!("unknown `{block}` setting `{name}`"),
                        st.name.span,
                    )
                    .with_label("not a setting");
                    d = match closest(name, allowed.iter().copied()) {
                        Some(c) => d.with_help(format!("did you mean `{c}`?")),
                        None => d.with_note(format!(
                            "the `{block}` settings are: {}",
                            allowed.join(", ")
                        )),
                    };
                    self.err(d);
                    continue;
                }
                let key = match &st.value {
                    ast::SettingValue::Axis(a, _) => format!("{name} {}", a.name),
                    _ => name.to_string(),
                };
                if let Some((_, first)) = seen.iter().find(|(k, _)| *k == key) {
                    let first = *first;
                    self.err(
                        Diagnostic::error(
                            codes::DUPLICATE_DECL,
                            format!("`{key}` is set twice"),
                            st.span,
                        )
                        .with_secondary(first, "first set here"),
                    );
                    continue;
                }
                seen.push((key, st.span));
                self.setting(st, block, &mut s, &state_axes, &control_axes);
            }
        }
        s
    }

    fn setting_word(&mut self, st: &ast::Setting, choices: &[&str]) -> Option<usize> {
        let (word, span) = match &st.value {
            ast::SettingValue::Word(w) => (w.name.as_str(), w.span),
            ast::SettingValue::Expr(e) => ("", e.span),
            ast::SettingValue::Axis(a, _) => ("", a.span),
        };
        if let Some(i) = choices.iter().position(|c| *c == word) {
            return Some(i);
        }
        let mut d = Diagnostic::error(
            codes::BAD_SETTING,
            if word.is_empty() {
                format!("`{}` takes one of: {}", st.name.name, choices.join(", "))
            } else {
                format!("unknown {} `{word}`", st.name.name)
            },
            span,
        )
        .with_label(format!("expected one of: {}", choices.join(", ")));
        if let Some(c) = closest(word, choices.iter().copied()).filter(|_| !word.is_empty()) {
            d = d.with_help(format!("did you mean `{c}`?"));
        }
        self.err(d);
        None
    }

    fn setting_number(&mut self, st: &ast::Setting) -> Option<(Value, Span)> {
        let expr = match &st.value {
            ast::SettingValue::Expr(e) => e.clone(),
            ast::SettingValue::Word(w) => ast::Expr {
                kind: ExprKind::Name(w.name.clone()),
                span: w.span,
            },
            ast::SettingValue::Axis(a, _) => {
                self.err(
                    Diagnostic::error(
                        codes::BAD_SETTING,
                        format!("`{}` takes a number, not `{}: ...`", st.name.name, a.name),
                        st.span,
                    )
                    .with_help(format!("write `{} VALUE`", st.name.name)),
                );
                return None;
            }
        };
        let v = self.constant(&expr)?;
        Some((v, expr.span))
    }

    fn positive_int(&mut self, st: &ast::Setting, min: i64) -> Option<u64> {
        let (v, span) = self.setting_number(st)?;
        match v {
            Value::Int(i) if i >= min => Some(i as u64),
            Value::Int(i) => {
                self.err(
                    Diagnostic::error(
                        codes::SETTING_RANGE,
                        format!("`{}` must be at least {min}, not {i}", st.name.name),
                        span,
                    )
                    .with_label("too small"),
                );
                None
            }
            other => {
                self.err(
                    Diagnostic::error(
                        codes::TYPE_MISMATCH,
                        format!(
                            "`{}` takes an int, found {}",
                            st.name.name,
                            other.ty().name()
                        ),
                        span,
                    )
                    .with_label("not a whole number"),
                );
                None
            }
        }
    }

    fn real_in(
        &mut self,
        st: &ast::Setting,
        lo: f64,
        hi: f64,
        lo_open: bool,
        what: &str,
    ) -> Option<f64> {
        let (v, span) = self.setting_number(st)?;
        if v.ty() == Type::Bool {
            self.err(Diagnostic::error(
                codes::TYPE_MISMATCH,
                format!("`{}` takes a number, found bool", st.name.name),
                span,
            ));
            return None;
        }
        let x = v.as_f64();
        let ok = (if lo_open { x > lo } else { x >= lo }) && x <= hi;
        if !ok {
            self.err(
                Diagnostic::error(
                    codes::SETTING_RANGE,
                    format!("`{}` must be {what}, not {x}", st.name.name),
                    span,
                )
                .with_label("out of range"),
            );
            return None;
        }
        Some(x)
    }

    fn setting(
        &mut self,
        st: &ast::Setting,
        block: &str,
        s: &mut Settings,
        states: &[(&str, bool)],
        controls: &[(&str, bool)],
    ) {
        let name = st.name.name.as_str();
        match (block, name) {
            ("solve", "grid") | ("solve", "control") => {
                let ast::SettingValue::Axis(axis, count) = &st.value else {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_SETTING,
                            format!("`{name}` names an axis: `{name} NAME: COUNT`"),
                            st.span,
                        )
                        .with_label("axis missing"),
                    );
                    return;
                };
                let (list, kind) = if name == "grid" {
                    (states, "real state variable")
                } else {
                    (controls, "real control")
                };
                let Some(index) = list.iter().position(|(n, _)| *n == axis.name) else {
                    let mut d = Diagnostic::error(
                        codes::BAD_SETTING,
                        format!("`{name} {}`: there is no {kind} `{}`", axis.name, axis.name),
                        axis.span,
                    )
                    .with_label("unknown axis");
                    if let Some(c) = closest(&axis.name, list.iter().map(|(n, _)| *n)) {
                        d = d.with_help(format!("did you mean `{c}`?"));
                    }
                    self.err(d);
                    return;
                };
                if !list[index].1 {
                    let what = if name == "grid" {
                        "an int state variable: its values are its grid"
                    } else {
                        "a finite control set: its values are its levels"
                    };
                    self.err(
                        Diagnostic::error(
                            codes::BAD_SETTING,
                            format!("`{}` is {what}", axis.name),
                            axis.span,
                        )
                        .with_label(format!("`{name}` applies to `real` axes only")),
                    );
                    return;
                }
                match self.const_int(count, "a grid count") {
                    Some(n) if n >= 2 => {
                        let map = if name == "grid" {
                            &mut s.grid
                        } else {
                            &mut s.levels
                        };
                        map.insert(index, n as u64);
                    }
                    Some(n) => {
                        self.err(
                            Diagnostic::error(
                                codes::GRID_COUNT,
                                format!(
                                    "`{name} {}: {n}`: at least 2 points are needed",
                                    axis.name
                                ),
                                count.span,
                            )
                            .with_label("too few")
                            .with_help(
                                "the grid includes both endpoints, so it needs 2 or more points",
                            ),
                        );
                    }
                    None => {}
                }
            }
            ("solve", "dt") => {
                s.solve.dt = self
                    .real_in(st, 0.0, f64::MAX, true, "positive")
                    .or(s.solve.dt)
            }
            ("solve", "scheme") => {
                if let Some(i) = self.setting_word(st, &["euler", "rk2", "rk4"]) {
                    s.solve.scheme = [Scheme::Euler, Scheme::Rk2, Scheme::Rk4][i];
                }
            }
            ("solve", "method") => {
                let names = [
                    "value_iteration",
                    "policy_iteration",
                    "linear_program",
                    "interval_iteration",
                    "fast_marching",
                ];
                if let Some(i) = self.setting_word(st, &names) {
                    s.solve.method = [
                        Method::ValueIteration,
                        Method::PolicyIteration,
                        Method::LinearProgram,
                        Method::IntervalIteration,
                        Method::FastMarching,
                    ][i];
                }
            }
            ("solve", "tolerance") => {
                if let Some(t) = self.real_in(st, 0.0, 1.0, true, "in (0, 1]") {
                    s.solve.tolerance = t;
                }
            }
            ("solve", "max_iterations") => {
                if let Some(n) = self.positive_int(st, 1) {
                    s.solve.max_iterations = n;
                }
            }
            ("solve", "use") => {
                if let Some(i) = self.setting_word(st, &["actions", "behaviors", "all"]) {
                    s.solve.use_ = [Use::Actions, Use::Behaviors, Use::All][i];
                }
            }
            ("solve", "max_steps") => {
                if let Some(n) = self.positive_int(st, 1) {
                    s.solve.max_steps = n;
                }
            }
            ("learn", "algorithm") => {
                let names = ["td0", "q_learning", "sarsa", "smdp_q", "intra_option"];
                if let Some(i) = self.setting_word(st, &names) {
                    s.learn.algorithm = [
                        Algorithm::Td0,
                        Algorithm::QLearning,
                        Algorithm::Sarsa,
                        Algorithm::SmdpQ,
                        Algorithm::IntraOption,
                    ][i];
                }
            }
            ("learn", "episodes") => {
                if let Some(n) = self.positive_int(st, 1) {
                    s.learn.episodes = n;
                }
            }
            ("learn", "alpha") => {
                if let Some(a) = self.real_in(st, 0.0, 1.0, true, "in (0, 1]") {
                    s.learn.alpha = a;
                }
            }
            ("learn", "epsilon") => {
                if let Some(a) = self.real_in(st, 0.0, 1.0, false, "in [0, 1]") {
                    s.learn.epsilon = a;
                }
            }
            ("learn", "seed") => {
                if let Some(n) = self.positive_int(st, 0) {
                    s.learn.seed = n;
                }
            }
            ("learn", "max_steps") => {
                if let Some(n) = self.positive_int(st, 1) {
                    s.learn.max_steps = n;
                }
            }
            _ => {}
        }
    }
}
