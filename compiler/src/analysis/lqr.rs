//! The laws of `hold ... = lqr(Q = ..., R = ...) at (...)` behaviors: the mode's flow
//! linearized at the operating point by symbolic derivatives ([`super::derivative`]), the trim
//! control, the Riccati solution ([`super::riccati`]) and the constrained law
//! `clamp(u0 - K (x - x0), lo, hi)` of each held control.
//!
//! Input: a checked [`Model`] whose `lqr` behaviors have no laws yet. Output: the same model
//! with each such behavior's laws and [`Gains`], or H0042 diagnostics at the `lqr` text.
//! Invariants: the linearized mode is the behavior's `in MODE`, else the model's only mode
//! with a flow; the regulated variables are that mode's flowing variables in declaration
//! order (the rows of `Q`), the controls the held ones in the order written (the rows of `R`);
//! the operating point gives every variable the flow reads, inside its domain; the trim
//! `u0` is the given one, or solves `f(x0, u0) = 0` (Gauss-Newton from the middle of the
//! controls' ranges, to 1e-10 of the flow's scale) and lies in the controls' ranges; the
//! held controls are real controls with a range, which the law is clamped to.

use super::derivative::{Wrt, derivative};
use super::dynamics::num;
use super::riccati::{self, CareError};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::{BehaviorBody, ControlDomain, Domain, Func, Gains, Lqr, Model, TExpr, Type};
use crate::span::Span;
use hybridc_ir::build::{call, mul, real, sub};
use hybridc_ir::expr::ExprKind;
use nalgebra::DMatrix;

/// Derives the law of every `lqr` behavior of `model`; the diagnostics of those it cannot.
pub fn derive_laws(model: &mut Model) -> Vec<Diagnostic> {
    let mut out = Vec::new();
    for bi in 0..model.behaviors.len() {
        let BehaviorBody::Hold {
            controls,
            lqr: Some(lqr),
            mode,
            ..
        } = &model.behaviors[bi].body
        else {
            continue;
        };
        match derive(model, &model.behaviors[bi].name, controls, lqr, *mode) {
            Ok((laws, gains)) => {
                if let BehaviorBody::Hold {
                    laws: l,
                    lqr: Some(lqr),
                    ..
                } = &mut model.behaviors[bi].body
                {
                    *l = laws;
                    lqr.gains = Some(gains);
                }
            }
            Err(d) => out.push(d),
        }
    }
    out
}

