//! Continuous dynamics on grids, lowered to the kernel IR's branches: a flow step per control
//! level with multilinear interpolation, and resets of real variables interpolated the same
//! way.
//!
//! Input: the checked model's flows, running costs and resets, and the layout's real axes.
//! Output: expressions over grid indices — the coordinate of a real variable at grid index `i`
//! is `lo + h * i` — and [`Corner`] branches whose probabilities are the interpolation weights.
//! Invariants: every expression returned is well typed; the weights of one interpolation are
//! non-negative and sum to 1 (each factor is `w` or `1 - w` with `w` clamped to [0, 1]); a flow
//! step whose end leaves an axis's interval or the mode's invariant is not allowed (the guard
//! says so), so interpolation never reads outside the grid.

use crate::ast::BinOp;
use crate::model::{Func, Scheme, TExpr, TExprKind, Type};
use crate::span::Span;

/// The coordinates of a real axis: value at index `i` is `lo + step * i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RealAxis {
    /// Low end.
    pub lo: f64,
    /// Grid spacing.
    pub step: f64,
    /// Grid points.
    pub points: u64,
}

fn t(kind: TExprKind, ty: Type) -> TExpr {
    TExpr {
        kind,
        ty,
        span: Span::default(),
    }
}

/// A real constant.
pub fn real(v: f64) -> TExpr {
    t(TExprKind::Real(v), Type::Real)
}

fn bin(op: BinOp, a: TExpr, b: TExpr, ty: Type) -> TExpr {
    t(TExprKind::Binary(op, Box::new(a), Box::new(b)), ty)
}

/// `a + b` (reals).
pub fn add(a: TExpr, b: TExpr) -> TExpr {
    bin(BinOp::Add, a, b, Type::Real)
}

/// `a * b` (reals).
pub fn mul(a: TExpr, b: TExpr) -> TExpr {
    bin(BinOp::Mul, a, b, Type::Real)
}

fn sub(a: TExpr, b: TExpr) -> TExpr {
    bin(BinOp::Sub, a, b, Type::Real)
}

/// `a && b`.
pub fn and(a: TExpr, b: TExpr) -> TExpr {
    bin(BinOp::And, a, b, Type::Bool)
}

/// The index variable `i` of a real axis, as an int.
fn index(i: usize) -> TExpr {
    t(TExprKind::State(i), Type::Int)
}

/// The coordinate of real axis `i`: `lo + step * real(index)`.
pub fn coordinate(i: usize, a: RealAxis) -> TExpr {
    add(
        real(a.lo),
        mul(
            real(a.step),
            t(TExprKind::ToReal(Box::new(index(i))), Type::Real),
        ),
    )
}

