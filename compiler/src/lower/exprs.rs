//! Grid expressions the constructs share: start sets (with a tolerance on real axes), the
//! interval and finiteness tests of flow steps, and the rewrite of small powers.

use super::*;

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
    let rec = |x: &GExpr| Box::new(small_powers(x));
    let kind = match &e.kind {
        GExprKind::Binary(BinOp::Pow, a, b) if matches!(b.kind, GExprKind::Real(n) if n == 2.0 || n == 3.0) =>
        {
            let base = small_powers(a);
            let square =
                GExprKind::Binary(BinOp::Mul, Box::new(base.clone()), Box::new(base.clone()));
            if matches!(b.kind, GExprKind::Real(n) if n == 2.0) {
                square
            } else {
                let sq = GExpr {
                    kind: square,
                    ty: Type::Real,
                    span: e.span,
                };
                GExprKind::Binary(BinOp::Mul, Box::new(sq), Box::new(base))
            }
        }
        GExprKind::ToReal(a) => GExprKind::ToReal(rec(a)),
        GExprKind::Unary(op, a) => GExprKind::Unary(*op, rec(a)),
        GExprKind::Binary(op, a, b) => GExprKind::Binary(*op, rec(a), rec(b)),
        GExprKind::If(c, a, b) => GExprKind::If(rec(c), rec(a), rec(b)),
        GExprKind::Call(f, args) => GExprKind::Call(*f, args.iter().map(small_powers).collect()),
        other => other.clone(),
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
        .map(|s| grid::at_point(&tolerant(&s.guard, reals), values, &[]))
        .fold(boolean(false), or)
}

/// `e` with each comparison of reals that reads a real variable widened by a billionth of
/// the finest cell among the real variables it reads.
pub fn tolerant(e: &TExpr, reals: &[Option<RealAxis>]) -> TExpr {
    e.rewrite(&mut |x| {
        let TExprKind::Binary(op, a, b) = &x.kind else {
            return None;
        };
        if !op.is_comparison() || a.ty != Type::Real || b.ty != Type::Real {
            return None;
        }
        let mut cell = f64::INFINITY;
        x.visit(&mut |y| {
            if let TExprKind::State(i) = y.kind
                && let Some(r) = reals[i]
            {
                cell = cell.min(r.step);
            }
        });
        if !cell.is_finite() {
            return None;
        }
        let (a, b) = (tolerant(a, reals), tolerant(b, reals));
        let eps = real(cell * 1e-9);
        let abs = |d: TExpr| {
            TExpr::new(
                TExprKind::Call(crate::model::Func::Abs, vec![d]),
                Type::Real,
            )
        };
        Some(match op {
            BinOp::Eq => compare(BinOp::Le, abs(sub(a, b)), eps),
            BinOp::Ne => compare(BinOp::Gt, abs(sub(a, b)), eps),
            BinOp::Le | BinOp::Lt => {
                let eps = if *op == BinOp::Le {
                    eps
                } else {
                    real(-cell * 1e-9)
                };
                compare(*op, a, add(b, eps))
            }
            _ => {
                let eps = if *op == BinOp::Ge {
                    eps
                } else {
                    real(-cell * 1e-9)
                };
                compare(*op, add(a, eps), b)
            }
        })
    })
}

/// `!(abs(x) < inf)`: true when `x` is NaN or infinite.
pub(super) fn not_finite(x: &GExpr) -> GExpr {
    let abs = GExpr {
        kind: GExprKind::Call(crate::model::Func::Abs, vec![x.clone()]),
        ty: Type::Real,
        span: Span::default(),
    };
    let lt = GExpr {
        kind: GExprKind::Binary(BinOp::Lt, Box::new(abs), Box::new(real(f64::INFINITY))),
        ty: Type::Bool,
        span: Span::default(),
    };
    not(lt)
}

/// `lo <= x && x <= hi` of a real axis.
pub(super) fn in_interval(x: &GExpr, a: RealAxis) -> GExpr {
    let hi = a.lo + a.step * (a.points - 1) as f64;
    let ge = GExpr {
        kind: GExprKind::Binary(BinOp::Ge, Box::new(x.clone()), Box::new(real(a.lo))),
        ty: Type::Bool,
        span: Span::default(),
    };
    let le = GExpr {
        kind: GExprKind::Binary(BinOp::Le, Box::new(x.clone()), Box::new(real(hi))),
        ty: Type::Bool,
        span: Span::default(),
    };
    and(ge, le)
}
