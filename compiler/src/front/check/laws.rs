//! The laws of `hold` behaviors: the held controls, one expression per control (which may read
//! `time`) or an `lqr(Q = ..., R = ...) at (...)` controller, and the time bound a law over
//! `time` needs.
//!
//! Input: a `hold` behavior's AST. Output: its [`BehaviorBody::Hold`] with the controls, the
//! laws (empty for `lqr`, whose laws `analysis::lqr` derives) and the horizon.
//! Invariants: the held controls are distinct controls; there are as many laws as controls;
//! a law reads the state and `time` only (no control, no other condition term); a law that
//! reads `time` belongs to a behavior whose condition ends it by `time >= T` (or `time > T`)
//! at its top level, `T` a positive constant; the weights of `lqr` are constant square
//! matrices named `Q` then `R`, its point names distinct real state variables or held
//! controls with constant values. Dimensions, ranges and definiteness are `analysis::lqr`'s.

use super::Checker;
use super::names::{CONDITION, Name, Scope};
use crate::ast::{self, Ident};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;
use hybridc_ir::expr::Memo;
use hybridc_ir::ops::BinOp;

/// A feedback law's scope: the state and the condition terms (all but `time` are refused
/// after typing, with a message of their own).
const LAW: Scope = Scope {
    what: "a feedback law",
    ..CONDITION
};

