//! Continuous dynamics on grids, lowered to the kernel IR's branches: a flow step per control
//! level with multilinear interpolation, and resets of real variables interpolated the same
//! way.
//!
//! Input: the checked model's flows, running costs and resets, and the layout's real axes.
//! Output: expressions over grid indices — the coordinate of a real variable at grid index `i`
//! is `lo + h * i` — and [`Corner`] branches whose probabilities are the interpolation weights.
//! Invariants: every expression returned is well typed; the weights of one interpolation are
//! non-negative and sum to 1 (each factor is `w` or `1 - w` with `w` clamped to [0, 1], and
//! within a billionth of 0 or 1 made exactly that); every
//! corner index lies in `0..points` (the lower index is clamped; on a periodic axis the upper
//! neighbour of the last point is point 0); a new value of a real variable (a flow step's end,
//! a reset) passes through its axis's [`bound`] first — clamped, wrapped, or on a constrained
//! axis left as it is, and then a step leaving the interval is not allowed (the guard says
//! so).

use crate::ast::BinOp;
use crate::model::{Func, Scheme, TExpr, Type};
use hybridc_ir::build::binary as bin;
pub use hybridc_ir::build::{add, and, mul, real, sub};
use hybridc_ir::expr::{Coord, Expr, ExprKind, GExpr, GExprKind, Space, to_grid};
pub use hybridc_ir::kernel::{Boundary, RealAxis};

fn t(kind: GExprKind, ty: Type) -> GExpr {
    GExpr::new(kind, ty)
}

/// The coordinate of variable `i` (its value on an int axis, its grid index on a real one).
pub fn index(i: usize) -> GExpr {
    t(GExprKind::State(Coord(i)), Type::Int)
}

/// The coordinate of real axis `i`: `lo + step * real(index)`.
pub fn coordinate(i: usize, a: RealAxis) -> GExpr {
    add(
        real(a.lo),
        mul(real(a.step), t(GExprKind::to_real(index(i)), Type::Real)),
    )
}

/// A model expression at a point: each state variable `i` replaced by `point[i]` (the
/// expression of its value there, over grid coordinates), each control `j` by `controls[j]`
/// where given.
pub fn at_point(e: &TExpr, point: &[GExpr], controls: &[Option<f64>]) -> GExpr {
    to_grid(e, &|i| point[i].clone(), controls)
}

/// The expression with each control `j` replaced by the constant `controls[j]` where given
/// (in either space).
pub fn with_controls<S: Space>(e: &Expr<S>, controls: &[Option<f64>]) -> Expr<S> {
    e.rewrite(&mut |x| match x.kind {
        ExprKind::Control(j) => controls
            .get(j)
            .copied()
            .flatten()
            .map(|v| Expr::new(ExprKind::Real(v), Type::Real)),
        _ => None,
    })
}

/// Replaces every occurrence of control `j` by `with` (a feedback law, already over grid
/// coordinates).
pub fn replace_control(e: &GExpr, j: usize, with: &GExpr) -> GExpr {
    e.rewrite(&mut |x| match x.kind {
        ExprKind::Control(k) if k == j => Some(with.clone()),
        _ => None,
    })
}

