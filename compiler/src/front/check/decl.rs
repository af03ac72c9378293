//! Declarations: the objective, constants (with their `--set` overrides), lets, state
//! variables, controls, and the model-level discount, targets, starts and forbids.
//!
//! Input: the file's items, in order. Output: the objective's sense, the declared names, the
//! model's constants, state variables, controls and [`Globals`]. Invariants: constants are
//! evaluated first, each from the ones before it, so every later declaration and setting may
//! use any constant; a later variable used by a constant gets "not a constant" rather than
//! "unknown name"; a variable with an error keeps its name and index (with a placeholder
//! domain), so uses of it do not cascade.

use super::expr::{lift, lit};
use super::names::{DYNAMIC, GUARD, LetValue, Name};
use super::overrides::{OverrideTarget, parse_literal};
use super::settings::Settings;
use super::{Checker, DEFAULT_GRID, DEFAULT_LEVELS};
use crate::ast::{self, Ident, ItemKind};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;

/// The model-level declarations other than the variables.
pub(super) struct Globals {
    pub(super) discount: Discount,
    /// Where the discount is declared (also when its value has an error).
    pub(super) discount_seen: Option<Span>,
    pub(super) targets: Vec<Target>,
    /// Whether some `target` is declared (also when its condition has an error).
    pub(super) target_seen: bool,
    pub(super) starts: Vec<Start>,
    pub(super) forbids: Vec<TExpr>,
}

fn with_article(t: Type) -> &'static str {
    match t {
        Type::Int => "an int",
        Type::Real => "a real",
        Type::Bool => "a bool",
    }
}