/// The law and gains of one `lqr` behavior named `name`.
fn derive(
    model: &Model,
    name: &str,
    controls: &[usize],
    lqr: &Lqr,
    mode: Option<usize>,
) -> Result<(Vec<TExpr>, Gains), Diagnostic> {
    let mi = linearized_mode(model, name, lqr, mode)?;
    let m = &model.modes[mi];
    let ranges = control_ranges(model, name, controls, lqr.span)?;
    let mut vars: Vec<usize> = m.flow.iter().map(|(v, _)| *v).collect();
    vars.sort_unstable();
    let x = operating_point(model, name, lqr, mi, &vars)?;
    check_sizes(model, name, lqr, mi, &vars, controls.len())?;
    let flow: Vec<&TExpr> = vars
        .iter()
        .filter_map(|v| m.flow.iter().find(|(w, _)| w == v).map(|(_, e)| e))
        .collect();
    let u = trim(model, name, lqr, controls, &ranges, &flow, &x)?;
    let (a, b) = linearize(model, name, lqr, (&vars, controls), &flow, (&x, &u))?;
    let to_dm = |rows: &[Vec<f64>]| DMatrix::from_fn(rows.len(), rows.len(), |i, j| rows[i][j]);
    let care = riccati::solve(&a, &b, &to_dm(&lqr.q), &to_dm(&lqr.r))
        .map_err(|e| care_error(model, name, lqr, &vars, e))?;
    let x0: Vec<f64> = vars.iter().map(|v| x[*v]).collect();
    let u0: Vec<f64> = controls.iter().map(|c| u[*c]).collect();
    let laws = (0..controls.len())
        .map(|i| {
            let k: Vec<f64> = care.k.row(i).iter().copied().collect();
            law(&vars, &x0, u0[i], k.into_iter(), ranges[i], lqr.span)
        })
        .collect();
    let rows = |m: &DMatrix<f64>| {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    Ok((
        laws,
        Gains {
            mode: mi,
            vars,
            x0,
            u0,
            a: rows(&a),
            b: rows(&b),
            k: rows(&care.k),
            p: rows(&care.p),
            residual: care.residual,
            decay: care.decay,
        },
    ))
}

/// The mode whose flow is linearized: `in MODE`, else the model's only mode with a flow.
fn linearized_mode(
    model: &Model,
    name: &str,
    lqr: &Lqr,
    mode: Option<usize>,
) -> Result<usize, Diagnostic> {
    let fail = |msg: String| Diagnostic::error(codes::NO_CONTROLLER, msg, lqr.span);
    let flowing: Vec<usize> = (0..model.modes.len())
        .filter(|&m| !model.modes[m].flow.is_empty())
        .collect();
    match (mode, flowing.as_slice()) {
        (Some(m), _) if !model.modes[m].flow.is_empty() => Ok(m),
        (Some(m), _) => Err(fail(format!(
            "behavior `{name}` linearizes the flow of mode `{}`, which has none",
            model.modes[m].name
        ))
        .with_label("no flow to linearize")),
        (None, [one]) => Ok(*one),
        (None, []) => Err(fail(format!(
            "behavior `{name}` derives an `lqr` law, but the model has no flow to linearize"
        ))
        .with_label("no flow")),
        (None, _) => Err(fail(format!(
            "behavior `{name}` derives an `lqr` law, but several modes have a flow: say which one to linearize"
        ))
        .with_label("which mode's flow?")
        .with_help("add `in MODE` after the law")),
    }
}

/// `Q` is n x n over the `vars` of mode `mi`, `R` is `nc` x `nc` over the held controls.
fn check_sizes(
    model: &Model,
    name: &str,
    lqr: &Lqr,
    mi: usize,
    vars: &[usize],
    nc: usize,
) -> Result<(), Diagnostic> {
    let nv = vars.len();
    for (w, (mat, want, what)) in [(&lqr.q, nv, "Q"), (&lqr.r, nc, "R")]
        .into_iter()
        .enumerate()
    {
        if mat.len() == want {
            continue;
        }
        let of = if w == 0 {
            let names: Vec<&str> = vars
                .iter()
                .map(|v| model.states[*v].name.as_str())
                .collect();
            format!(
                "the {want} flowing variables of mode `{}` ({})",
                model.modes[mi].name,
                names.join(", ")
            )
        } else {
            format!("the {want} held control(s)")
        };
        return Err(Diagnostic::error(
            codes::NO_CONTROLLER,
            format!(
                "`{what}` of behavior `{name}` is {n} x {n}, but it weighs {of}",
                n = mat.len()
            ),
            lqr.weight_spans[w],
        )
        .with_label(format!("expected {want} x {want}")));
    }
    Ok(())
}

/// `A = df/dx` over `vars` and `B = df/du` over the held controls, the symbolic derivatives
/// of `flow` (one expression per regulated variable) evaluated at the point `(x, u)`.
fn linearize(
    model: &Model,
    name: &str,
    lqr: &Lqr,
    (vars, controls): (&[usize], &[usize]),
    flow: &[&TExpr],
    (x, u): (&[f64], &[f64]),
) -> Result<(DMatrix<f64>, DMatrix<f64>), Diagnostic> {
    let fail = |msg: String| Diagnostic::error(codes::NO_CONTROLLER, msg, lqr.span);
    let eval = |e: &TExpr| {
        num(model, e, x, u).map_err(|e| {
            fail(format!(
                "behavior `{name}`: linearizing the flow failed: {e}"
            ))
        })
    };
    let mut a = DMatrix::zeros(vars.len(), vars.len());
    let mut b = DMatrix::zeros(vars.len(), controls.len());
    for (i, f) in flow.iter().enumerate() {
        for (j, v) in vars.iter().enumerate() {
            a[(i, j)] = eval(&derivative(f, Wrt::State(*v)))?;
        }
        for (j, c) in controls.iter().enumerate() {
            b[(i, j)] = eval(&derivative(f, Wrt::Control(*c)))?;
        }
    }
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(fail(format!(
            "behavior `{name}`: the flow's derivatives at the operating point are not finite numbers"
        )));
    }
    Ok((a, b))
}

/// The range `[lo, hi]` of each held control; each must be a real control with a range.
fn control_ranges(
    model: &Model,
    name: &str,
    controls: &[usize],
    span: Span,
) -> Result<Vec<(f64, f64)>, Diagnostic> {
    controls
        .iter()
        .map(|c| match model.controls[*c].domain {
            ControlDomain::Real { lo, hi, .. } => Ok((lo, hi)),
            ControlDomain::Set(_) => Err(Diagnostic::error(
                codes::NO_CONTROLLER,
                format!(
                    "behavior `{name}` derives an `lqr` law for `{}`, which is a set of values, not a range",
                    model.controls[*c].name
                ),
                span,
            )
            .with_label("a linear law needs a range to clamp to")
            .with_help("declare it `control NAME: real in [LO, HI]`")),
        })
        .collect()
}

