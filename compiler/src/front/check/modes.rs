//! Modes: the mode names, and each mode's invariant, flow, running cost, actions, jumps and
//! switches, with the branches and resets of their moves.
//!
//! Input: the `mode` blocks (or the top-level mode items of the implicit mode `main`) and the
//! declared state variables. Output: one [`Mode`] per mode, in declaration order, and the
//! mode names every `MODE` reference resolves against. Invariants: all mode names are known
//! before any mode is checked, so jumps may point forward; a mode has at most one invariant,
//! flow and running cost; an action with an error keeps its name (with no branches), so a
//! behavior repeating it does not report it missing; branch probabilities that are constants
//! are in [0, 1] and sum to 1.

use super::Checker;
use super::expr::{lift, lit, to_real};
use super::names::{DYNAMIC, GUARD, Name};
use crate::ast::{self, Ident, ItemKind, ModeItemKind};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;
use std::collections::HashMap;

/// The file's modes: the `mode` blocks, and the mode items written at top level.
pub(super) struct ModeLayout<'f> {
    explicit: Vec<(&'f Ident, &'f Vec<ast::ModeItem>)>,
    top: Vec<&'f ast::ModeItem>,
}

/// The items a mode has at most once (`invariant`, `flow`, `cost`), with where each is first.
struct Once<'m> {
    mode: &'m str,
    seen: HashMap<&'static str, Span>,
}