/// Replaces every state variable `i` for which `with(i)` gives an expression, and every
/// control `j` by `controls[j]` when given.
pub fn substitute(
    e: &TExpr,
    with: &dyn Fn(usize) -> Option<TExpr>,
    controls: &[Option<f64>],
) -> TExpr {
    let rec = |x: &TExpr| Box::new(substitute(x, with, controls));
    let kind = match &e.kind {
        TExprKind::State(i) => {
            if let Some(r) = with(*i) {
                return r;
            }
            TExprKind::State(*i)
        }
        TExprKind::Control(j) => {
            if let Some(Some(v)) = controls.get(*j) {
                return real(*v);
            }
            TExprKind::Control(*j)
        }
        TExprKind::ToReal(a) => TExprKind::ToReal(rec(a)),
        TExprKind::Unary(op, a) => TExprKind::Unary(*op, rec(a)),
        TExprKind::Binary(op, a, b) => TExprKind::Binary(*op, rec(a), rec(b)),
        TExprKind::If(c, a, b) => TExprKind::If(rec(c), rec(a), rec(b)),
        TExprKind::Call(f, args) => TExprKind::Call(
            *f,
            args.iter().map(|x| substitute(x, with, controls)).collect(),
        ),
        other => other.clone(),
    };
    TExpr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// Replaces every occurrence of control `j` by `with` (a feedback law, already over grid
/// indices).
pub fn replace_control(e: &TExpr, j: usize, with: &TExpr) -> TExpr {
    let rec = |x: &TExpr| Box::new(replace_control(x, j, with));
    let kind = match &e.kind {
        TExprKind::Control(k) if *k == j => return with.clone(),
        TExprKind::ToReal(a) => TExprKind::ToReal(rec(a)),
        TExprKind::Unary(op, a) => TExprKind::Unary(*op, rec(a)),
        TExprKind::Binary(op, a, b) => TExprKind::Binary(*op, rec(a), rec(b)),
        TExprKind::If(c, a, b) => TExprKind::If(rec(c), rec(a), rec(b)),
        TExprKind::Call(f, args) => TExprKind::Call(
            *f,
            args.iter().map(|x| replace_control(x, j, with)).collect(),
        ),
        other => other.clone(),
    };
    TExpr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// One flow step of length `dt` from the point `x` (one expression per state variable; int
/// variables stay): the end point under `scheme`. `rhs[v]` is the derivative of variable `v`
/// (`None`: 0), with the controls already substituted.
pub fn integrate(scheme: Scheme, x: &[TExpr], rhs: &[Option<TExpr>], dt: f64) -> Vec<TExpr> {
    let f = |at: &[TExpr]| -> Vec<Option<TExpr>> {
        rhs.iter()
            .map(|r| {
                r.as_ref()
                    .map(|r| substitute(r, &|i| Some(at[i].clone()), &[]))
            })
            .collect()
    };
    let shift = |at: &[TExpr], k: &[Option<TExpr>], h: f64| -> Vec<TExpr> {
        at.iter()
            .zip(k)
            .map(|(a, k)| match k {
                Some(k) => add(a.clone(), mul(real(h), k.clone())),
                None => a.clone(),
            })
            .collect()
    };
    match scheme {
        Scheme::Euler => shift(x, &f(x), dt),
        Scheme::Rk2 => {
            // Heun: average of the slopes at the start and at the Euler end point.
            let k1 = f(x);
            let k2 = f(&shift(x, &k1, dt));
            let avg: Vec<Option<TExpr>> = k1
                .iter()
                .zip(&k2)
                .map(|(a, b)| match (a, b) {
                    (Some(a), Some(b)) => Some(mul(real(0.5), add(a.clone(), b.clone()))),
                    _ => None,
                })
                .collect();
            shift(x, &avg, dt)
        }
        Scheme::Rk4 => {
            let k1 = f(x);
            let k2 = f(&shift(x, &k1, dt / 2.0));
            let k3 = f(&shift(x, &k2, dt / 2.0));
            let k4 = f(&shift(x, &k3, dt));
            let avg: Vec<Option<TExpr>> = (0..x.len())
                .map(|v| match (&k1[v], &k2[v], &k3[v], &k4[v]) {
                    (Some(a), Some(b), Some(c), Some(d)) => Some(mul(
                        real(1.0 / 6.0),
                        add(
                            add(a.clone(), mul(real(2.0), b.clone())),
                            add(mul(real(2.0), c.clone()), d.clone()),
                        ),
                    )),
                    _ => None,
                })
                .collect();
            shift(x, &avg, dt)
        }
    }
}

/// One corner of an interpolation: the probability and the new index of each interpolated
/// axis.
pub struct Corner {
    /// The weight (real).
    pub weight: TExpr,
    /// `(axis, new index)` (int).
    pub indices: Vec<(usize, TExpr)>,
}

/// The corners of the multilinear interpolation of the point `at` (coordinates of the axes in
/// `axes`) on the grid.
pub fn corners(axes: &[(usize, RealAxis)], at: &[TExpr]) -> Vec<Corner> {
    // Per axis: the lower index i0 = clamp(floor(g), 0, points - 2) and the weight
    // w = clamp(g - i0, 0, 1) of the upper neighbour, g = (x - lo) / step.
    let per_axis: Vec<(usize, TExpr, TExpr)> = axes
        .iter()
        .map(|&(v, a)| {
            let g = mul(sub(at[v].clone(), real(a.lo)), real(1.0 / a.step));
            let floor = t(TExprKind::Call(Func::Floor, vec![g.clone()]), Type::Int);
            let i0 = t(
                TExprKind::Call(
                    Func::Clamp,
                    vec![
                        floor,
                        t(TExprKind::Int(0), Type::Int),
                        t(TExprKind::Int(a.points as i64 - 2), Type::Int),
                    ],
                ),
                Type::Int,
            );
            let frac = sub(g, t(TExprKind::ToReal(Box::new(i0.clone())), Type::Real));
            let w = t(
                TExprKind::Call(Func::Clamp, vec![frac, real(0.0), real(1.0)]),
                Type::Real,
            );
            (v, i0, w)
        })
        .collect();
    let d = per_axis.len();
    (0..(1usize << d))
        .map(|bits| {
            let mut weight: Option<TExpr> = None;
            let mut indices = Vec::new();
            for (k, (v, i0, w)) in per_axis.iter().enumerate() {
                let up = bits >> k & 1 == 1;
                let factor = if up {
                    w.clone()
                } else {
                    sub(real(1.0), w.clone())
                };
                weight = Some(match weight {
                    Some(acc) => mul(acc, factor),
                    None => factor,
                });
                let idx = if up {
                    bin(
                        BinOp::Add,
                        i0.clone(),
                        t(TExprKind::Int(1), Type::Int),
                        Type::Int,
                    )
                } else {
                    i0.clone()
                };
                indices.push((*v, idx));
            }
            Corner {
                weight: weight.unwrap_or_else(|| real(1.0)),
                indices,
            }
        })
        .collect()
}