/// The full state vector of the operating point: every flowing variable and every variable
/// the flow reads given, inside its domain (the others 0, unread).
fn operating_point(
    model: &Model,
    name: &str,
    lqr: &Lqr,
    mi: usize,
    vars: &[usize],
) -> Result<Vec<f64>, Diagnostic> {
    let fail = |msg: String| Diagnostic::error(codes::NO_CONTROLLER, msg, lqr.span);
    let mut needed: Vec<usize> = vars.to_vec();
    for (_, e) in &model.modes[mi].flow {
        e.visit(&mut |x| {
            if let ExprKind::State(i) = x.kind
                && !needed.contains(&i)
            {
                needed.push(i);
            }
        });
    }
    needed.sort_unstable();
    let missing: Vec<&str> = needed
        .iter()
        .filter(|v| !lqr.point.iter().any(|(w, _)| w == *v))
        .map(|v| model.states[*v].name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(fail(format!(
            "the operating point of behavior `{name}` does not give {}, which the flow of mode `{}` reads or moves",
            missing.join(", "),
            model.modes[mi].name
        ))
        .with_label("incomplete operating point")
        .with_help(format!("add `{} = VALUE` to `at (...)`", missing[0])));
    }
    let mut x = vec![0.0; model.states.len()];
    for &(v, value) in &lqr.point {
        let s = &model.states[v];
        let (lo, hi) = match s.domain {
            Domain::Real { lo, hi, .. } => (lo, hi),
            Domain::Int { lo, hi } => (lo as f64, hi as f64),
        };
        if !(lo <= value && value <= hi) {
            return Err(fail(format!(
                "the operating point of behavior `{name}` puts `{}` at {value}, outside its domain [{lo}, {hi}]",
                s.name
            ))
            .with_label("outside the state box")
            .with_help("linearize at a point of the state box"));
        }
        x[v] = value;
    }
    Ok(x)
}

/// The controls at the operating point: the given trim, the rest solving `f(x0, u0) = 0`
/// by Gauss-Newton (from the middle of their ranges); inside their ranges.
fn trim(
    model: &Model,
    name: &str,
    lqr: &Lqr,
    controls: &[usize],
    ranges: &[(f64, f64)],
    flow: &[&TExpr],
    x: &[f64],
) -> Result<Vec<f64>, Diagnostic> {
    let fail = |msg: String| Diagnostic::error(codes::NO_CONTROLLER, msg, lqr.span);
    let mut u = vec![0.0; model.controls.len()];
    let mut free = Vec::new();
    for (c, (lo, hi)) in controls.iter().zip(ranges) {
        match lqr.trim.iter().find(|(d, _)| d == c) {
            Some((_, v)) => u[*c] = *v,
            None => {
                u[*c] = 0.5 * (lo + hi);
                free.push(*c);
            }
        }
    }
    let eval = |e: &TExpr, u: &[f64]| {
        num(model, e, x, u).map_err(|e| {
            fail(format!(
                "behavior `{name}`: the flow at the operating point failed: {e}"
            ))
        })
    };
    let residual = |u: &[f64]| -> Result<DMatrix<f64>, Diagnostic> {
        let v: Result<Vec<f64>, Diagnostic> = flow.iter().map(|f| eval(f, u)).collect();
        Ok(DMatrix::from_column_slice(flow.len(), 1, &v?))
    };
    if !free.is_empty() {
        let jac: Vec<Vec<TExpr>> = flow
            .iter()
            .map(|f| {
                free.iter()
                    .map(|c| derivative(f, Wrt::Control(*c)))
                    .collect()
            })
            .collect();
        for _ in 0..50 {
            let r = residual(&u)?;
            let mut j = DMatrix::zeros(flow.len(), free.len());
            for (i, row) in jac.iter().enumerate() {
                for (k, d) in row.iter().enumerate() {
                    j[(i, k)] = eval(d, &u)?;
                }
            }
            let Ok(step) = j.svd(true, true).solve(&r, 1e-14) else {
                break;
            };
            for (k, c) in free.iter().enumerate() {
                u[*c] -= step[(k, 0)];
            }
            if step.amax() <= 1e-15 * (1.0 + u.iter().fold(0.0f64, |a, v| a.max(v.abs()))) {
                break;
            }
        }
        let r = residual(&u)?;
        let scale = 1.0 + x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        // A residual that is NaN is no equilibrium either.
        let balanced = r.amax() <= 1e-10 * scale;
        if !balanced {
            let given: Vec<String> = free
                .iter()
                .map(|c| {
                    // Rounding leaves the least-squares trim a few ulps off zero.
                    let v = if u[*c].abs() < 1e-12 { 0.0 } else { u[*c] };
                    format!(
                        "{} = {}",
                        model.controls[*c].name,
                        crate::ast::format_real(v)
                    )
                })
                .collect();
            return Err(fail(format!(
                "the operating point of behavior `{name}` is not an equilibrium: no value of the held controls makes the flow zero there (the closest, {}, leaves a derivative of {})",
                given.join(", "),
                crate::ast::format_real(r.amax())
            ))
            .with_label("no trim control here")
            .with_help("linearize at an equilibrium, or give the trim in `at (...)` (as `u = U0`) to linearize about a moving point"));
        }
    }
    for (c, (lo, hi)) in controls.iter().zip(ranges) {
        if !(*lo <= u[*c] && u[*c] <= *hi) {
            return Err(fail(format!(
                "the trim of behavior `{name}` sets `{}` to {}, outside its range [{lo}, {hi}]",
                model.controls[*c].name,
                crate::ast::format_real(u[*c])
            ))
            .with_label("trim outside the control's range"));
        }
    }
    Ok(u)
}

