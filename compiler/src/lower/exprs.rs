//! Grid expressions the constructs share: start sets (with a tolerance on real axes), the
//! interval and finiteness tests of flow steps, and the rewrite of small powers.

use super::*;
use hybridc_ir::expr::{GridSpace, Memo, Sub};
use hybridc_ir::kernel::within_cells;
use std::sync::Arc;

/// Rewrites small powers in every expression the kernels evaluate in the hot loop.
pub(super) fn expand_small_powers<'a>(
    modes: &mut [ModeIr],
    choices: impl Iterator<Item = &'a mut ChoiceIr>,
) {
    for m in modes {
        for e in [&mut m.exists, &mut m.target, &mut m.terminal] {
            *e = small_powers(e);
        }
    }
    for c in choices {
        c.guard = small_powers(&c.guard);
        c.cost = small_powers(&c.cost);
        for b in &mut c.branches {
            b.probability = small_powers(&b.probability);
            for u in &mut b.updates {
                *u = small_powers(u);
            }
        }
    }
}

/// Rewrites `x ^ 2` and `x ^ 3` (constant exponents) as products, in the IR that both the
/// compiled kernels and the interpreter evaluate: a multiplication instead of a call to `pow`
/// in the inner loop (a flow's `v^2` drag made `pow` 60% of a solve).
pub(super) fn small_powers(e: &GExpr) -> GExpr {
    small_powers_in(e, &mut Memo::new())
}

/// [`small_powers`], each shared node rewritten once into one shared node.
fn small_powers_in(e: &GExpr, memo: &mut Memo<Sub<GridSpace>>) -> GExpr {
    let mut rec = |x: &Sub<GridSpace>| memo.get(x, |m, x| Arc::new(small_powers_in(x, m)));
    let kind = match &e.kind {
        GExprKind::Binary(BinOp::Pow, a, b) if matches!(b.kind, GExprKind::Real(n) if n == 2.0 || n == 3.0) =>
        {
            let base = rec(a);
            let square = GExprKind::binary(BinOp::Mul, base.clone(), base.clone());
            if matches!(b.kind, GExprKind::Real(n) if n == 2.0) {
                square
            } else {
                let sq = GExpr {
                    kind: square,
                    ty: Type::Real,
                    span: e.span,
                };
                GExprKind::binary(BinOp::Mul, sq, base)
            }
        }
        other => other.map_children(&mut rec),
    };
    GExpr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// Where mode `mi` starts: where one of the `start` lines that apply to it holds (every
/// state when the model has none). A comparison that reads a real variable holds within a
/// billionth of that axis's cell, so that `start x == 0.3` finds the grid point whose
/// coordinate rounds to 0.30000000000000004.
pub(super) fn start_set(
    model: &Model,
    mi: usize,
    values: &[GExpr],
    reals: &[Option<RealAxis>],
) -> GExpr {
    if model.starts.is_empty() {
        return boolean(true);
    }
    model
        .starts
        .iter()
        .filter(|s| s.mode.is_none_or(|m| m == mi))
        .map(|s| grid::at_point(&within_cells(&s.guard, reals), values, &[]))
        .fold(boolean(false), or)
}

/// `!(abs(x) < inf)`: true when `x` is NaN or infinite.
pub(super) fn not_finite(x: &GExpr) -> GExpr {
    let abs = GExpr {
        kind: GExprKind::call(crate::model::Func::Abs, [x.clone()]),
        ty: Type::Real,
        span: Span::default(),
    };
    let lt = GExpr {
        kind: GExprKind::binary(BinOp::Lt, abs, real(f64::INFINITY)),
        ty: Type::Bool,
        span: Span::default(),
    };
    not(lt)
}

/// `lo <= x && x <= hi` of a constrained real axis; `true` on a `clamp` or `periodic` one,
/// where `x` has passed through [`grid::bound`] (a value it cannot bring inside, a NaN or one
/// beyond the int range of its wrap, is interpolated at the clamped corners, or reported as
/// not finite).
pub(super) fn in_interval(x: &GExpr, a: RealAxis) -> GExpr {
    if a.boundary != grid::Boundary::Constrained {
        return boolean(true);
    }
    let hi = a.hi();
    let ge = GExpr {
        kind: GExprKind::binary(BinOp::Ge, x.clone(), real(a.lo)),
        ty: Type::Bool,
        span: Span::default(),
    };
    let le = GExpr {
        kind: GExprKind::binary(BinOp::Le, x.clone(), real(hi)),
        ty: Type::Bool,
        span: Span::default(),
    };
    and(ge, le)
}