impl Checker<'_> {
    /// `hold CONTROLS = LAW [in MODE] until COND` of behavior `name`.
    pub(super) fn hold_body(
        &mut self,
        name: &str,
        controls: &[Ident],
        law: &ast::Law,
        mode: Option<usize>,
        until: Option<TExpr>,
    ) -> Option<BehaviorBody> {
        let held = self.held_controls(name, controls);
        // `lqr`: `Some(None)` where it has an error.
        let (laws, lqr) = match law {
            ast::Law::Exprs(es) => (self.law_exprs(name, controls, es), None),
            ast::Law::Lqr(l) => {
                let lqr = held.as_ref().and_then(|h| self.lqr(name, l, h));
                (Some(Vec::new()), Some(lqr.map(Box::new)))
            }
        };
        let lqr = match lqr {
            Some(None) => return None,
            other => other.flatten(),
        };
        let reads_time = laws.as_ref().is_some_and(|ls| {
            ls.iter().any(|l| {
                let mut t = false;
                l.visit(&mut |e| t |= matches!(e.kind, TExprKind::Time));
                t
            })
        });
        let until = until?;
        let horizon = if reads_time {
            match time_bound(&until) {
                Some(h) => Some(Some(h)),
                None => {
                    self.no_horizon(name, &until);
                    None
                }
            }
        } else {
            Some(None)
        };
        Some(BehaviorBody::Hold {
            controls: held?,
            laws: laws?,
            lqr,
            mode,
            until,
            horizon: horizon?,
        })
    }

    /// The held controls' indices: each a control, none twice.
    fn held_controls(&mut self, name: &str, controls: &[Ident]) -> Option<Vec<usize>> {
        let mut out = Vec::new();
        let mut ok = true;
        for c in controls {
            match self.names.get(&c.name) {
                Some((Name::Control(i), _)) if out.contains(i) => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_BEHAVIOR,
                            format!("behavior `{name}` holds `{}` twice", c.name),
                            c.span,
                        )
                        .with_label("held again here"),
                    );
                    ok = false;
                }
                Some((Name::Control(i), _)) => out.push(*i),
                _ => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_BEHAVIOR,
                            format!(
                                "behavior `{name}` holds `{}`, which is not a control",
                                c.name
                            ),
                            c.span,
                        )
                        .with_label("not a control")
                        .with_help("declare it with `control NAME: real in [LO, HI]`"),
                    );
                    ok = false;
                }
            }
        }
        ok.then_some(out)
    }

    /// One real law per held control, over the state and `time`.
    fn law_exprs(
        &mut self,
        name: &str,
        controls: &[Ident],
        es: &[ast::Expr],
    ) -> Option<Vec<TExpr>> {
        if es.len() != controls.len() {
            let span = Span::new(
                es.first().map_or(0, |e| e.span.start),
                es.last().map_or(0, |e| e.span.end),
            );
            self.err(
                Diagnostic::error(
                    codes::BAD_BEHAVIOR,
                    format!(
                        "behavior `{name}` holds {} control(s) but gives {} law(s)",
                        controls.len(),
                        es.len()
                    ),
                    span,
                )
                .with_label("one law per held control")
                .with_help("write `hold (u, w) = (LAW_U, LAW_W)`"),
            );
            return None;
        }
        let mut laws = Vec::new();
        for e in es {
            laws.push(self.law_expr(e));
        }
        laws.into_iter().collect()
    }

    /// A feedback law: a real expression over the state that may read `time`, the time since
    /// the behavior started (no other condition term).
    fn law_expr(&mut self, e: &ast::Expr) -> Option<TExpr> {
        let law = self.typed(e, LAW, Type::Real, "a feedback law")?;
        let mut other = None;
        law.visit(&mut |x| {
            let word = match x.kind {
                TExprKind::Blocked => "blocked",
                TExprKind::Jumped => "jumped",
                TExprKind::Steps => "steps",
                TExprKind::InMode(_) => "in MODE",
                _ => return,
            };
            other.get_or_insert((word, x.span));
        });
        if let Some((word, span)) = other {
            self.err(
                Diagnostic::error(
                    codes::CONDITION_ONLY,
                    format!("`{word}` is only meaningful in a behavior's `until` condition"),
                    span,
                )
                .with_label("not allowed in a feedback law")
                .with_note(
                    "a law may read the state and `time`, the time since the behavior started",
                ),
            );
            return None;
        }
        Some(law)
    }

    /// A law over `time` whose behavior's condition has no `time >= T` bound.
    fn no_horizon(&mut self, name: &str, until: &TExpr) {
        self.err(
            Diagnostic::error(
                codes::BAD_BEHAVIOR,
                format!(
                    "the law of behavior `{name}` reads `time`, but its condition does not end it by a time bound"
                ),
                until.span,
            )
            .with_label("no `time >= T` here")
            .with_note("a law over `time` is compiled into one flow step per step of the run, so the run must end by a constant time")
            .with_help("end the condition with `|| time >= T`, `T` a positive constant"),
        );
    }

    /// `lqr(Q = ..., R = ...) at (...)` of behavior `name` holding `held`.
    fn lqr(&mut self, name: &str, l: &ast::LqrLaw, held: &[usize]) -> Option<Lqr> {
        let mut mats = Vec::new();
        for ((id, m), want) in l.weights.iter().zip(["Q", "R"]) {
            if id.name != want {
                self.err(
                    Diagnostic::error(
                        codes::BAD_BEHAVIOR,
                        format!("the weights of `lqr` are `Q` then `R`, found `{}`", id.name),
                        id.span,
                    )
                    .with_label(format!("expected `{want}`"))
                    .with_help("write `lqr(Q = [..], R = [..])`"),
                );
                mats.push(None);
                continue;
            }
            mats.push(self.matrix(m));
        }
        let mut point = Vec::new();
        let mut trim = Vec::new();
        let mut seen: Vec<&str> = Vec::new();
        let mut ok = true;
        for (id, e) in &l.point {
            if seen.contains(&id.name.as_str()) {
                self.err(
                    Diagnostic::error(
                        codes::BAD_BEHAVIOR,
                        format!("`{}` is given twice in the operating point", id.name),
                        id.span,
                    )
                    .with_label("given again here"),
                );
                ok = false;
                continue;
            }
            seen.push(&id.name);
            let value = self.const_real(e);
            match (self.names.get(&id.name).map(|n| n.0.clone()), value) {
                (Some(Name::State(i)), Some(v)) => point.push((i, v)),
                (Some(Name::Control(j)), Some(v)) if held.contains(&j) => trim.push((j, v)),
                (_, None) => ok = false,
                _ => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_BEHAVIOR,
                            format!(
                                "the operating point of behavior `{name}` names `{}`, which is neither a state variable nor a control it holds",
                                id.name
                            ),
                            id.span,
                        )
                        .with_label("not a state variable or held control")
                        .with_help("list the state variables' values, and optionally the held controls' trim values"),
                    );
                    ok = false;
                }
            }
        }
        let r = mats.pop().flatten();
        let q = mats.pop().flatten();
        let spans = [l.weights[0].1.span, l.weights[1].1.span];
        Some(Lqr {
            q: q?,
            r: r?,
            point: ok.then_some(point)?,
            trim,
            span: l.span,
            weight_spans: spans,
            gains: None,
        })
    }

    /// A constant square matrix (a diagonal one from `[a, b]`).
    fn matrix(&mut self, m: &ast::Matrix) -> Option<Vec<Vec<f64>>> {
        let mut rows = Vec::new();
        for r in &m.rows {
            let vals: Vec<Option<f64>> = r.iter().map(|e| self.const_real(e)).collect();
            rows.push(vals.into_iter().collect::<Option<Vec<f64>>>());
        }
        let rows: Vec<Vec<f64>> = rows.into_iter().collect::<Option<_>>()?;
        if m.diagonal {
            let d = &rows[0];
            return Some(
                (0..d.len())
                    .map(|i| {
                        (0..d.len())
                            .map(|j| if i == j { d[i] } else { 0.0 })
                            .collect()
                    })
                    .collect(),
            );
        }
        if rows.iter().any(|r| r.len() != rows.len()) {
            self.err(
                Diagnostic::error(
                    codes::BAD_BEHAVIOR,
                    format!(
                        "a weight matrix must be square: {} rows of {} entries",
                        rows.len(),
                        rows.iter()
                            .map(|r| r.len().to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    m.span,
                )
                .with_label("not square")
                .with_help("write one row per regulated variable, or `[a, b]` for a diagonal"),
            );
            return None;
        }
        Some(rows)
    }
}

/// The `(T, strict)` of a `time >= T` (`time > T`: strict) that ends a run at the top level
/// of `until` (itself, or a side of a top-level `||`), `T` a positive constant.
pub(super) fn time_bound(until: &TExpr) -> Option<(f64, bool)> {
    time_bound_in(until, &mut Memo::new())
}

/// [`time_bound`], a shared side of an `||` looked at once.
fn time_bound_in(until: &TExpr, memo: &mut Memo<Option<(f64, bool)>>) -> Option<(f64, bool)> {
    match &until.kind {
        TExprKind::Binary(BinOp::Or, a, b) => {
            let x = memo.get(a, |m, a| time_bound_in(a, m));
            match (x, memo.get(b, |m, b| time_bound_in(b, m))) {
                (Some(x), Some(y)) => Some(if x.0 <= y.0 { x } else { y }),
                (x, y) => x.or(y),
            }
        }
        TExprKind::Binary(op @ (BinOp::Ge | BinOp::Gt), a, b)
            if matches!(a.kind, TExprKind::Time) =>
        {
            let t = match b.kind {
                TExprKind::Real(t) => t,
                TExprKind::ToReal(ref i) => i.constant()?.as_f64(),
                _ => return None,
            };
            (t.is_finite() && t > 0.0).then_some((t, *op == BinOp::Gt))
        }
        _ => None,
    }
}
