//! Constructors of typed expressions in either space, simplifying where the result is exact
//! (`true && a` is `a`, `0.0 + a` is `a`), for the code that builds expressions: lowering and
//! its flow steps.
//!
//! Input: operands already of the right types. Output: a well-typed [`Expr`] (no source span).
//! Invariant: a simplification never changes the value an expression evaluates to.

use crate::expr::{Expr, ExprKind, Space, Type};
use crate::ops::{BinOp, UnOp};

/// A bool constant.
pub fn boolean<S: Space>(v: bool) -> Expr<S> {
    Expr::new(ExprKind::Bool(v), Type::Bool)
}

/// A real constant.
pub fn real<S: Space>(v: f64) -> Expr<S> {
    Expr::new(ExprKind::Real(v), Type::Real)
}

/// An int constant.
pub fn int<S: Space>(v: i64) -> Expr<S> {
    Expr::new(ExprKind::Int(v), Type::Int)
}

/// `a op b` of type `ty`.
pub fn binary<S: Space>(op: BinOp, a: Expr<S>, b: Expr<S>, ty: Type) -> Expr<S> {
    let span = a.span;
    Expr {
        kind: ExprKind::binary(op, a, b),
        ty,
        span,
    }
}

/// `a && b`.
pub fn and<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    match (&a.kind, &b.kind) {
        (ExprKind::Bool(true), _) => b,
        (_, ExprKind::Bool(true)) => a,
        _ => binary(BinOp::And, a, b, Type::Bool),
    }
}

/// `a || b`.
pub fn or<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    match (&a.kind, &b.kind) {
        (ExprKind::Bool(false), _) => b,
        (_, ExprKind::Bool(false)) => a,
        _ => binary(BinOp::Or, a, b, Type::Bool),
    }
}

/// `!a`.
pub fn not<S: Space>(a: Expr<S>) -> Expr<S> {
    match a.kind {
        ExprKind::Bool(v) => boolean(!v),
        _ => {
            let span = a.span;
            Expr {
                kind: ExprKind::unary(UnOp::Not, a),
                ty: Type::Bool,
                span,
            }
        }
    }
}

/// `a + b` (reals).
pub fn add<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    match (&a.kind, &b.kind) {
        (ExprKind::Real(x), _) if *x == 0.0 => b,
        (_, ExprKind::Real(y)) if *y == 0.0 => a,
        _ => binary(BinOp::Add, a, b, Type::Real),
    }
}

/// `a - b` (reals).
pub fn sub<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    binary(BinOp::Sub, a, b, Type::Real)
}

/// `a * b` (reals).
pub fn mul<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    binary(BinOp::Mul, a, b, Type::Real)
}

/// `a cmp b` (a comparison: bool).
pub fn compare<S: Space>(op: BinOp, a: Expr<S>, b: Expr<S>) -> Expr<S> {
    binary(op, a, b, Type::Bool)
}

/// `real(e)` for an int `e`; `e` itself otherwise.
pub fn to_real<S: Space>(e: Expr<S>) -> Expr<S> {
    match e.ty {
        Type::Int => {
            let span = e.span;
            Expr {
                kind: ExprKind::to_real(e),
                ty: Type::Real,
                span,
            }
        }
        _ => e,
    }
}

/// `a / b` (reals).
pub fn div<S: Space>(a: Expr<S>, b: Expr<S>) -> Expr<S> {
    binary(BinOp::Div, a, b, Type::Real)
}

/// `-a` (of `a`'s type).
pub fn neg<S: Space>(a: Expr<S>) -> Expr<S> {
    let (span, ty) = (a.span, a.ty);
    Expr {
        kind: ExprKind::unary(UnOp::Neg, a),
        ty,
        span,
    }
}

/// `f(args)` of type `ty`.
pub fn call<S: Space>(f: crate::expr::Func, args: Vec<Expr<S>>, ty: Type) -> Expr<S> {
    let span = args.first().map(|a| a.span).unwrap_or_default();
    Expr {
        kind: ExprKind::call(f, args),
        ty,
        span,
    }
}

/// `if c then a else b` (`a` and `b` of one type).
pub fn if_then_else<S: Space>(c: Expr<S>, a: Expr<S>, b: Expr<S>) -> Expr<S> {
    let (span, ty) = (c.span, a.ty);
    Expr {
        kind: ExprKind::if_(c, a, b),
        ty,
        span,
    }
}