impl Checker<'_> {
    /// Collects the modes and declares their names (`main` when there are no `mode` blocks);
    /// reports top-level mode items beside `mode` blocks and modes declared twice.
    pub(super) fn mode_names<'f>(&mut self, file: &'f ast::File) -> ModeLayout<'f> {
        let explicit: Vec<(&Ident, &Vec<ast::ModeItem>)> = file
            .items
            .iter()
            .filter_map(|i| match &i.kind {
                ItemKind::Mode(n, items) => Some((n, items)),
                _ => None,
            })
            .collect();
        let top: Vec<&ast::ModeItem> = file
            .items
            .iter()
            .filter_map(|i| match &i.kind {
                ItemKind::ModeItem(mi) => Some(mi),
                _ => None,
            })
            .collect();
        if !explicit.is_empty() {
            for mi in &top {
                self.err(
                    Diagnostic::error(
                        codes::MISPLACED,
                        "this declaration belongs inside a `mode` block",
                        mi.span,
                    )
                    .with_label("written at top level")
                    .with_help(
                        "a model with `mode` blocks has no implicit mode; move it into one of them",
                    ),
                );
            }
        }
        if explicit.is_empty() {
            self.mode_names.push(("main".to_string(), file.system.span));
        }
        for (n, _) in &explicit {
            if let Some((_, first)) = self.mode_names.iter().find(|(m, _)| *m == n.name) {
                let first = *first;
                self.err(
                    Diagnostic::error(
                        codes::DUPLICATE_NAME,
                        format!("mode `{}` is declared twice", n.name),
                        n.span,
                    )
                    .with_secondary(first, "first declared here"),
                );
            }
            self.mode_names.push((n.name.clone(), n.span));
        }
        ModeLayout { explicit, top }
    }

    /// Checks every mode, in declaration order.
    pub(super) fn modes(
        &mut self,
        file: &ast::File,
        layout: &ModeLayout<'_>,
        states: &[StateVar],
    ) -> Vec<Mode> {
        let mut modes = Vec::new();
        if layout.explicit.is_empty() {
            modes.push(self.mode("main", file.system.span, &layout.top, states));
        } else {
            for (n, items) in &layout.explicit {
                let refs: Vec<&ast::ModeItem> = items.iter().collect();
                modes.push(self.mode(&n.name, n.span, &refs, states));
            }
        }
        modes
    }

    /// True the first time a mode has `what`; reports a second one.
    fn once(&mut self, once: &mut Once<'_>, what: &'static str, at: Span) -> bool {
        if let Some(first) = once.seen.get(what) {
            let name = once.mode;
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_DECL,
                    format!("mode `{name}` has a second `{what}`"),
                    at,
                )
                .with_secondary(*first, "the first one")
                .with_help(format!("a mode has at most one `{what}`; combine them")),
            );
            return false;
        }
        once.seen.insert(what, at);
        true
    }

    /// Checks one mode's items.
    fn mode(
        &mut self,
        name: &str,
        span: Span,
        items: &[&ast::ModeItem],
        states: &[StateVar],
    ) -> Mode {
        let mut mode = Mode {
            name: name.to_string(),
            invariant: None,
            flow: Vec::new(),
            running: None,
            actions: Vec::new(),
            jumps: Vec::new(),
            switches: Vec::new(),
            span,
        };
        let mut once = Once {
            mode: name,
            seen: HashMap::new(),
        };
        for item in items {
            match &item.kind {
                ModeItemKind::Invariant(g) => {
                    if self.once(&mut once, "invariant", item.span) {
                        mode.invariant = self.typed(g, GUARD, Type::Bool, "an invariant");
                    }
                }
                ModeItemKind::Flow(odes) => {
                    if self.once(&mut once, "flow", item.span) {
                        self.flow(odes, states, &mut mode.flow);
                    }
                }
                ModeItemKind::Running(t) => {
                    if self.once(&mut once, "cost", item.span) {
                        mode.running = self.term(t, DYNAMIC);
                    }
                }
                ModeItemKind::Action(a) => self.action(a, item.span, name, &mut mode),
                ModeItemKind::Jump(j) => self.jump(j, item.span, false, name, &mut mode),
                ModeItemKind::Switch(j) => self.jump(j, item.span, true, name, &mut mode),
            }
        }
        mode
    }

    /// `flow { x' = E; ... }`: one derivative of a real state variable each.
    fn flow(
        &mut self,
        odes: &[(Ident, ast::Expr)],
        states: &[StateVar],
        flow: &mut Vec<(usize, TExpr)>,
    ) {
        for (v, e) in odes {
            let rhs = self.typed(e, DYNAMIC, Type::Real, "a derivative");
            let var = match self.names.get(&v.name) {
                Some((Name::State(i), _))
                    if states
                        .get(*i)
                        .is_some_and(|s| matches!(s.domain, Domain::Real { .. })) =>
                {
                    Some(*i)
                }
                Some((Name::State(_), _)) => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_FLOW,
                            format!(
                                "`{}` is an int state variable; flows apply to real state only",
                                v.name
                            ),
                            v.span,
                        )
                        .with_label("declared `int`")
                        .with_help(
                            "declare it `real in [LO, HI]`, or change it with discrete `action`s",
                        ),
                    );
                    None
                }
                Some(_) => {
                    self.err(
                        Diagnostic::error(
                            codes::BAD_FLOW,
                            format!(
                                "`{}` is not a state variable, so it has no derivative",
                                v.name
                            ),
                            v.span,
                        )
                        .with_label("not a state variable"),
                    );
                    None
                }
                None => {
                    self.name(&v.name, v.span, GUARD);
                    None
                }
            };
            if let Some(var) = var {
                if flow.iter().any(|(x, _)| *x == var) {
                    self.err(Diagnostic::error(
                        codes::BAD_FLOW,
                        format!("`{}'` is given twice in this flow", v.name),
                        v.span,
                    ));
                } else if let Some(rhs) = rhs {
                    flow.push((var, rhs));
                }
            }
        }
    }

    /// `action NAME [when G] { BRANCHES } [cost E]` of mode `name`.
    fn action(&mut self, a: &ast::Action, span: Span, name: &str, mode: &mut Mode) {
        if let Some(first) = mode.actions.iter().find(|x| x.name == a.name.name) {
            let first = first.span;
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_NAME,
                    format!(
                        "action `{}` is declared twice in mode `{name}`",
                        a.name.name
                    ),
                    a.name.span,
                )
                .with_secondary(first, "first declared here"),
            );
            return;
        }
        let guard = a
            .guard
            .as_ref()
            .map(|g| self.typed(g, GUARD, Type::Bool, "a guard"));
        let cost = a.term.as_ref().map(|t| self.term(t, GUARD));
        let branches = self.branches(&a.branches, span, false);
        if let (Some(guard), Some(cost), Some(branches)) = (lift(guard), lift(cost), branches) {
            mode.actions.push(Action {
                name: a.name.name.clone(),
                guard,
                branches,
                cost,
                span,
            });
        } else {
            // Keep the name so that behaviors repeating it do not report it missing.
            mode.actions.push(Action {
                name: a.name.name.clone(),
                guard: None,
                branches: Vec::new(),
                cost: None,
                span,
            });
        }
    }

    /// `jump`/`switch [NAME] [when G] -> MODE { RESETS } [cost E]` of mode `name`.
    fn jump(&mut self, j: &ast::Jump, span: Span, is_switch: bool, name: &str, mode: &mut Mode) {
        let target = self.mode_ref(&j.target);
        let guard = j
            .guard
            .as_ref()
            .map(|g| self.typed(g, GUARD, Type::Bool, "a guard"));
        let cost = j.term.as_ref().map(|t| self.term(t, GUARD));
        let resets = self.resets(&j.resets, span, is_switch);
        let default_name = format!("to_{}", j.target.name);
        let jname = j.name.as_ref().map_or(default_name, |n| n.name.clone());
        let list = if is_switch {
            &mode.switches
        } else {
            &mode.jumps
        };
        if let Some(first) = list.iter().find(|x| x.name == jname) {
            let first = first.span;
            let what = if is_switch { "switch" } else { "jump" };
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_NAME,
                    format!("two {what}es of mode `{name}` are named `{jname}`"),
                    span,
                )
                .with_secondary(first, "the first one")
                .with_help(format!("name them: `{what} NAME when ...`")),
            );
            return;
        }
        if let (Some(target), Some(guard), Some(cost), Some(resets)) =
            (target, lift(guard), lift(cost), resets)
        {
            let jump = Jump {
                name: jname,
                guard,
                target,
                resets,
                cost,
                span,
            };
            if is_switch {
                mode.switches.push(jump);
            } else {
                mode.jumps.push(jump);
            }
        }
    }

    /// The resets of a jump or switch: one branch without a probability (destination sets
    /// only in a switch).
    fn resets(
        &mut self,
        branches: &[ast::Branch],
        span: Span,
        allow_sets: bool,
    ) -> Option<Vec<(usize, Update)>> {
        if branches.len() > 1 || branches.iter().any(|b| b.probability.is_some()) {
            let at = branches.first().map_or(span, |b| b.span);
            self.err(
                Diagnostic::error(
                    codes::BAD_RESET,
                    "resets of a jump or switch cannot have probabilities",
                    at,
                )
                .with_label("probabilistic branch")
                .with_help("jumps are deterministic: write `{ x := E; y := F }`"),
            );
            return None;
        }
        let mut b = self.branches(branches, span, allow_sets)?;
        Some(b.pop().map(|b| b.updates).unwrap_or_default())
    }

    /// The branches of a move; `None` when any has an error.
    fn branches(
        &mut self,
        branches: &[ast::Branch],
        span: Span,
        allow_sets: bool,
    ) -> Option<Vec<Branch>> {
        let mut out = Vec::new();
        let mut ok = true;
        let many = branches.len() > 1;
        let mut constant_sum = Some(0.0);
        for b in branches {
            let probability = self.probability(b, many, &mut ok, &mut constant_sum);
            let mut updates: Vec<(usize, Update)> = Vec::new();
            for u in &b.updates {
                if !self.update(u, allow_sets, &mut updates) {
                    ok = false;
                }
            }
            if let Some(probability) = probability {
                out.push(Branch {
                    probability,
                    updates,
                    span: b.span,
                });
            }
        }
        if let Some(sum) = constant_sum
            && many
            && ok
            && (sum - 1.0).abs() > 1e-9
        {
            let all = branches
                .first()
                .map_or(span, |b| b.span)
                .to(branches.last().map_or(span, |b| b.span));
            self.err(
                Diagnostic::error(
                    codes::PROBABILITY_SUM,
                    format!("the probabilities sum to {sum}, not 1"),
                    all,
                )
                .with_label("these branches")
                .with_help("make the branch probabilities add up to 1"),
            );
            ok = false;
        }
        // `{ }` is a move that changes nothing: one branch that stays put.
        if ok && out.is_empty() {
            out.push(Branch {
                probability: lit(Value::Real(1.0), span),
                updates: Vec::new(),
                span,
            });
        }
        ok.then_some(out)
    }

    /// A branch's probability (1 for the only branch without one); notes whether it is a
    /// constant in [0, 1] and adds it to the constant sum.
    fn probability(
        &mut self,
        b: &ast::Branch,
        many: bool,
        ok: &mut bool,
        constant_sum: &mut Option<f64>,
    ) -> Option<TExpr> {
        match &b.probability {
            Some(p) => {
                let t = self.typed(p, GUARD, Type::Real, "a probability");
                if let Some(t) = &t {
                    match t.constant() {
                        Some(v) => {
                            let v = v.as_f64();
                            if !(0.0..=1.0).contains(&v) {
                                self.err(
                                    Diagnostic::error(
                                        codes::PROBABILITY_RANGE,
                                        format!("the probability {v} is outside [0, 1]"),
                                        p.span,
                                    )
                                    .with_label("not a probability"),
                                );
                                *ok = false;
                            }
                            *constant_sum = constant_sum.map(|s| s + v);
                        }
                        None => {
                            *constant_sum = None;
                        }
                    }
                }
                t
            }
            None if many => {
                self.err(
                    Diagnostic::error(
                        codes::PROBABILITY_SUM,
                        "this branch has no probability",
                        b.span,
                    )
                    .with_label("write `P: ` before its updates")
                    .with_help(
                        "every branch of a probabilistic move says its probability: \
                         `{ 0.8: x := x + 1 | 0.2: y := y + 1 }`",
                    ),
                );
                *ok = false;
                None
            }
            None => Some(lit(Value::Real(1.0), b.span)),
        }
    }

    /// One `x := VALUE` of a branch, added to `updates`; false when it has an error.
    fn update(
        &mut self,
        u: &ast::Update,
        allow_sets: bool,
        updates: &mut Vec<(usize, Update)>,
    ) -> bool {
        let Some(var) = self.state_var(&u.target, "it cannot be assigned") else {
            return false;
        };
        if updates.iter().any(|(v, _)| *v == var) {
            self.err(
                Diagnostic::error(
                    codes::BAD_UPDATE,
                    format!("`{}` is assigned twice in one branch", u.target.name),
                    u.span,
                )
                .with_help("updates happen at once from the old state; assign each variable once"),
            );
            return false;
        }
        let ty = self.state_types[var];
        let value = match &u.value {
            ast::UpdateValue::Expr(e) => self.update_expr(e, ty, &u.target).map(Update::Expr),
            ast::UpdateValue::Any(..) | ast::UpdateValue::OneOf(_) if !allow_sets => None,
            ast::UpdateValue::Any(a, c) => {
                let x = self.update_expr(a, ty, &u.target);
                let y = self.update_expr(c, ty, &u.target);
                match (x, y) {
                    (Some(x), Some(y)) => Some(Update::Any(x, y)),
                    _ => None,
                }
            }
            ast::UpdateValue::OneOf(vs) => {
                let vs: Vec<Option<TExpr>> = vs
                    .iter()
                    .map(|v| self.update_expr(v, ty, &u.target))
                    .collect();
                vs.into_iter()
                    .collect::<Option<Vec<_>>>()
                    .map(Update::OneOf)
            }
        };
        if !allow_sets
            && matches!(
                u.value,
                ast::UpdateValue::Any(..) | ast::UpdateValue::OneOf(_)
            )
        {
            self.err(
                Diagnostic::error(
                    codes::BAD_RESET,
                    "a destination set is only allowed in a `switch` reset",
                    u.span,
                )
                .with_label("the controller picks from a set only when it switches")
                .with_help("write a single value: `x := EXPR`"),
            );
        }
        match value {
            Some(v) => {
                updates.push((var, v));
                true
            }
            None => false,
        }
    }

    /// A value assigned to a variable of type `ty` (an int is promoted for a real).
    fn update_expr(&mut self, e: &ast::Expr, ty: Type, target: &Ident) -> Option<TExpr> {
        let t = self.expr(e, GUARD)?;
        match (ty, t.ty) {
            (Type::Int, Type::Int) | (Type::Real, Type::Real) => Some(t),
            (Type::Real, Type::Int) => Some(to_real(t)),
            (Type::Int, Type::Real) => {
                self.err(
                    Diagnostic::error(
                        codes::INT_UPDATE,
                        format!("`{}` is an int, but this value is real", target.name),
                        t.span,
                    )
                    .with_label("real-valued")
                    .with_help("round it: `floor(...)`, `round(...)` or `ceil(...)` give an int"),
                );
                None
            }
            _ => self.mismatch(
                t.span,
                &format!("a value for `{}`", target.name),
                &t,
                "assign a number",
            ),
        }
    }
}
