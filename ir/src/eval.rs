//! The semantics of the language's operators and functions on values: one definition shared by
//! constant folding in the checker and by the reference interpreter.
//!
//! Input: operator or function and argument [`Value`]s of the types the checker guarantees.
//! Output: the result value, or an [`EvalError`] saying why there is none.
//! Invariants: under [`Arith::Checked`] (constant folding) integer overflow, division by zero and
//! non-finite reals are errors; under [`Arith::Wrapping`] (run time) integer arithmetic wraps,
//! exactly as the compiled kernels do, and reals follow IEEE 754.

use crate::expr::{Func, Value};
use crate::ops::{BinOp, UnOp};

/// How integer overflow and non-finite results are treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arith {
    /// Constant folding: overflow, division by zero and NaN/infinity are errors.
    Checked,
    /// Run time: integers wrap, reals are IEEE 754.
    Wrapping,
}

/// Why an operation has no value.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalError(pub String);

fn real(v: f64, mode: Arith, what: &str) -> Result<Value, EvalError> {
    if mode == Arith::Checked && !v.is_finite() {
        return Err(EvalError(format!("{what} is not a finite number")));
    }
    Ok(Value::Real(v))
}

fn int(v: Option<i64>, wrapped: i64, mode: Arith, what: &str) -> Result<Value, EvalError> {
    match (mode, v) {
        (Arith::Checked, None) => Err(EvalError(format!("{what} overflows a 64-bit integer"))),
        (Arith::Checked, Some(v)) => Ok(Value::Int(v)),
        (Arith::Wrapping, _) => Ok(Value::Int(wrapped)),
    }
}

/// Applies a unary operator.
pub fn unary(op: UnOp, a: Value, mode: Arith) -> Result<Value, EvalError> {
    match (op, a) {
        (UnOp::Neg, Value::Int(x)) => int(x.checked_neg(), x.wrapping_neg(), mode, "the negation"),
        (UnOp::Neg, Value::Real(x)) => Ok(Value::Real(-x)),
        (UnOp::Not, Value::Bool(b)) => Ok(Value::Bool(!b)),
        _ => Err(EvalError("operand of the wrong type".into())),
    }
}

/// Applies a binary operator. Int operands of real operations must already be converted;
/// comparisons of an int with a real compare as reals.
pub fn binary(op: BinOp, a: Value, b: Value, mode: Arith) -> Result<Value, EvalError> {
    use Value::*;
    Ok(match (op, a, b) {
        (BinOp::Or, Bool(x), Bool(y)) => Bool(x || y),
        (BinOp::And, Bool(x), Bool(y)) => Bool(x && y),
        (BinOp::Eq, Bool(x), Bool(y)) => Bool(x == y),
        (BinOp::Ne, Bool(x), Bool(y)) => Bool(x != y),
        (BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge, Int(x), Int(y)) => {
            Bool(compare(op, x.cmp(&y)))
        }
        (BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge, x, y) => {
            let (x, y) = (x.as_f64(), y.as_f64());
            Bool(match op {
                BinOp::Eq => x == y,
                BinOp::Ne => x != y,
                BinOp::Lt => x < y,
                BinOp::Le => x <= y,
                BinOp::Gt => x > y,
                _ => x >= y,
            })
        }
        (BinOp::Add, Int(x), Int(y)) => {
            return int(x.checked_add(y), x.wrapping_add(y), mode, "the sum");
        }
        (BinOp::Sub, Int(x), Int(y)) => {
            return int(x.checked_sub(y), x.wrapping_sub(y), mode, "the difference");
        }
        (BinOp::Mul, Int(x), Int(y)) => {
            return int(x.checked_mul(y), x.wrapping_mul(y), mode, "the product");
        }
        (BinOp::Add, Real(x), Real(y)) => return real(x + y, mode, "the sum"),
        (BinOp::Sub, Real(x), Real(y)) => return real(x - y, mode, "the difference"),
        (BinOp::Mul, Real(x), Real(y)) => return real(x * y, mode, "the product"),
        (BinOp::Div, Real(x), Real(y)) => {
            if mode == Arith::Checked && y == 0.0 {
                return Err(EvalError("division by zero".into()));
            }
            return real(x / y, mode, "the quotient");
        }
        (BinOp::Pow, Real(x), Real(y)) => return real(x.powf(y), mode, "the power"),
        _ => return Err(EvalError("operands of the wrong type".into())),
    })
}

