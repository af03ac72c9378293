//! Expressions: typing, int-to-real promotion, constant folding and calls of the built-in
//! functions, plus the constant, typed and cost/reward-term forms the declarations use.
//!
//! Input: an AST expression and the [`Scope`] it is written in. Output: a typed
//! [`TExpr`] (or a constant [`Value`]) or `None` with the diagnostics said. Invariants: a node
//! whose operands are all constants is folded with checked arithmetic (an overflow or a
//! division by zero is an error, never a wrapped value); ints are promoted to reals only where
//! an operator or a context needs a real; `None` means an error was reported (here or at a
//! poisoned name), so callers never report a second one for the same expression.

use super::Checker;
use super::names::{CONST, Scope, closest};
use crate::ast::{self, BinOp, ExprKind, Ident, Sense, TermWord, UnOp};
use crate::diagnostic::{Diagnostic, codes};
use crate::eval::{self, Arith};
use crate::model::*;
use crate::span::Span;

/// The name of the remainder, `mod(a, b)`; `a % b` parses to it.
pub(crate) const MOD: &str = "mod";

/// A literal of the value's type.
pub(super) fn lit(v: Value, span: Span) -> TExpr {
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

/// The expression as a real: an int literal is converted, another int expression wrapped.
pub(super) fn to_real(e: TExpr) -> TExpr {
    match e.ty {
        Type::Int => {
            let span = e.span;
            if let TExprKind::Int(v) = e.kind {
                return lit(Value::Real(v as f64), span);
            }
            TExpr {
                kind: TExprKind::to_real(e),
                ty: Type::Real,
                span,
            }
        }
        _ => e,
    }
}

/// `None` (not written) is fine, `Some(None)` (written, with an error) is not.
pub(super) fn lift<T>(o: Option<Option<T>>) -> Option<Option<T>> {
    o.map_or(Some(None), |x| x.map(Some))
}

/// True when the expression reads neither the state, the controls nor a behavior's run.
pub(super) fn is_constant_free(e: &TExpr) -> bool {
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
    /// Types an expression written in `scope`, folding what is constant.
    pub(super) fn expr(&mut self, e: &ast::Expr, scope: Scope) -> Option<TExpr> {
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
                    kind: TExprKind::unary(*op, a),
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
            ExprKind::If(c, a, b) => return self.if_expr(c, a, b, span, scope),
            ExprKind::Call(f, args) => self.call(f, args, span, scope)?,
            ExprKind::Blocked
            | ExprKind::Jumped
            | ExprKind::Steps
            | ExprKind::Time
            | ExprKind::InMode(_) => return self.condition_word(e, scope),
        };
        Some(t)
    }

    /// `if C then A else B`: a bool condition, branches of one type (ints promoted to real
    /// beside a real); a constant condition picks its branch.
    fn if_expr(
        &mut self,
        c: &ast::Expr,
        a: &ast::Expr,
        b: &ast::Expr,
        span: Span,
        scope: Scope,
    ) -> Option<TExpr> {
        let c = self.expr(c, scope);
        let a = self.expr(a, scope);
        let b = self.expr(b, scope);
        let (c, a, b) = (c?, a?, b?);
        if c.ty != Type::Bool {
            return self.mismatch(c.span, "a bool condition", &c, "compare it, e.g. `x > 0`");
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
        Some(TExpr {
            kind: TExprKind::if_(c, a, b),
            ty,
            span,
        })
    }

    /// `blocked`, `jumped`, `steps`, `time` and `in MODE`: only in a behavior's condition.
    fn condition_word(&mut self, e: &ast::Expr, scope: Scope) -> Option<TExpr> {
        let span = e.span;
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
                    format!("`{word}` is only meaningful in a behavior's `until` condition"),
                    span,
                )
                .with_label(format!("not allowed in {}", scope.what)),
            );
            return None;
        }
        let t = match &e.kind {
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
        };
        Some(t)
    }

    /// Reports an operand or value of the wrong type.
    pub(super) fn mismatch(
        &mut self,
        span: Span,
        expected: &str,
        found: &TExpr,
        help: &str,
    ) -> Option<TExpr> {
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
            kind: TExprKind::binary(op, a, b),
            ty,
            span,
        })
    }

    fn call(&mut self, f: &Ident, args: &[ast::Expr], span: Span, scope: Scope) -> Option<TExpr> {
        if f.name == MOD {
            let [a, b] = args else {
                let d = Diagnostic::error(
                    codes::BAD_CALL,
                    format!("`mod` takes 2 arguments, but {} given", args.len()),
                    span,
                );
                self.err(d.with_label("wrong number of arguments"));
                return None;
            };
            let (a, b) = (self.expr(a, scope), self.expr(b, scope));
            return self.modulo(a?, b?, span);
        }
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
                None => d.with_note("the functions are abs min max sqrt exp ln sin cos tan atan2 tanh floor ceil round clamp sign mod"),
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
            kind: TExprKind::call(func, args),
            ty,
            span,
        })
    }

    /// `mod(a, b)` (also written `a % b`): `a - b * floor(a / b)`, the remainder with the
    /// sign of `b` (`mod(-1, 3) = 2`), an int when both are ints. Built from those operators,
    /// so every later stage (the kernel IR, the JIT, interval bounds, the PRISM export) reads
    /// it as they are; a constant 0 divisor is an error here.
    fn modulo(&mut self, a: TExpr, b: TExpr, span: Span) -> Option<TExpr> {
        for x in [&a, &b] {
            if x.ty == Type::Bool {
                return self.mismatch(
                    x.span,
                    "a number operand of `mod`",
                    x,
                    "`mod` takes numbers",
                );
            }
        }
        if matches!(b.constant(), Some(Value::Int(0))) || b.constant() == Some(Value::Real(0.0)) {
            self.err(
                Diagnostic::error(codes::CONST_EVAL, "the divisor of `mod` is 0", b.span)
                    .with_label("this is 0"),
            );
            return None;
        }
        let quotient = self.binary(BinOp::Div, a.clone(), b.clone(), span)?;
        let floor = self.fold(TExpr {
            kind: TExprKind::call(Func::Floor, vec![quotient]),
            ty: Type::Int,
            span,
        })?;
        let whole = self.binary(BinOp::Mul, b, floor, span)?;
        self.binary(BinOp::Sub, a, whole, span)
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
                let vals: Option<Vec<Value>> = args.iter().map(|a| a.constant()).collect();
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

    pub(super) fn constant(&mut self, e: &ast::Expr) -> Option<Value> {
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

    pub(super) fn const_real(&mut self, e: &ast::Expr) -> Option<f64> {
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

    pub(super) fn const_int(&mut self, e: &ast::Expr, what: &str) -> Option<i64> {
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

    pub(super) fn typed(
        &mut self,
        e: &ast::Expr,
        scope: Scope,
        want: Type,
        what: &str,
    ) -> Option<TExpr> {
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

    pub(super) fn term(&mut self, t: &ast::Term, scope: Scope) -> Option<TExpr> {
        self.word(t.word, t.word_span);
        self.typed(&t.value, scope, Type::Real, "a cost")
    }

    pub(super) fn word(&mut self, word: TermWord, span: Span) {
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
}
