//! Conditions as signed distances, so that an optimizer can ask for a guard, a target or an
//! invariant to hold.
//!
//! Input: a checked model's boolean expression (`TExpr`) and a point. Output: a real number
//! `phi` that is `<= 0` where the condition holds and `> 0` where it does not, measured in the
//! units of the compared quantities: `a <= b` is `a - b`, `a >= b` is `b - a`, `&&` the
//! largest of its sides, `||` the smallest, `!` the negation, `a == b` is `|a - b|` and
//! `a != b` is `-|a - b|`. Any other boolean term (a constant, `if`, a function) is `-1` where
//! it holds and `1` where it does not.
//! Invariants: `phi <= 0` agrees with the condition's truth except on its boundary, where a
//! strict comparison (`<`, `>`) holds only off it; the value is a continuous function of the
//! point wherever the compared quantities are; evaluation errors are `Err` with the
//! evaluator's message, never a panic.

use crate::dynamics::{num, truth};
use crate::model::{Model, TExpr, TExprKind};
use hybridc_ir::expr::{Memo, Sub, ValueSpace};
use hybridc_ir::ops::{BinOp, UnOp};

/// The signed distance of condition `e` at `(x, u)` (see the module docs).
pub fn distance(model: &Model, e: &TExpr, x: &[f64], u: &[f64]) -> Result<f64, String> {
    distance_in(model, e, x, u, &mut Memo::new())
}

/// [`distance`], each shared node of the condition's DAG measured once.
fn distance_in(
    model: &Model,
    e: &TExpr,
    x: &[f64],
    u: &[f64],
    memo: &mut Memo<Result<f64, String>>,
) -> Result<f64, String> {
    let mut rec = |a: &Sub<ValueSpace>| memo.get(a, |m, a| distance_in(model, a, x, u, m));
    Ok(match &e.kind {
        TExprKind::Binary(BinOp::And, a, b) => rec(a)?.max(rec(b)?),
        TExprKind::Binary(BinOp::Or, a, b) => rec(a)?.min(rec(b)?),
        TExprKind::Unary(UnOp::Not, a) => -rec(a)?,
        TExprKind::Binary(op, a, b) if op.is_comparison() => {
            let (a, b) = (num(model, a, x, u)?, num(model, b, x, u)?);
            match op {
                BinOp::Lt | BinOp::Le => a - b,
                BinOp::Gt | BinOp::Ge => b - a,
                BinOp::Eq => (a - b).abs(),
                _ => -(a - b).abs(),
            }
        }
        _ => {
            if truth(model, e, x, u)? {
                -1.0
            } else {
                1.0
            }
        }
    })
}

/// The top-level conjuncts of a condition: `a && (b && c)` is `[a, b, c]`; any other
/// condition is itself, and a conjunct shared by several `&&`s is listed once. Asking each
/// conjunct to hold apart keeps the constraints smooth where several are active at once (a
/// corner of a box).
pub fn conjuncts(e: &TExpr) -> Vec<&TExpr> {
    let mut out = Vec::new();
    conjuncts_into(e, &mut out, &mut Memo::new());
    out
}

fn conjuncts_into<'a>(e: &'a TExpr, out: &mut Vec<&'a TExpr>, seen: &mut Memo<()>) {
    match &e.kind {
        TExprKind::Binary(BinOp::And, a, b) => {
            for side in [a, b] {
                if seen.lookup(side).is_none() {
                    seen.store(side, &());
                    conjuncts_into(side, out, seen);
                }
            }
        }
        _ => out.push(e),
    }
}
