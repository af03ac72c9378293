//! Command-line overrides: `--set` of a constant, `--grid`/`--control` of a real axis, and the
//! scalar `solve` settings (`--solve-dt`, `--scheme`, `--solve-max-steps`).
//!
//! Input: the [`Override`]s as the command line wrote them (unparsed text). Output: each value
//! in place of the file's (or where the file has none), or a diagnostic. Invariants: an
//! override is checked by the same code as the value it replaces, so it gets the same
//! diagnostic codes; a constant's override is applied where the constant is declared (the
//! declared expression is still checked), a setting's after the file's `solve` block, so the
//! override wins; an override has no source span, so its diagnostics point at the system name
//! ("in this model") and quote the flag as written, like `--set` of an unknown constant.

use super::Checker;
use super::names::closest;
use super::settings::{SOLVE_SETTINGS, Settings, WORD_SETTINGS};
use crate::ast::{self, ExprKind, Ident};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::Value;
use crate::span::Span;

/// What an [`Override`] replaces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverrideTarget {
    /// A constant, `const NAME = ...` (`--set NAME=VALUE`).
    Const,
    /// The grid points of a real state variable, `grid NAME: N` (`--grid NAME=N`).
    Grid,
    /// The levels of a real control, `control NAME: N` (`--control NAME=N`).
    Control,
    /// A scalar `solve` setting, `NAME VALUE`: `dt` (`--solve-dt`), `scheme` (`--scheme`),
    /// `max_steps` (`--solve-max-steps`); also `method`, `tolerance`, `max_iterations` and
    /// `use`, which `hybridc run` sets with flags of its own.
    Solve,
}

/// A command-line override of a value of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// What it replaces.
    pub target: OverrideTarget,
    /// The constant, the axis (state variable or control) or the `solve` setting.
    pub name: String,
    /// The value as written on the command line.
    pub value: String,
}

impl Override {
    /// `--set NAME=VALUE`: the value of constant `name`.
    pub fn constant(name: impl Into<String>, value: impl Into<String>) -> Override {
        Override::new(OverrideTarget::Const, name, value)
    }

    /// `--grid NAME=N`: the grid points of real state variable `name`.
    pub fn grid(name: impl Into<String>, value: impl Into<String>) -> Override {
        Override::new(OverrideTarget::Grid, name, value)
    }

    /// `--control NAME=N`: the levels of real control `name`.
    pub fn control(name: impl Into<String>, value: impl Into<String>) -> Override {
        Override::new(OverrideTarget::Control, name, value)
    }

    /// The scalar `solve` setting `name` (`dt`, `scheme`, `max_steps`, ...).
    pub fn solve(name: impl Into<String>, value: impl Into<String>) -> Override {
        Override::new(OverrideTarget::Solve, name, value)
    }

    fn new(target: OverrideTarget, name: impl Into<String>, value: impl Into<String>) -> Self {
        Override {
            target,
            name: name.into(),
            value: value.into(),
        }
    }

    /// The override as `hybridc` writes it on the command line, for messages: `--set N=30`,
    /// `--grid x=101`, `--control u=5`, `--solve-dt 0.05`, `--scheme rk4`.
    pub fn flag(&self) -> String {
        let (name, value) = (&self.name, &self.value);
        match self.target {
            OverrideTarget::Const => format!("--set {name}={value}"),
            OverrideTarget::Grid => format!("--grid {name}={value}"),
            OverrideTarget::Control => format!("--control {name}={value}"),
            OverrideTarget::Solve => {
                // `--dt` and `--max-steps` belong to `simulate` and `learn`.
                let flag = match name.as_str() {
                    "dt" | "max_steps" => format!("solve-{name}"),
                    _ => name.clone(),
                };
                format!("--{} {value}", flag.replace('_', "-"))
            }
        }
    }
}

/// A value as the command line writes it: a real (with `.`, an exponent or `inf`, finite), a
/// bool, or an int.
pub(super) fn parse_literal(text: &str) -> Option<Value> {
    // `true` and `false` first: both hold an `e`, which would send them to the reals.
    if text == "true" || text == "false" {
        Some(Value::Bool(text == "true"))
    } else if text.contains(['.', 'e', 'E']) || text.contains("inf") {
        text.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Value::Real)
    } else {
        text.parse::<i64>().ok().map(Value::Int)
    }
}

