//! Symbolic derivatives of the checked model's expressions, for the linearization of a flow at
//! an operating point (`lqr`).
//!
//! Input: a value-space [`TExpr`] and the variable to differentiate by (a state variable or a
//! control). Output: the derivative as a real [`TExpr`] over the same variables, built through
//! the constructors of `hybridc_ir::build` and simplified where a term is exactly zero or one.
//! Invariants: where the expression is differentiable and finite at a point, the derivative
//! evaluates there to its exact derivative (up to the rounding of evaluating it); expressions
//! that are piecewise (`if`, `min`, `max`, `abs`, `clamp`) get the derivative of the piece in
//! force at the point (at a kink, the piece the expression itself takes there); int-valued
//! expressions (`floor`, `round`, int variables, conditions) are locally constant and have
//! derivative 0.

use crate::model::{Func, TExpr, TExprKind, Type};
use hybridc_ir::build::{add, binary, call, compare, div, if_then_else, mul, neg, real, sub};
use hybridc_ir::expr::{Memo, Sub, ValueSpace};
use hybridc_ir::ops::{BinOp, UnOp};

/// What to differentiate by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrt {
    /// State variable `i`.
    State(usize),
    /// Control `j`.
    Control(usize),
}

/// `de / d wrt`.
pub fn derivative(e: &TExpr, wrt: Wrt) -> TExpr {
    Differentiate {
        wrt,
        memo: Memo::new(),
    }
    .of(e)
}

/// One differentiation: each shared node of the expression's DAG is differentiated once,
/// and its derivative is shared where the node was.
struct Differentiate {
    wrt: Wrt,
    memo: Memo<TExpr>,
}

impl Differentiate {
    /// The derivative of an operand.
    fn sub(&mut self, a: &Sub<ValueSpace>) -> TExpr {
        if let Some(d) = self.memo.lookup(a) {
            return d;
        }
        let d = self.of(a);
        self.memo.store(a, &d);
        d
    }

    fn of(&mut self, e: &TExpr) -> TExpr {
        if e.ty != Type::Real {
            return zero();
        }
        let wrt = self.wrt;
        match &e.kind {
            TExprKind::State(i) => one_if(wrt == Wrt::State(*i)),
            TExprKind::Control(j) => one_if(wrt == Wrt::Control(*j)),
            TExprKind::Unary(UnOp::Neg, a) => negate(self.sub(a)),
            TExprKind::Binary(op, a, b) => self.binary(*op, a, b),
            TExprKind::If(c, a, b) => {
                let (da, db) = (self.sub(a), self.sub(b));
                if is_zero(&da) && is_zero(&db) {
                    zero()
                } else {
                    if_then_else((**c).clone(), da, db)
                }
            }
            TExprKind::Call(f, args) => self.call(*f, args),
            // Constants, `real(int)`, `time` (fixed over a linearization) and condition terms.
            _ => zero(),
        }
    }

    /// The derivative of `a op b`.
    fn binary(&mut self, op: BinOp, a: &Sub<ValueSpace>, b: &Sub<ValueSpace>) -> TExpr {
        let (da, db) = (self.sub(a), self.sub(b));
        let (a, b) = ((**a).clone(), (**b).clone());
        match op {
            BinOp::Add => plus(da, db),
            BinOp::Sub => minus(da, db),
            BinOp::Mul => plus(times(da, b), times(a, db)),
            // (a / b)' = a' / b - a b' / b^2.
            BinOp::Div => {
                let first = if is_zero(&da) {
                    zero()
                } else {
                    div(da, b.clone())
                };
                let second = if is_zero(&db) {
                    zero()
                } else {
                    div(times(a, db), mul(b.clone(), b))
                };
                minus(first, second)
            }
            // (a ^ b)' = b a^(b-1) a' where b is constant here, else a^b (b' ln a + b a' / a).
            BinOp::Pow if is_zero(&db) => {
                if is_zero(&da) {
                    return zero();
                }
                let lowered = binary(BinOp::Pow, a, sub(b.clone(), real(1.0)), Type::Real);
                times(times(b, lowered), da)
            }
            BinOp::Pow => {
                let power = binary(BinOp::Pow, a.clone(), b.clone(), Type::Real);
                let ln = call(Func::Ln, vec![a.clone()], Type::Real);
                let inner = plus(
                    times(db, ln),
                    times(b, if is_zero(&da) { zero() } else { div(da, a) }),
                );
                times(power, inner)
            }
            // Comparisons and logic are bool: not reached (their type is not real).
            _ => zero(),
        }
    }