/// `clamp(u0 - sum_j k_j (x_j - x0_j), lo, hi)` (zero gains left out), at `span`.
fn law(
    vars: &[usize],
    x0: &[f64],
    u0: f64,
    k: impl Iterator<Item = f64>,
    (lo, hi): (f64, f64),
    span: Span,
) -> TExpr {
    let mut e = real(u0);
    for ((v, x0), kj) in vars.iter().zip(x0).zip(k) {
        if kj == 0.0 {
            continue;
        }
        let dx = sub(TExpr::new(ExprKind::State(*v), Type::Real), real(*x0));
        e = sub(e, mul(real(kj), dx));
    }
    let mut clamped = call(Func::Clamp, vec![e, real(lo), real(hi)], Type::Real);
    clamped.span = span;
    clamped
}

/// The diagnostic of a Riccati equation without a stabilizing solution.
fn care_error(model: &Model, name: &str, lqr: &Lqr, vars: &[usize], e: CareError) -> Diagnostic {
    let names: Vec<&str> = vars
        .iter()
        .map(|v| model.states[*v].name.as_str())
        .collect();
    let eig = |l: nalgebra::Complex<f64>| {
        if l.im == 0.0 {
            crate::ast::format_real(l.re)
        } else {
            format!(
                "{} {} {}i",
                crate::ast::format_real(l.re),
                if l.im < 0.0 { "-" } else { "+" },
                crate::ast::format_real(l.im.abs())
            )
        }
    };
    let (span, msg, label, help) = match e {
        CareError::QNotSemidefinite(v) => (
            lqr.weight_spans[0],
            match v.is_nan() {
                true => format!("`Q` of behavior `{name}` is not symmetric"),
                false => format!(
                    "`Q` of behavior `{name}` is not positive semidefinite (it has the eigenvalue {})",
                    crate::ast::format_real(v)
                ),
            },
            "not a valid state weight",
            "use a symmetric `Q` with non-negative eigenvalues, such as a diagonal of non-negative weights",
        ),
        CareError::RNotDefinite => (
            lqr.weight_spans[1],
            format!("`R` of behavior `{name}` is not symmetric positive definite"),
            "not a valid control weight",
            "use a symmetric `R` with positive eigenvalues, such as a diagonal of positive weights",
        ),
        CareError::NotStabilizable(l) => (
            lqr.span,
            format!(
                "the linearization of behavior `{name}` is not stabilizable: its motion with eigenvalue {} (over {}) does not decay and the held controls do not move it",
                eig(l),
                names.join(", ")
            ),
            "(A, B) not stabilizable",
            "hold a control that acts on that motion, or linearize elsewhere",
        ),
        CareError::NotDetectable(l) => (
            lqr.weight_spans[0],
            format!(
                "`Q` of behavior `{name}` does not weigh the undamped motion with eigenvalue {} of the linearization (over {}), so no gain is optimal",
                eig(l),
                names.join(", ")
            ),
            "weigh every variable",
            "give the variables of that motion positive weights in `Q`",
        ),
        CareError::NoSolution(r) => (
            lqr.span,
            format!(
                "the Riccati equation of behavior `{name}` has no stabilizing solution the solver could find (residual {r:.1e})"
            ),
            "no gain",
            "check the weights' scales",
        ),
    };
    Diagnostic::error(codes::NO_CONTROLLER, msg, span)
        .with_label(label)
        .with_help(help)
}
