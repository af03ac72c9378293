//! Names and scopes: the one namespace of constants, lets, state variables and controls, the
//! scopes that say which of them an expression may use, and did-you-mean suggestions.
//!
//! Input: identifiers as written in the AST. Output: what each one means (a [`Name`], a typed
//! expression, a mode or state index) or a diagnostic, with a suggestion when a declared name is
//! close. Invariants: a name is declared once (a second declaration is reported and ignored);
//! a poisoned name (a declaration with an error) resolves to nothing without a second
//! diagnostic, so every error is reported once, at its cause.

use super::Checker;
use super::expr::{is_constant_free, lit};
use crate::ast::Ident;
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;

/// What a declared name stands for.
#[derive(Clone, Debug)]
pub(super) enum Name {
    /// A declaration with an error: uses of it report nothing more.
    Poisoned,
    Const(Value),
    Let(Option<LetValue>),
    State(usize),
    Control(usize),
}

/// A `let`'s value: its typed expression and what it reads, found once where it is declared,
/// so that a use costs the same however large the value is.
#[derive(Clone, Debug)]
pub(super) struct LetValue {
    expr: TExpr,
    constant_free: bool,
    uses_control: bool,
}

impl LetValue {
    pub(super) fn new(expr: TExpr) -> Self {
        LetValue {
            constant_free: is_constant_free(&expr),
            uses_control: expr.uses_control(),
            expr,
        }
    }
}

/// What an expression may refer to, and how to name it in a message.
#[derive(Clone, Copy)]
pub(super) struct Scope {
    pub(super) state: bool,
    pub(super) control: bool,
    pub(super) condition: bool,
    pub(super) what: &'static str,
}

pub(super) const CONST: Scope = Scope {
    state: false,
    control: false,
    condition: false,
    what: "a constant expression",
};
pub(super) const GUARD: Scope = Scope {
    state: true,
    control: false,
    condition: false,
    what: "a guard",
};
pub(super) const DYNAMIC: Scope = Scope {
    state: true,
    control: true,
    condition: false,
    what: "an expression over the state and controls",
};
pub(super) const CONDITION: Scope = Scope {
    state: true,
    control: false,
    condition: true,
    what: "a behavior condition",
};

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The candidate closest to `name` by edit distance, when close enough to be a typo.
pub(crate) fn closest<'a>(
    name: &str,
    candidates: impl Iterator<Item = &'a str>,
) -> Option<&'a str> {
    // Ties go to the longer common prefix (`stat` is `state` rather than `start`).
    let prefix = |c: &str| {
        name.chars()
            .zip(c.chars())
            .take_while(|(a, b)| a == b)
            .count()
    };
    candidates
        .map(|c| (edit_distance(name, c), std::cmp::Reverse(prefix(c)), c))
        .filter(|(d, _, c)| *d <= (name.len().max(c.len()) / 3).max(1))
        .min()
        .map(|(_, _, c)| c)
}