    /// The derivative of a built-in function's call.
    fn call(&mut self, f: Func, args: &[Sub<ValueSpace>]) -> TExpr {
        let d: Vec<TExpr> = args.iter().map(|a| self.sub(a)).collect();
        if d.iter().all(is_zero) {
            return zero();
        }
        let a = (*args[0]).clone();
        let of = |g: Func, x: TExpr| call(g, vec![x], Type::Real);
        let da = d[0].clone();
        match f {
            Func::Abs => times(of(Func::Sign, a), da),
            Func::Min | Func::Max => {
                let op = if f == Func::Min { BinOp::Le } else { BinOp::Ge };
                if_then_else(compare(op, a, (*args[1]).clone()), da, d[1].clone())
            }
            Func::Sqrt => div(da, mul(real(2.0), of(Func::Sqrt, a))),
            Func::Exp => times(of(Func::Exp, a), da),
            Func::Ln => div(da, a),
            Func::Sin => times(of(Func::Cos, a), da),
            Func::Cos => negate(times(of(Func::Sin, a), da)),
            Func::Tan => {
                let t = of(Func::Tan, a);
                times(add(real(1.0), mul(t.clone(), t)), da)
            }
            Func::Tanh => {
                let t = of(Func::Tanh, a);
                times(sub(real(1.0), mul(t.clone(), t)), da)
            }
            // atan2(y, x)' = (x y' - y x') / (x^2 + y^2).
            Func::Atan2 => {
                let (y, x) = (a, (*args[1]).clone());
                let num = minus(times(x.clone(), da), times(y.clone(), d[1].clone()));
                div(num, add(mul(x.clone(), x), mul(y.clone(), y)))
            }
            // clamp(x, lo, hi)' = lo' below, hi' above, x' between.
            Func::Clamp => {
                let (x, lo, hi) = (a, (*args[1]).clone(), (*args[2]).clone());
                let below = compare(BinOp::Lt, x.clone(), lo);
                let above = compare(BinOp::Gt, x, hi);
                if_then_else(below, d[1].clone(), if_then_else(above, d[2].clone(), da))
            }
            // Integer-valued or locally constant.
            Func::Floor | Func::Ceil | Func::Round | Func::Sign => zero(),
        }
    }
}

fn zero() -> TExpr {
    real(0.0)
}

fn one_if(yes: bool) -> TExpr {
    real(if yes { 1.0 } else { 0.0 })
}

fn is_zero(e: &TExpr) -> bool {
    matches!(e.kind, TExprKind::Real(v) if v == 0.0)
}

fn is_one(e: &TExpr) -> bool {
    matches!(e.kind, TExprKind::Real(v) if v == 1.0)
}

/// `a + b`, a zero term left out.
fn plus(a: TExpr, b: TExpr) -> TExpr {
    add(a, b)
}

/// `a - b`, a zero term left out.
fn minus(a: TExpr, b: TExpr) -> TExpr {
    match (is_zero(&a), is_zero(&b)) {
        (_, true) => a,
        (true, false) => negate(b),
        _ => sub(a, b),
    }
}

/// `a * b`, zero where a factor is zero, the other factor where one is one.
fn times(a: TExpr, b: TExpr) -> TExpr {
    if is_zero(&a) || is_zero(&b) {
        zero()
    } else if is_one(&a) {
        b
    } else if is_one(&b) {
        a
    } else {
        mul(a, b)
    }
}