/// One flow step of length `dt` from the point `x` (one expression per state variable, of
/// its value over grid coordinates; int variables stay): the end point under `scheme`.
/// `rhs[v]` is the derivative of variable `v` (`None`: 0), a model expression with the
/// controls already substituted.
pub fn integrate(scheme: Scheme, x: &[GExpr], rhs: &[Option<TExpr>], dt: f64) -> Vec<GExpr> {
    let f = |at: &[GExpr]| -> Vec<Option<GExpr>> {
        rhs.iter()
            .map(|r| r.as_ref().map(|r| at_point(r, at, &[])))
            .collect()
    };
    let shift = |at: &[GExpr], k: &[Option<GExpr>], h: f64| -> Vec<GExpr> {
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
            let avg: Vec<Option<GExpr>> = k1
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
            let avg: Vec<Option<GExpr>> = (0..x.len())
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

/// A new value `x` of a real variable on axis `a`, after the axis's boundary: `clamp(x, lo,
/// hi)` on a `clamp` axis; on a `periodic` one `x - L * real(floor((x - lo) / L))` with the
/// period `L = step * points`, which lies in `[lo, lo + L]` up to rounding (the corners map
/// the end `lo + L` to point 0); `x` itself on a constrained axis. A NaN stays NaN (so the
/// kernels still report it).
pub fn bound(x: GExpr, a: RealAxis) -> GExpr {
    match a.boundary {
        Boundary::Constrained => x,
        Boundary::Clamp => t(
            GExprKind::call(Func::Clamp, [x, real(a.lo), real(a.hi())]),
            Type::Real,
        ),
        Boundary::Periodic => {
            let period = a.step * a.points as f64;
            let turns = t(
                GExprKind::call(
                    Func::Floor,
                    [bin(
                        BinOp::Div,
                        sub(x.clone(), real(a.lo)),
                        real(period),
                        Type::Real,
                    )],
                ),
                Type::Int,
            );
            sub(
                x,
                mul(real(period), t(GExprKind::to_real(turns), Type::Real)),
            )
        }
    }
}

/// The point `p` (each variable's value) with every real variable that `moved` passed through
/// its axis's [`bound`].
pub fn bound_point(p: Vec<GExpr>, reals: &[Option<RealAxis>], moved: &[bool]) -> Vec<GExpr> {
    p.into_iter()
        .enumerate()
        .map(|(v, x)| match reals[v] {
            Some(a) if moved[v] => bound(x, a),
            _ => x,
        })
        .collect()
}

/// One corner of an interpolation: the probability and the new index of each interpolated
/// axis.
pub struct Corner {
    /// The weight (real).
    pub weight: GExpr,
    /// `(axis, new index)` (int).
    pub indices: Vec<(usize, GExpr)>,
}

/// The share of a cell within which an interpolation weight is taken as 0 or 1: a step that
/// ends on a grid point up to rounding (`0.95 + 0.1` on a cell of 0.05) lands on it, instead
/// of leaving a weight of 1e-15 on its neighbour, a real chance to the solvers (the states
/// two cells apart stay apart, and a state that cannot reach the target is not given a
/// value of 1e4 through it).
const SNAP: f64 = 1e-9;

/// The weight `w` in [0, 1] with values within [`SNAP`] of 0 or 1 made exactly 0 or 1.
fn snapped(w: GExpr) -> GExpr {
    let below = |x: &GExpr, v: f64| bin(BinOp::Lt, x.clone(), real(v), Type::Bool);
    t(
        GExprKind::if_(
            below(&w, SNAP),
            real(0.0),
            t(
                GExprKind::if_(below(&w, 1.0 - SNAP), w.clone(), real(1.0)),
                Type::Real,
            ),
        ),
        Type::Real,
    )
}

/// The corners of the multilinear interpolation of the point `at` (coordinates of the axes in
/// `axes`) on the grid.
pub fn corners(axes: &[(usize, RealAxis)], at: &[GExpr]) -> Vec<Corner> {
    // Per axis: the lower index i0 = clamp(floor(g), 0, points - 2) and the weight
    // w = clamp(g - i0, 0, 1) of the upper neighbour i0 + 1, g = (x - lo) / step; on a
    // periodic axis i0 = clamp(floor(g), 0, points - 1) and the upper neighbour of the last
    // point is point 0 (the cell from `lo + step * (points - 1)` to `lo + L`, which is `lo`).
    let int = |k: i64| t(GExprKind::Int(k), Type::Int);
    let per_axis: Vec<(usize, GExpr, GExpr, GExpr)> = axes
        .iter()
        .map(|&(v, a)| {
            let periodic = a.boundary == Boundary::Periodic;
            let last = a.points as i64 - 1;
            let g = mul(sub(at[v].clone(), real(a.lo)), real(1.0 / a.step));
            let floor = t(GExprKind::call(Func::Floor, [g.clone()]), Type::Int);
            let top = if periodic { last } else { last - 1 };
            let i0 = t(
                GExprKind::call(Func::Clamp, [floor, int(0), int(top)]),
                Type::Int,
            );
            let frac = sub(g, t(GExprKind::to_real(i0.clone()), Type::Real));
            let w = snapped(t(
                GExprKind::call(Func::Clamp, [frac, real(0.0), real(1.0)]),
                Type::Real,
            ));
            let next = bin(BinOp::Add, i0.clone(), int(1), Type::Int);
            let i1 = if periodic {
                t(
                    GExprKind::if_(
                        bin(BinOp::Eq, i0.clone(), int(last), Type::Bool),
                        int(0),
                        next,
                    ),
                    Type::Int,
                )
            } else {
                next
            };
            (v, i0, i1, w)
        })
        .collect();
    let d = per_axis.len();
    (0..(1usize << d))
        .map(|bits| {
            let mut weight: Option<GExpr> = None;
            let mut indices = Vec::new();
            for (k, (v, i0, i1, w)) in per_axis.iter().enumerate() {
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
                let idx = if up { i1.clone() } else { i0.clone() };
                indices.push((*v, idx));
            }
            Corner {
                weight: weight.unwrap_or_else(|| real(1.0)),
                indices,
            }
        })
        .collect()
}