impl Checker<'_> {
    /// Declares a name, or reports that it is declared already.
    pub(super) fn declare(&mut self, id: &Ident, name: Name) {
        if let Some((_, first)) = self.names.get(&id.name) {
            let first = *first;
            self.err(
                Diagnostic::error(
                    codes::DUPLICATE_NAME,
                    format!("`{}` is declared twice", id.name),
                    id.span,
                )
                .with_label("declared again here")
                .with_secondary(first, "first declared here")
                .with_help(
                    "constants, lets, state variables and controls share one namespace; rename one",
                ),
            );
            return;
        }
        self.names.insert(id.name.clone(), (name, id.span));
    }

    /// Resolves a name used in an expression of `scope`.
    pub(super) fn name(&mut self, n: &str, span: Span, scope: Scope) -> Option<TExpr> {
        let Some((name, _)) = self.names.get(n).cloned() else {
            self.unknown_name(n, span, scope);
            return None;
        };
        match name {
            Name::Poisoned => None,
            Name::Const(v) => Some(lit(v, span)),
            Name::Let(None) => None,
            Name::Let(Some(e)) => self.let_use(n, e, span, scope),
            Name::State(i) => self.state_use(n, i, span, scope),
            Name::Control(i) => self.control_use(n, i, span, scope),
        }
    }

    /// Reports a name that is not declared (yet): a later variable used by a constant, or a
    /// name that is nowhere, with the closest declared name.
    fn unknown_name(&mut self, n: &str, span: Span, scope: Scope) {
        if let Some(kind) = self.later.get(n) {
            self.err(
                Diagnostic::error(
                    codes::NOT_CONSTANT,
                    format!("`{n}` is a {kind}, which {} cannot use", scope.what),
                    span,
                )
                .with_label("not a constant")
                .with_help(
                    "constants are evaluated before the model's variables; \
                     use a `let` for expressions over the state",
                ),
            );
            return;
        }
        let suggestion = closest(n, self.names.keys().map(String::as_str)).map(str::to_string);
        let mut d = Diagnostic::error(codes::UNKNOWN_NAME, format!("unknown name `{n}`"), span)
            .with_label("not declared");
        if let Some(s) = suggestion {
            d = d.with_help(format!("did you mean `{s}`?"));
        } else {
            d = d.with_help("declare it with `const`, `let`, `state` or `control` before its use");
        }
        self.err(d);
    }

    /// A use of a `let`: its value, if the scope may use what it depends on. The value is
    /// shared, not copied: the use is a new node for its span whose operands are the value's
    /// own (an O(1) copy), so lets built on each other stay as large as their text.
    fn let_use(&mut self, n: &str, v: LetValue, span: Span, scope: Scope) -> Option<TExpr> {
        if !scope.state && !v.constant_free {
            self.err(
                Diagnostic::error(
                    codes::NOT_CONSTANT,
                    format!(
                        "`{n}` depends on the state, but {} is needed here",
                        scope.what
                    ),
                    span,
                )
                .with_help("use a `const` here"),
            );
            return None;
        }
        if !scope.control && v.uses_control {
            self.err(
                Diagnostic::error(
                    codes::TYPE_MISMATCH,
                    format!(
                        "`{n}` uses a control, which is not available in {}",
                        scope.what
                    ),
                    span,
                )
                .with_help("controls may appear in flows and running costs only"),
            );
            return None;
        }
        let mut e = v.expr;
        e.span = span;
        Some(e)
    }

    /// A use of state variable `i`, if the scope may read the state.
    fn state_use(&mut self, n: &str, i: usize, span: Span, scope: Scope) -> Option<TExpr> {
        if !scope.state {
            self.err(
                Diagnostic::error(
                    codes::NOT_CONSTANT,
                    format!("state variable `{n}` cannot be used in {}", scope.what),
                    span,
                )
                .with_label("not a constant")
                .with_help("use a `const` here"),
            );
            return None;
        }
        let ty = self.state_types.get(i).copied().unwrap_or(Type::Real);
        Some(TExpr {
            kind: TExprKind::State(i),
            ty,
            span,
        })
    }

    /// A use of control `i`, if the scope may read the controls.
    fn control_use(&mut self, n: &str, i: usize, span: Span, scope: Scope) -> Option<TExpr> {
        if !scope.control {
            self.err(
                Diagnostic::error(
                    codes::TYPE_MISMATCH,
                    format!("control `{n}` cannot be used in {}", scope.what),
                    span,
                )
                .with_label("controls are not available here")
                .with_help("controls may appear in flows and running costs only"),
            );
            return None;
        }
        Some(TExpr {
            kind: TExprKind::Control(i),
            ty: Type::Real,
            span,
        })
    }

    /// The index of a mode named in a jump, a switch, `start in`, `hold ... in` or `in MODE`.
    pub(super) fn mode_ref(&mut self, m: &Ident) -> Option<usize> {
        if let Some(i) = self.mode_names.iter().position(|(n, _)| *n == m.name) {
            return Some(i);
        }
        let s =
            closest(&m.name, self.mode_names.iter().map(|(n, _)| n.as_str())).map(str::to_string);
        let mut d = Diagnostic::error(
            codes::UNKNOWN_MODE,
            format!("unknown mode `{}`", m.name),
            m.span,
        )
        .with_label("no mode has this name");
        if let Some(s) = s {
            d = d.with_help(format!("did you mean `{s}`?"));
        } else {
            let all: Vec<&str> = self.mode_names.iter().map(|(n, _)| n.as_str()).collect();
            d = d.with_note(format!("the modes are: {}", all.join(", ")));
        }
        self.err(d);
        None
    }

    /// The index of the state variable assigned or given a derivative; `what` says why it must
    /// be one.
    pub(super) fn state_var(&mut self, id: &Ident, what: &str) -> Option<usize> {
        match self.names.get(&id.name) {
            Some((Name::State(i), _)) => Some(*i),
            Some(_) => {
                self.err(
                    Diagnostic::error(
                        codes::BAD_UPDATE,
                        format!("`{}` is not a state variable, so {what}", id.name),
                        id.span,
                    )
                    .with_label("not a state variable"),
                );
                None
            }
            None => {
                self.name(&id.name, id.span, GUARD);
                None
            }
        }
    }
}