impl Checker<'_> {
    /// The objective line (at most one): the sense, and the cost/reward word of every term.
    pub(super) fn objective(&mut self, file: &ast::File) {
        let mut objective_seen: Option<Span> = None;
        for item in &file.items {
            if let ItemKind::Objective {
                sense,
                sense_span,
                word,
                word_span,
            } = &item.kind
            {
                if let Some(first) = objective_seen {
                    self.err(
                        Diagnostic::error(
                            codes::DUPLICATE_DECL,
                            "the objective is declared twice",
                            item.span,
                        )
                        .with_secondary(first, "first declared here"),
                    );
                    continue;
                }
                objective_seen = Some(item.span);
                self.sense = *sense;
                self.sense_span = Some(*sense_span);
                self.word(*word, *word_span);
            }
        }
    }

    /// Notes the names of lets, states and controls before any is declared, so that a
    /// constant using one gets the right message.
    pub(super) fn forward_names(&mut self, file: &ast::File) {
        for item in &file.items {
            let (n, kind) = match &item.kind {
                ItemKind::Let(n, _) => (n, "`let`"),
                ItemKind::State(n, _, _) => (n, "state variable"),
                ItemKind::Control(n, _) => (n, "control"),
                _ => continue,
            };
            self.later.entry(n.name.clone()).or_insert(kind);
        }
    }

    /// The constants, in declaration order (each may use the ones before it).
    pub(super) fn consts(&mut self, file: &ast::File) -> Vec<(String, Value)> {
        let mut consts = Vec::new();
        for item in &file.items {
            if let ItemKind::Const(n, e) = &item.kind {
                let v = self.const_value(n, e);
                if let Some(v) = v {
                    consts.push((n.name.clone(), v));
                }
                self.declare(n, v.map_or(Name::Poisoned, Name::Const));
            }
        }
        consts
    }

    /// Lets, state variables and controls, in declaration order; real axes get their grid
    /// and level counts from the settings.
    pub(super) fn variables(
        &mut self,
        file: &ast::File,
        settings: &Settings,
    ) -> (Vec<StateVar>, Vec<Control>) {
        let mut states = Vec::new();
        let mut controls = Vec::new();
        for item in &file.items {
            match &item.kind {
                ItemKind::Let(n, e) => {
                    let t = self.expr(e, DYNAMIC).map(LetValue::new);
                    self.declare(n, Name::Let(t));
                }
                ItemKind::State(n, d, b) => self.state_decl(n, d, *b, settings, &mut states),
                ItemKind::Control(n, d) => self.control_decl(n, d, settings, &mut controls),
                _ => {}
            }
        }
        (states, controls)
    }

    fn state_decl(
        &mut self,
        n: &Ident,
        d: &ast::StateDomain,
        modifier: Option<(Boundary, Span)>,
        settings: &Settings,
        states: &mut Vec<StateVar>,
    ) {
        let boundary = modifier.map_or(Boundary::Constrained, |(b, _)| b);
        let domain = match d {
            ast::StateDomain::Int(lo, hi) => {
                if let Some((b, at)) = modifier {
                    self.boundary_on_int(n, b, at);
                }
                self.int_range(n, lo, hi)
            }
            ast::StateDomain::Real(lo, hi) => {
                let idx = states.len();
                let points = settings.grid.get(&idx).copied().unwrap_or(DEFAULT_GRID);
                let periodic = boundary == Boundary::Periodic;
                self.interval(n, lo, hi, points, "grid points", periodic)
                    .map(|(lo, hi)| Domain::Real {
                        lo,
                        hi,
                        points,
                        boundary,
                    })
            }
        };
        let ty = match d {
            ast::StateDomain::Int(..) => Type::Int,
            ast::StateDomain::Real(..) => Type::Real,
        };
        if !self.names.contains_key(&n.name) {
            self.state_types.push(ty);
            let i = states.len();
            states.push(StateVar {
                name: n.name.clone(),
                domain: domain.unwrap_or(match ty {
                    Type::Int => Domain::Int { lo: 0, hi: 0 },
                    _ => Domain::Real {
                        lo: 0.0,
                        hi: 1.0,
                        points: 2,
                        boundary: Boundary::Constrained,
                    },
                }),
                span: n.span,
            });
            self.declare(n, Name::State(i));
        } else {
            self.declare(n, Name::State(0));
        }
    }

    /// H0041: a boundary modifier on an int range (an int variable's moves that leave its
    /// range are blocked; there is no grid to wrap or clamp).
    fn boundary_on_int(&mut self, n: &Ident, b: Boundary, at: Span) {
        let k = &n.name;
        let help = match b {
            Boundary::Periodic => format!(
                "remove it, and wrap the update itself: `{k} := if {k} == HI then LO else {k} + 1`"
            ),
            _ => format!("remove it, and saturate the update itself: `{k} := min({k} + 1, HI)`"),
        };
        self.err(
            Diagnostic::error(
                codes::BAD_BOUNDARY,
                format!(
                    "`{}` applies to a real state variable, and `{}` is an int range",
                    b.word(),
                    n.name
                ),
                at,
            )
            .with_label("only after `real in [LO, HI]`")
            .with_help(help),
        );
    }

    /// `int in LO..HI`: constant int ends, low end at most high end.
    fn int_range(&mut self, n: &Ident, lo: &ast::Expr, hi: &ast::Expr) -> Option<Domain> {
        let lo_v = self.const_int(lo, "the low end of an int range");
        let hi_v = self.const_int(hi, "the high end of an int range");
        match (lo_v, hi_v) {
            (Some(l), Some(h)) if l > h => {
                self.err(
                    Diagnostic::error(
                        codes::EMPTY_RANGE,
                        format!("the range {l}..{h} of `{}` is empty", n.name),
                        lo.span.to(hi.span),
                    )
                    .with_label("low end above high end")
                    .with_help("ranges are inclusive and written low..high"),
                );
                None
            }
            (Some(lo), Some(hi)) => Some(Domain::Int { lo, hi }),
            _ => None,
        }
    }

    fn control_decl(
        &mut self,
        n: &Ident,
        d: &ast::ControlDomain,
        settings: &Settings,
        controls: &mut Vec<Control>,
    ) {
        let idx = controls.len();
        let domain = match d {
            ast::ControlDomain::Real(lo, hi) => {
                let levels = settings.levels.get(&idx).copied().unwrap_or(DEFAULT_LEVELS);
                self.interval(n, lo, hi, levels, "levels", false)
                    .map(|(lo, hi)| ControlDomain::Real { lo, hi, levels })
            }
            ast::ControlDomain::Set(vs) => {
                let vals: Vec<Option<f64>> = vs.iter().map(|v| self.const_real(v)).collect();
                // A value given twice would be two choices of one control level. (A hash of
                // the values, not a scan of the earlier ones: a set may hold 10^5 of them.)
                let mut first_at: std::collections::HashMap<u64, usize> = Default::default();
                for (j, vj) in vals.iter().enumerate() {
                    let Some(v) = vj else { continue };
                    // 0.0 and -0.0 are one level.
                    let key = if *v == 0.0 { 0 } else { v.to_bits() };
                    let first = match first_at.entry(key) {
                        std::collections::hash_map::Entry::Occupied(e) => Some(*e.get()),
                        std::collections::hash_map::Entry::Vacant(e) => {
                            e.insert(j);
                            None
                        }
                    };
                    if let Some(i) = first {
                        self.err(
                            Diagnostic::error(
                                codes::DUPLICATE_DECL,
                                format!("the value {v} appears twice in the set of `{}`", n.name),
                                vs[j].span,
                            )
                            .with_label("given again here")
                            .with_secondary(vs[i].span, "first given here"),
                        );
                    }
                }
                let vals: Option<Vec<f64>> = vals.into_iter().collect();
                vals.map(ControlDomain::Set)
            }
        };
        if !self.names.contains_key(&n.name) {
            controls.push(Control {
                name: n.name.clone(),
                domain: domain.unwrap_or(ControlDomain::Set(vec![0.0])),
                span: n.span,
            });
            self.declare(n, Name::Control(idx));
        } else {
            self.declare(n, Name::Control(0));
        }
    }

    /// The discount, targets, starts and forbids, in declaration order.
    pub(super) fn globals(&mut self, file: &ast::File) -> Globals {
        let mut out = Globals {
            discount: Discount::None,
            discount_seen: None,
            targets: Vec::new(),
            target_seen: false,
            starts: Vec::new(),
            forbids: Vec::new(),
        };
        for item in &file.items {
            match &item.kind {
                ItemKind::Discount(e) | ItemKind::DiscountRate(e) => {
                    self.discount_decl(item, e, &mut out);
                }
                ItemKind::Target(g, t) => {
                    out.target_seen = true;
                    let guard = self.typed(g, GUARD, Type::Bool, "a target condition");
                    let terminal = t.as_ref().map(|t| self.term(t, GUARD));
                    if let (Some(guard), Some(terminal)) = (guard, lift(terminal)) {
                        out.targets.push(Target {
                            guard,
                            terminal,
                            span: item.span,
                        });
                    }
                }
                ItemKind::Start(g) => {
                    if let Some(guard) = self.typed(g, GUARD, Type::Bool, "a start condition") {
                        out.starts.push(Start {
                            mode: None,
                            guard,
                            span: item.span,
                        });
                    }
                }
                ItemKind::StartIn(m, g) => {
                    let mode = self.mode_ref(m);
                    let guard = match g {
                        Some(g) => self.typed(g, GUARD, Type::Bool, "a start condition"),
                        None => Some(lit(Value::Bool(true), m.span)),
                    };
                    if let (Some(mode), Some(guard)) = (mode, guard) {
                        out.starts.push(Start {
                            mode: Some(mode),
                            guard,
                            span: item.span,
                        });
                    }
                }
                ItemKind::Forbid(g) => {
                    if let Some(f) = self.typed(g, GUARD, Type::Bool, "a forbid condition") {
                        out.forbids.push(f);
                    }
                }
                _ => {}
            }
        }
        out
    }

    /// `discount FACTOR` (in (0, 1]) or `discount rate LAMBDA` (>= 0), at most once.
    fn discount_decl(&mut self, item: &ast::Item, e: &ast::Expr, g: &mut Globals) {
        if let Some(first) = g.discount_seen {
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_DECL,
                    "the discount is declared twice",
                    item.span,
                )
                .with_secondary(first, "first declared here"),
            );
            return;
        }
        g.discount_seen = Some(item.span);
        let rate = matches!(item.kind, ItemKind::DiscountRate(_));
        if let Some(v) = self.const_real(e) {
            if rate && v < 0.0 {
                self.err(
                    Diagnostic::error(
                        codes::DISCOUNT_RANGE,
                        format!("the discount rate {v} is negative"),
                        e.span,
                    )
                    .with_help("a rate lambda >= 0 discounts by exp(-lambda * t)"),
                );
            } else if !(rate || v > 0.0 && v <= 1.0) {
                self.err(
                    Diagnostic::error(
                        codes::DISCOUNT_RANGE,
                        format!("the discount factor {v} is outside (0, 1]"),
                        e.span,
                    )
                    .with_label("must be above 0 and at most 1")
                    .with_help("for a continuous-time rate write `discount rate LAMBDA`"),
                );
            } else {
                g.discount = if rate {
                    Discount::Rate(v)
                } else {
                    Discount::Factor(v)
                };
            }
        }
    }

    /// Warns about a model whose values may diverge: neither a discount nor a target.
    pub(super) fn divergence(&mut self, file: &ast::File, g: &Globals) {
        if g.discount == Discount::None && !g.target_seen && g.discount_seen.is_none() {
            self.err(
                Diagnostic::warning(
                    codes::MAY_DIVERGE,
                    "this model has neither a discount nor a target: its values may diverge",
                    file.system.span,
                )
                .with_label("in this system")
                .with_help(
                    "add `discount 0.95` (or `discount rate LAMBDA` for flows) or a `target`",
                ),
            );
        }
    }

    /// Warns about a model in which nothing costs or rewards anything: no action, running,
    /// jump or switch cost and no target term, or each of them the constant 0. Every value
    /// is then 0 whatever is chosen, which is seldom what was meant (a forgotten `cost`).
    pub(super) fn worthless(&mut self, file: &ast::File, model: &Model) {
        let zero = |e: &Option<TExpr>| match e.as_ref().map(|e| &e.kind) {
            None => true,
            Some(TExprKind::Int(0)) => true,
            Some(TExprKind::Real(v)) => *v == 0.0,
            _ => false,
        };
        let modes_free = model.modes.iter().all(|m| {
            zero(&m.running)
                && m.actions.iter().all(|a| zero(&a.cost))
                && m.jumps.iter().chain(&m.switches).all(|j| zero(&j.cost))
        });
        if modes_free && model.targets.iter().all(|t| zero(&t.terminal)) {
            let (word, example) = match model.sense {
                Sense::Minimize => ("cost", "`cost 1` on each action, or `target GUARD cost 1`"),
                Sense::Maximize => ("reward", "`target GUARD reward 1`"),
            };
            self.err(
                Diagnostic::warning(
                    codes::NOTHING_COUNTS,
                    format!(
                        "nothing in this model has a {word}: every value is 0 whatever is chosen"
                    ),
                    file.system.span,
                )
                .with_label("in this system")
                .with_help(format!(
                    "give the steps or the targets a {word}, e.g. {example}"
                )),
            );
        }
    }

    /// A constant's value: its `--set` override, if any (the declared expression is still
    /// checked), else its expression.
    fn const_value(&mut self, n: &Ident, e: &ast::Expr) -> Option<Value> {
        let position = self
            .overrides
            .iter()
            .position(|o| o.target == OverrideTarget::Const && o.name == n.name);
        if let Some(i) = position {
            self.used_overrides[i] = true;
            let text = self.overrides[i].value.trim().to_string();
            let parsed = parse_literal(&text);
            // The declared expression is still checked, so its errors are not hidden.
            let declared = self.constant(e);
            return match (parsed, declared) {
                (Some(v), Some(d))
                    if v.ty() != d.ty() && !(v.ty() == Type::Int && d.ty() == Type::Real) =>
                {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_OVERRIDE,
                            format!(
                                "`--set {}={text}` gives {}, but `{}` is {}",
                                n.name,
                                with_article(v.ty()),
                                n.name,
                                with_article(d.ty())
                            ),
                            n.span,
                        )
                        .with_label("declared here"),
                    );
                    None
                }
                (Some(Value::Int(v)), Some(Value::Real(_))) => Some(Value::Real(v as f64)),
                (Some(v), _) => Some(v),
                (None, _) => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_OVERRIDE,
                            format!("`--set {}={text}`: `{text}` is not a number", n.name),
                            n.span,
                        )
                        .with_label("the constant overridden")
                        .with_help("write `--set NAME=VALUE` with a number, e.g. `--set N=30`"),
                    );
                    None
                }
            };
        }
        self.constant(e)
    }

    /// `[LO, HI]` of a real state or control: constant ends, low end below high end, and a
    /// width `HI - LO` and a step `(HI - LO) / (points - 1)` between its `points` grid points
    /// (or control levels, `what`) that are finite normal numbers, the step large enough that
    /// neighbouring points differ (else H0020: the discretization would compute with
    /// infinities or with points that coincide).
    pub(super) fn interval(
        &mut self,
        n: &Ident,
        lo: &ast::Expr,
        hi: &ast::Expr,
        points: u64,
        what: &str,
        periodic: bool,
    ) -> Option<(f64, f64)> {
        let l = self.const_real(lo);
        let h = self.const_real(hi);
        let (l, h) = (l?, h?);
        if l >= h {
            self.err(
                Diagnostic::error(
                    codes::EMPTY_RANGE,
                    format!("the interval [{l}, {h}] of `{}` is empty", n.name),
                    lo.span.to(hi.span),
                )
                .with_label("the low end must be below the high end"),
            );
            return None;
        }
        let width = h - l;
        // A periodic axis has as many cells as points (its last cell ends at `lo` again).
        let cells = if periodic {
            points.max(2)
        } else {
            points.max(2) - 1
        };
        let step = width / cells as f64;
        let scale = l.abs().max(h.abs());
        if !width.is_finite() {
            self.err(
                Diagnostic::error(
                    codes::EMPTY_RANGE,
                    format!(
                        "the interval [{}, {}] of `{}` is too wide: its width overflows to infinity",
                        short(l),
                        short(h),
                        n.name
                    ),
                    lo.span.to(hi.span),
                )
                .with_label("the width HI - LO is not a finite number")
                .with_help(format!(
                    "keep the width below {:e}; rescale the variable if it must span more",
                    f64::MAX
                )),
            );
            return None;
        }
        if !step.is_normal() || step <= 4.0 * f64::EPSILON * scale {
            self.err(
                Diagnostic::error(
                    codes::EMPTY_RANGE,
                    format!(
                        "the interval [{}, {}] of `{}` is too narrow for its {points} {what}: their step {step:e} cannot be told apart from zero at this scale",
                        short(l),
                        short(h),
                        n.name
                    ),
                    lo.span.to(hi.span),
                )
                .with_label(if periodic {
                    "the step (HI - LO) / points underflows"
                } else {
                    "the step (HI - LO) / (points - 1) underflows"
                })
                .with_help(format!(
                    "widen the interval, use fewer {what}, or rescale the variable (the step must be at least {:e} and at least 4 ulps of the ends)",
                    f64::MIN_POSITIVE
                )),
            );
            return None;
        }
        Some((l, h))
    }
}

/// A real as a message quotes it: plain when short, in exponent form when very large or small.
fn short(v: f64) -> String {
    if v == 0.0 || (1e-4..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}