/// `-a`, zero for zero.
fn negate(a: TExpr) -> TExpr {
    if is_zero(&a) { zero() } else { neg(a) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;

    /// Checks `derivative` against a central difference at a few points, for expressions
    /// covering every rule.
    #[test]
    fn derivatives_agree_with_central_differences() {
        let src = "system s\nstate x: real in [-3, 3]\nstate y: real in [0.5, 3]\ncontrol u: real in [-1, 1]\ndiscount 0.9\nflow { x' = 0 }\ncost 0\n";
        let (m, _) = crate::check::check(&crate::parser::parse(src).0.expect("parses"), &[]);
        let model: Model = m.expect("checks");
        let x = || TExpr::new(TExprKind::State(0), Type::Real);
        let y = || TExpr::new(TExprKind::State(1), Type::Real);
        let u = || TExpr::new(TExprKind::Control(0), Type::Real);
        let f1 = |g: Func, a: TExpr| call(g, vec![a], Type::Real);
        let f2 = |g: Func, a: TExpr, b: TExpr| call(g, vec![a, b], Type::Real);
        let cases: Vec<TExpr> = vec![
            mul(f1(Func::Sin, x()), y()),
            div(f1(Func::Exp, mul(x(), u())), add(y(), real(1.0))),
            binary(BinOp::Pow, y(), real(3.0), Type::Real),
            binary(BinOp::Pow, y(), x(), Type::Real),
            f1(Func::Sqrt, mul(y(), y())),
            f1(Func::Ln, y()),
            neg(f1(Func::Cos, mul(x(), y()))),
            f1(Func::Tan, mul(real(0.3), x())),
            f1(Func::Tanh, sub(x(), u())),
            f2(Func::Atan2, y(), x()),
            f1(Func::Abs, sub(x(), real(0.2))),
            f2(Func::Min, x(), y()),
            f2(Func::Max, mul(x(), u()), y()),
            call(
                Func::Clamp,
                vec![mul(real(2.0), x()), real(-1.0), y()],
                Type::Real,
            ),
            if_then_else(compare(BinOp::Gt, x(), real(0.0)), mul(x(), x()), u()),
        ];
        let eval = |e: &TExpr, p: &[f64], c: &[f64]| {
            crate::dynamics::num(&model, e, p, c).expect("evaluates")
        };
        for e in &cases {
            for (p, c) in [
                ([0.7, 1.3], [0.4]),
                ([-1.1, 2.2], [-0.6]),
                ([2.0, 0.9], [0.9]),
            ] {
                for wrt in [Wrt::State(0), Wrt::State(1), Wrt::Control(0)] {
                    let got = eval(&derivative(e, wrt), &p, &c);
                    let h = 1e-6;
                    let (mut p1, mut p2, mut c1, mut c2) = (p, p, c, c);
                    match wrt {
                        Wrt::State(i) => {
                            p1[i] += h;
                            p2[i] -= h;
                        }
                        Wrt::Control(j) => {
                            c1[j] += h;
                            c2[j] -= h;
                        }
                    }
                    let want = (eval(e, &p1, &c1) - eval(e, &p2, &c2)) / (2.0 * h);
                    assert!(
                        (got - want).abs() <= 1e-6 * (1.0 + want.abs()),
                        "d/d{wrt:?} of {e:?} at {p:?}, {c:?}: {got} vs {want}"
                    );
                }
            }
        }
    }

    /// A value used twice at each of 60 levels (`e_{k+1} = e_k * e_k + e_k`, as 60 doubling
    /// `let`s make it) is differentiated once per level: the derivative's DAG grows linearly
    /// and evaluates to the chain rule's product. At x = 0.5 every level's value is
    /// `e_k (e_k + 1)` and its derivative `(2 e_k + 1) e_k'`, computed here in a plain loop.
    #[test]
    fn shared_values_are_differentiated_once() {
        let src = "system s\nstate x: real in [0, 1]\ndiscount 0.9\nflow { x' = 0 }\ncost 0\n";
        let (m, _) = crate::check::check(&crate::parser::parse(src).0.expect("parses"), &[]);
        let model: Model = m.expect("checks");
        let mut e = std::sync::Arc::new(TExpr::new(TExprKind::State(0), Type::Real));
        let (mut v, mut dv) = (0.5f64, 1.0f64);
        for _ in 0..60 {
            let square = TExpr::new(
                TExprKind::binary(BinOp::Mul, e.clone(), e.clone()),
                Type::Real,
            );
            e = std::sync::Arc::new(TExpr::new(
                TExprKind::binary(BinOp::Add, square, e.clone()),
                Type::Real,
            ));
            dv *= 2.0 * v + 1.0;
            v *= v + 1.0;
            if !v.is_finite() {
                break;
            }
        }
        let d = derivative(&e, Wrt::State(0));
        assert!(d.dag_size() < 20 * 60, "{} nodes", d.dag_size());
        let got = crate::dynamics::num(&model, &d, &[0.5], &[]).expect("evaluates");
        assert!(
            got == dv || (got - dv).abs() <= 1e-12 * dv.abs(),
            "{got} vs {dv}"
        );
    }
}
