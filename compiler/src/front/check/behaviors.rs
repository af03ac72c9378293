//! Behaviors: `repeat ACTION until COND` and `hold CONTROL = LAW [in MODE] until COND`, each
//! with an optional initiation condition.
//!
//! Input: the `behavior` items and the checked modes (for the actions a behavior may repeat).
//! Output: the model's [`Behavior`]s, in declaration order. Invariants: behavior names are
//! unique (a second one is reported and skipped); a repeated action exists in some mode; a
//! `hold`'s controls and laws are `laws`'s; only an `until` condition may use `blocked`,
//! `jumped`, `steps`, `time` and `in MODE` (a law may read `time`).

use super::Checker;
use super::expr::lift;
use super::names::{CONDITION, GUARD, closest};
use crate::ast::{self, Ident, ItemKind};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;

impl Checker<'_> {
    /// Checks every behavior, in declaration order.
    pub(super) fn behaviors(&mut self, file: &ast::File, modes: &[Mode]) -> Vec<Behavior> {
        let mut behaviors = Vec::new();
        let mut behavior_names: Vec<(String, Span)> = Vec::new();
        for item in &file.items {
            if let ItemKind::Behavior(b) = &item.kind {
                if let Some((_, first)) = behavior_names.iter().find(|(n, _)| *n == b.name.name) {
                    let first = *first;
                    self.err(
                        Diagnostic::error(
                            codes::DUPLICATE_NAME,
                            format!("behavior `{}` is declared twice", b.name.name),
                            b.name.span,
                        )
                        .with_secondary(first, "first declared here"),
                    );
                    continue;
                }
                behavior_names.push((b.name.name.clone(), b.name.span));
                if let Some(beh) = self.behavior(b, item.span, modes) {
                    behaviors.push(beh);
                }
            }
        }
        behaviors
    }

    /// One behavior: its initiation condition and body.
    fn behavior(&mut self, b: &ast::Behavior, span: Span, modes: &[Mode]) -> Option<Behavior> {
        let guard = b
            .guard
            .as_ref()
            .map(|g| self.typed(g, GUARD, Type::Bool, "an initiation condition"));
        let body = match &b.body {
            ast::BehaviorBody::Repeat { action, until } => self.repeat(b, action, until, modes)?,
            ast::BehaviorBody::Hold {
                controls,
                law,
                mode,
                until,
            } => self.hold(b, controls, law, mode.as_ref(), until)?,
        };
        Some(Behavior {
            name: b.name.name.clone(),
            guard: lift(guard)?,
            body,
            span,
        })
    }

    /// `repeat ACTION until COND`: the action exists in some mode.
    fn repeat(
        &mut self,
        b: &ast::Behavior,
        action: &Ident,
        until: &ast::Expr,
        modes: &[Mode],
    ) -> Option<BehaviorBody> {
        let until = self.typed(until, CONDITION, Type::Bool, "a termination condition");
        if !modes
            .iter()
            .any(|m| m.actions.iter().any(|a| a.name == action.name))
        {
            let all: Vec<&str> = modes
                .iter()
                .flat_map(|m| m.actions.iter().map(|a| a.name.as_str()))
                .collect();
            let mut d = Diagnostic::error(
                codes::BAD_BEHAVIOR,
                format!(
                    "behavior `{}` repeats `{}`, which is not an action",
                    b.name.name, action.name
                ),
                action.span,
            )
            .with_label("no action has this name");
            d = match closest(&action.name, all.iter().copied()) {
                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                None if all.is_empty() => d.with_note("the model declares no `action`"),
                None => d.with_note(format!("the actions are: {}", all.join(", "))),
            };
            self.err(d);
            return None;
        }
        Some(BehaviorBody::Repeat {
            action: action.name.clone(),
            until: until?,
        })
    }

    /// `hold CONTROLS = LAW [in MODE] until COND`: controls, a law (`laws`), a mode.
    fn hold(
        &mut self,
        b: &ast::Behavior,
        controls: &[Ident],
        law: &ast::Law,
        mode: Option<&Ident>,
        until: &ast::Expr,
    ) -> Option<BehaviorBody> {
        let m = match mode {
            Some(m) => self.mode_ref(m).map(Some),
            None => Some(None),
        };
        let until = self.typed(until, CONDITION, Type::Bool, "a termination condition");
        let body = self.hold_body(&b.name.name, controls, law, m.flatten(), until);
        body.filter(|_| m.is_some())
    }
}