impl Checker<'_> {
    /// Applies the `--grid`, `--control` and `solve` overrides after the file's settings, each
    /// checked as the setting it stands for would be.
    pub(super) fn setting_overrides(
        &mut self,
        at: Span,
        s: &mut Settings,
        state_axes: &[(&str, bool)],
        control_axes: &[(&str, bool)],
    ) {
        let overrides = self.overrides;
        for o in overrides
            .iter()
            .filter(|o| o.target != OverrideTarget::Const)
        {
            let flag = o.flag();
            let Some(st) = self.override_setting(o, &flag, at) else {
                continue;
            };
            let mark = self.diags.len();
            self.setting_flag = Some(flag.clone());
            self.setting(&st, "solve", s, state_axes, control_axes);
            self.setting_flag = None;
            self.reframe_for_flag(mark, &flag, at);
        }
    }

    /// The `solve` setting an override stands for, written at `at`; reports an unknown
    /// setting and a value that is not a number.
    fn override_setting(&mut self, o: &Override, flag: &str, at: Span) -> Option<ast::Setting> {
        let ident = |name: &str| Ident {
            name: name.to_string(),
            span: at,
        };
        let text = o.value.trim();
        let (name, value) = match o.target {
            OverrideTarget::Grid | OverrideTarget::Control => {
                let setting = if o.target == OverrideTarget::Grid {
                    "grid"
                } else {
                    "control"
                };
                let count = self.override_number(flag, text, at, "a whole number", "101")?;
                (setting, ast::SettingValue::Axis(ident(&o.name), count))
            }
            OverrideTarget::Solve => {
                let name = o.name.as_str();
                if !SOLVE_SETTINGS.contains(&name) || matches!(name, "grid" | "control") {
                    self.unknown_solve_setting(flag, name, at);
                    return None;
                }
                let value = if WORD_SETTINGS.contains(&name) {
                    ast::SettingValue::Word(ident(text))
                } else {
                    let (what, example) = match name {
                        "dt" => ("a number", "0.05"),
                        "tolerance" => ("a number", "1e-6"),
                        _ => ("a whole number", "1000"),
                    };
                    let number = self.override_number(flag, text, at, what, example)?;
                    ast::SettingValue::Expr(number)
                };
                (name, value)
            }
            OverrideTarget::Const => return None,
        };
        Some(ast::Setting {
            name: ident(name),
            value,
            span: at,
        })
    }

    /// The literal an override's value is, or H0038 (as for `--set NAME=abc`).
    fn override_number(
        &mut self,
        flag: &str,
        text: &str,
        at: Span,
        what: &str,
        example: &str,
    ) -> Option<ast::Expr> {
        let kind = match parse_literal(text) {
            Some(Value::Int(v)) => ExprKind::Int(v),
            Some(Value::Real(v)) => ExprKind::Real(v),
            Some(Value::Bool(v)) => ExprKind::Bool(v),
            None => {
                let written = flag.strip_suffix(text).unwrap_or(flag);
                self.err(
                    Diagnostic::error(
                        codes::BAD_OVERRIDE,
                        format!("`{flag}`: `{text}` is not a number"),
                        at,
                    )
                    .with_label("in this model")
                    .with_help(format!("write {what}, e.g. `{written}{example}`")),
                );
                return None;
            }
        };
        Some(ast::Expr { kind, span: at })
    }

    fn unknown_solve_setting(&mut self, flag: &str, name: &str, at: Span) {
        let scalar: Vec<&str> = SOLVE_SETTINGS
            .iter()
            .copied()
            .filter(|n| !matches!(*n, "grid" | "control"))
            .collect();
        let mut d = Diagnostic::error(
            codes::BAD_SETTING,
            format!("`{flag}`: `{name}` is not a scalar `solve` setting"),
            at,
        )
        .with_label("in this model");
        d = match closest(name, scalar.iter().copied()) {
            Some(c) => d.with_help(format!("did you mean `{c}`?")),
            None => d.with_note(format!("the scalar settings are: {}", scalar.join(", "))),
        };
        self.err(d);
    }

    /// Rewrites the diagnostics from `mark` on, made for a setting an override stands for: at
    /// the system name, quoting the flag; what they said about the value becomes a note.
    fn reframe_for_flag(&mut self, mark: usize, flag: &str, at: Span) {
        let quoted = format!("`{flag}`");
        for d in &mut self.diags[mark..] {
            if !d.message.starts_with(&quoted) {
                d.message = format!("{quoted}: {}", d.message);
            }
            d.span = at;
            let label = std::mem::replace(&mut d.label, "in this model".to_string());
            if !label.is_empty() {
                d.notes.insert(0, label);
            }
        }
    }

    /// Reports the `--set` overrides that named no constant.
    pub(super) fn unused_overrides(&mut self, file: &ast::File, consts: &[(String, Value)]) {
        for (i, o) in self.overrides.iter().enumerate() {
            if o.target == OverrideTarget::Const && !self.used_overrides[i] {
                // The same constant set twice: the first was applied, this one would be lost.
                let earlier = self.overrides[..i]
                    .iter()
                    .find(|e| e.target == OverrideTarget::Const && e.name == o.name);
                if let Some(first) = earlier {
                    let d = Diagnostic::error(
                        codes::BAD_OVERRIDE,
                        format!(
                            "`{}` sets `{}` a second time (`{}` sets it first)",
                            o.flag(),
                            o.name,
                            first.flag()
                        ),
                        file.system.span,
                    )
                    .with_label("in this model")
                    .with_help("give each constant one `--set`");
                    self.err(d);
                    continue;
                }
                let known: Vec<&str> = consts.iter().map(|(n, _)| n.as_str()).collect();
                let mut d = Diagnostic::error(
                    codes::BAD_OVERRIDE,
                    format!("`{}` names no constant of this model", o.flag()),
                    file.system.span,
                )
                .with_label("in this model");
                d = if known.is_empty() {
                    d.with_note("the model declares no `const`")
                } else {
                    d.with_note(format!("its constants are: {}", known.join(", ")))
                };
                self.err(d);
            }
        }
    }
}