fn compare(op: BinOp, o: std::cmp::Ordering) -> bool {
    use std::cmp::Ordering::*;
    match op {
        BinOp::Eq => o == Equal,
        BinOp::Ne => o != Equal,
        BinOp::Lt => o == Less,
        BinOp::Le => o != Greater,
        BinOp::Gt => o == Greater,
        _ => o != Less,
    }
}

/// Converts a real to an int the way the kernels do: saturating at the i64 range, NaN to 0.
pub fn real_to_int(x: f64) -> i64 {
    x as i64
}

/// Rounds halves away from zero (`round(2.5) = 3`, `round(-2.5) = -3`).
pub fn round_half_away(x: f64) -> f64 {
    x.round()
}

/// Applies a built-in function. Argument types are as the checker typed them: for `abs`,
/// `min`, `max`, `clamp` and `sign` either all int or all real.
pub fn call(f: Func, args: &[Value], mode: Arith) -> Result<Value, EvalError> {
    use Value::*;
    let name = f.name();
    let r = |v: f64| real(v, mode, &format!("{name}(...)"));
    let to_int = |v: f64| -> Result<Value, EvalError> {
        if mode == Arith::Checked && !(v.is_finite() && v.abs() < 9.2e18) {
            return Err(EvalError(format!("{name}(...) does not fit in an int")));
        }
        // At run time too, an int of NaN or an infinity has no value (the compiled kernels
        // report it as well, rather than take the saturated conversion).
        if !v.is_finite() {
            return Err(EvalError(format!(
                "{name}(...) of a value that is not a finite number"
            )));
        }
        Ok(Int(real_to_int(v)))
    };
    Ok(match (f, args) {
        (Func::Abs, [Int(x)]) => return int(x.checked_abs(), x.wrapping_abs(), mode, "abs(...)"),
        (Func::Abs, [Real(x)]) => Real(x.abs()),
        (Func::Min, [Int(x), Int(y)]) => Int(*x.min(y)),
        (Func::Max, [Int(x), Int(y)]) => Int(*x.max(y)),
        (Func::Min, [Real(x), Real(y)]) => Real(x.min(*y)),
        (Func::Max, [Real(x), Real(y)]) => Real(x.max(*y)),
        (Func::Sqrt, [Real(x)]) => return r(x.sqrt()),
        (Func::Exp, [Real(x)]) => return r(x.exp()),
        (Func::Ln, [Real(x)]) => return r(x.ln()),
        (Func::Sin, [Real(x)]) => return r(x.sin()),
        (Func::Cos, [Real(x)]) => return r(x.cos()),
        (Func::Tan, [Real(x)]) => return r(x.tan()),
        (Func::Tanh, [Real(x)]) => return r(x.tanh()),
        (Func::Atan2, [Real(y), Real(x)]) => return r(y.atan2(*x)),
        (Func::Floor, [Int(x)]) | (Func::Ceil, [Int(x)]) | (Func::Round, [Int(x)]) => Int(*x),
        (Func::Floor, [Real(x)]) => return to_int(x.floor()),
        (Func::Ceil, [Real(x)]) => return to_int(x.ceil()),
        (Func::Round, [Real(x)]) => return to_int(round_half_away(*x)),
        (Func::Clamp, [_, lo, hi]) if mode == Arith::Checked && lo.as_f64() > hi.as_f64() => {
            return Err(EvalError(format!(
                "clamp's low bound {} is above its high bound {}",
                lo.show(),
                hi.show()
            )));
        }
        (Func::Clamp, [Int(x), Int(lo), Int(hi)]) => Int((*x).max(*lo).min(*hi)),
        // By comparisons (a NaN stays NaN), exactly as the compiled kernels do it.
        (Func::Clamp, [Real(x), Real(lo), Real(hi)]) => Real(if *x < *lo {
            *lo
        } else if *x > *hi {
            *hi
        } else {
            *x
        }),
        (Func::Sign, [Int(x)]) => Int(x.signum()),
        (Func::Sign, [Real(x)]) => Real(if *x > 0.0 {
            1.0
        } else if *x < 0.0 {
            -1.0
        } else {
            0.0
        }),
        _ => return Err(EvalError(format!("wrong arguments to {name}"))),
    })
}
