//! Settings: the `solve` and `learn` blocks, their defaults, and the values they set.
//!
//! Input: the file's `solve`/`learn` blocks, its state and control names (settings may use
//! any constant, so constants are declared first) and the command-line overrides of settings.
//! Output: [`Settings`]: the grid points and control levels of real axes by index, and the
//! model's [`SolveSettings`] and [`LearnSettings`] with defaults filled in. Invariants: one
//! block of each kind and each setting at most once (later ones are reported and ignored);
//! overrides are checked after the blocks, by the same code, so they win; a value with an
//! error leaves the previous value in place; every value is a constant checked against its
//! range.

use super::Checker;
use super::names::closest;
use crate::ast::{self, ExprKind, ItemKind};
use crate::diagnostic::{Diagnostic, codes};
use crate::model::*;
use crate::span::Span;
use std::collections::HashMap;

/// What the settings give the declarations and the model.
pub(super) struct Settings {
    /// Grid points of real state variables, by state index.
    pub(super) grid: HashMap<usize, u64>,
    /// Levels of real controls, by control index.
    pub(super) levels: HashMap<usize, u64>,
    pub(super) solve: SolveSettings,
    pub(super) learn: LearnSettings,
}

impl Settings {
    /// Every setting at its default.
    fn defaults() -> Settings {
        Settings {
            grid: HashMap::new(),
            levels: HashMap::new(),
            solve: SolveSettings {
                dt: None,
                scheme: Scheme::Rk2,
                method: Method::ValueIteration,
                tolerance: 1e-6,
                max_iterations: 100_000,
                use_: Use::All,
                max_steps: 10_000,
            },
            learn: LearnSettings {
                algorithm: Algorithm::QLearning,
                episodes: 500,
                alpha: 0.1,
                epsilon: 0.1,
                seed: 1,
                max_steps: 1000,
            },
        }
    }
}

pub(super) const SOLVE_SETTINGS: [&str; 9] = [
    "grid",
    "control",
    "dt",
    "scheme",
    "method",
    "tolerance",
    "max_iterations",
    "use",
    "max_steps",
];
/// The `solve` settings whose value is a word.
pub(super) const WORD_SETTINGS: [&str; 3] = ["scheme", "method", "use"];
const LEARN_SETTINGS: [&str; 6] = [
    "algorithm",
    "episodes",
    "alpha",
    "epsilon",
    "seed",
    "max_steps",
];

/// Axis names in declaration order (the first of a name declared twice), each with whether it
/// is real: the state variables for `grid x:`, the controls for `control u:`.
type Axes<'f> = Vec<(&'f str, bool)>;

fn axes(file: &ast::File) -> (Axes<'_>, Axes<'_>) {
    let mut state_axes: Vec<(&str, bool)> = Vec::new();
    let mut control_axes: Vec<(&str, bool)> = Vec::new();
    for item in &file.items {
        match &item.kind {
            ItemKind::State(n, d, _) if !state_axes.iter().any(|(x, _)| *x == n.name) => {
                state_axes.push((&n.name, matches!(d, ast::StateDomain::Real(..))));
            }
            ItemKind::Control(n, d) if !control_axes.iter().any(|(x, _)| *x == n.name) => {
                control_axes.push((&n.name, matches!(d, ast::ControlDomain::Real(..))));
            }
            _ => {}
        }
    }
    (state_axes, control_axes)
}

impl Checker<'_> {
    /// The `solve` and `learn` blocks, at most one of each.
    pub(super) fn settings(&mut self, file: &ast::File) -> Settings {
        let mut s = Settings::defaults();
        let (state_axes, control_axes) = axes(file);
        let mut block_seen: HashMap<&str, Span> = HashMap::new();
        for item in &file.items {
            let (settings, block, allowed): (&Vec<ast::Setting>, &str, &[&str]) = match &item.kind {
                ItemKind::Solve(v) => (v, "solve", &SOLVE_SETTINGS),
                ItemKind::Learn(v) => (v, "learn", &LEARN_SETTINGS),
                _ => continue,
            };
            if let Some(first) = block_seen.get(block) {
                self.err(
                    Diagnostic::error(
                        codes::DUPLICATE_DECL,
                        format!("a second `{block}` block"),
                        item.span,
                    )
                    .with_secondary(*first, "the first one")
                    .with_help("put all settings into one block"),
                );
                continue;
            }
            block_seen.insert(block, item.span);
            self.block(settings, block, allowed, &mut s, &state_axes, &control_axes);
        }
        self.setting_overrides(file.system.span, &mut s, &state_axes, &control_axes);
        s
    }

    /// One block's settings: each known and given at most once.
    fn block(
        &mut self,
        settings: &[ast::Setting],
        block: &str,
        allowed: &[&str],
        s: &mut Settings,
        state_axes: &[(&str, bool)],
        control_axes: &[(&str, bool)],
    ) {
        let mut seen: Vec<(String, Span)> = Vec::new();
        for st in settings {
            let name = st.name.name.as_str();
            if !allowed.contains(&name) {
                let mut d = Diagnostic::error(
                    codes::BAD_SETTING,
                    format!("unknown `{block}` setting `{name}`"),
                    st.name.span,
                )
                .with_label("not a setting");
                d = match closest(name, allowed.iter().copied()) {
                    Some(c) => d.with_help(format!("did you mean `{c}`?")),
                    None => d.with_note(format!(
                        "the `{block}` settings are: {}",
                        allowed.join(", ")
                    )),
                };
                self.err(d);
                continue;
            }
            let key = match &st.value {
                ast::SettingValue::Axis(a, _) => format!("{name} {}", a.name),
                _ => name.to_string(),
            };
            if let Some((_, first)) = seen.iter().find(|(k, _)| *k == key) {
                let first = *first;
                self.err(
                    Diagnostic::error(
                        codes::DUPLICATE_DECL,
                        format!("`{key}` is set twice"),
                        st.span,
                    )
                    .with_secondary(first, "first set here"),
                );
                continue;
            }
            seen.push((key, st.span));
            self.setting(st, block, s, state_axes, control_axes);
        }
    }

    /// The index of a word setting's value among `choices`.
    fn setting_word(&mut self, st: &ast::Setting, choices: &[&str]) -> Option<usize> {
        let (word, span) = match &st.value {
            ast::SettingValue::Word(w) => (w.name.as_str(), w.span),
            ast::SettingValue::Expr(e) => ("", e.span),
            ast::SettingValue::Axis(a, _) => ("", a.span),
        };
        if let Some(i) = choices.iter().position(|c| *c == word) {
            return Some(i);
        }
        let mut d = Diagnostic::error(
            codes::BAD_SETTING,
            if word.is_empty() {
                format!("`{}` takes one of: {}", st.name.name, choices.join(", "))
            } else {
                format!("unknown {} `{word}`", st.name.name)
            },
            span,
        )
        .with_label(format!("expected one of: {}", choices.join(", ")));
        if let Some(c) = closest(word, choices.iter().copied()).filter(|_| !word.is_empty()) {
            d = d.with_help(format!("did you mean `{c}`?"));
        }
        self.err(d);
        None
    }

    /// A number setting's constant value and where it is written.
    fn setting_number(&mut self, st: &ast::Setting) -> Option<(Value, Span)> {
        let expr = match &st.value {
            ast::SettingValue::Expr(e) => e.clone(),
            ast::SettingValue::Word(w) => ast::Expr {
                kind: ExprKind::Name(w.name.clone()),
                span: w.span,
            },
            ast::SettingValue::Axis(a, _) => {
                self.err(
                    Diagnostic::error(
                        codes::BAD_SETTING,
                        format!("`{}` takes a number, not `{}: ...`", st.name.name, a.name),
                        st.span,
                    )
                    .with_help(format!("write `{} VALUE`", st.name.name)),
                );
                return None;
            }
        };
        let v = self.constant(&expr)?;
        Some((v, expr.span))
    }

    /// An int setting of at least `min`.
    fn positive_int(&mut self, st: &ast::Setting, min: i64) -> Option<u64> {
        let (v, span) = self.setting_number(st)?;
        match v {
            Value::Int(i) if i >= min => Some(i as u64),
            Value::Int(i) => {
                self.err(
                    Diagnostic::error(
                        codes::SETTING_RANGE,
                        format!("`{}` must be at least {min}, not {i}", st.name.name),
                        span,
                    )
                    .with_label("too small"),
                );
                None
            }
            other => {
                self.err(
                    Diagnostic::error(
                        codes::TYPE_MISMATCH,
                        format!(
                            "`{}` takes an int, found {}",
                            st.name.name,
                            other.ty().name()
                        ),
                        span,
                    )
                    .with_label("not a whole number"),
                );
                None
            }
        }
    }

    /// A real setting in `(lo, hi]` (`[lo, hi]` unless `lo_open`); `what` says the range.
    fn real_in(
        &mut self,
        st: &ast::Setting,
        lo: f64,
        hi: f64,
        lo_open: bool,
        what: &str,
    ) -> Option<f64> {
        let (v, span) = self.setting_number(st)?;
        if v.ty() == Type::Bool {
            self.err(Diagnostic::error(
                codes::TYPE_MISMATCH,
                format!("`{}` takes a number, found bool", st.name.name),
                span,
            ));
            return None;
        }
        let x = v.as_f64();
        let ok = (if lo_open { x > lo } else { x >= lo }) && x <= hi;
        if !ok {
            self.err(
                Diagnostic::error(
                    codes::SETTING_RANGE,
                    format!("`{}` must be {what}, not {x}", st.name.name),
                    span,
                )
                .with_label("out of range"),
            );
            return None;
        }
        Some(x)
    }

    /// One setting of `block`, known to be allowed there.
    pub(super) fn setting(
        &mut self,
        st: &ast::Setting,
        block: &str,
        s: &mut Settings,
        states: &[(&str, bool)],
        controls: &[(&str, bool)],
    ) {
        let name = st.name.name.as_str();
        match (block, name) {
            ("solve", "grid") | ("solve", "control") => {
                self.axis_setting(st, name, s, states, controls);
            }
            ("solve", _) => self.solve_setting(st, name, &mut s.solve),
            ("learn", _) => self.learn_setting(st, name, &mut s.learn),
            _ => {}
        }
    }

    /// How a message quotes the setting being checked: the override's flag when it comes from
    /// the command line, else the file's form.
    fn written(&self, file_form: impl FnOnce() -> String) -> String {
        self.setting_flag.clone().unwrap_or_else(file_form)
    }

    /// `grid X: N` / `control U: N`: a real axis and a count of at least 2.
    fn axis_setting(
        &mut self,
        st: &ast::Setting,
        name: &str,
        s: &mut Settings,
        states: &[(&str, bool)],
        controls: &[(&str, bool)],
    ) {
        let ast::SettingValue::Axis(axis, count) = &st.value else {
            self.err(
                Diagnostic::error(
                    codes::BAD_SETTING,
                    format!("`{name}` names an axis: `{name} NAME: COUNT`"),
                    st.span,
                )
                .with_label("axis missing"),
            );
            return;
        };
        let (list, kind) = if name == "grid" {
            (states, "real state variable")
        } else {
            (controls, "real control")
        };
        let Some(index) = list.iter().position(|(n, _)| *n == axis.name) else {
            let written = self.written(|| format!("{name} {}", axis.name));
            let mut d = Diagnostic::error(
                codes::BAD_SETTING,
                format!("`{written}`: there is no {kind} `{}`", axis.name),
                axis.span,
            )
            .with_label("unknown axis");
            if let Some(c) = closest(&axis.name, list.iter().map(|(n, _)| *n)) {
                d = d.with_help(format!("did you mean `{c}`?"));
            }
            self.err(d);
            return;
        };
        if !list[index].1 {
            let what = if name == "grid" {
                "an int state variable: its values are its grid"
            } else {
                "a finite control set: its values are its levels"
            };
            self.err(
                Diagnostic::error(
                    codes::BAD_SETTING,
                    format!("`{}` is {what}", axis.name),
                    axis.span,
                )
                .with_label(format!("`{name}` applies to `real` axes only")),
            );
            return;
        }
        match self.const_int(count, "a grid count") {
            Some(n) if n >= 2 => {
                let map = if name == "grid" {
                    &mut s.grid
                } else {
                    &mut s.levels
                };
                map.insert(index, n as u64);
            }
            Some(n) => {
                let written = self.written(|| format!("{name} {}: {n}", axis.name));
                self.err(
                    Diagnostic::error(
                        codes::GRID_COUNT,
                        format!("`{written}`: at least 2 points are needed"),
                        count.span,
                    )
                    .with_label("too few")
                    .with_help("the grid includes both endpoints, so it needs 2 or more points"),
                );
            }
            None => {}
        }
    }

    /// A scalar `solve` setting.
    fn solve_setting(&mut self, st: &ast::Setting, name: &str, solve: &mut SolveSettings) {
        match name {
            "dt" => {
                solve.dt = self
                    .real_in(st, 0.0, f64::MAX, true, "positive")
                    .or(solve.dt)
            }
            "scheme" => {
                if let Some(i) = self.setting_word(st, &["euler", "rk2", "rk4"]) {
                    solve.scheme = [Scheme::Euler, Scheme::Rk2, Scheme::Rk4][i];
                }
            }
            "method" => {
                let names = [
                    "value_iteration",
                    "policy_iteration",
                    "linear_program",
                    "interval_iteration",
                    "fast_marching",
                ];
                if let Some(i) = self.setting_word(st, &names) {
                    solve.method = [
                        Method::ValueIteration,
                        Method::PolicyIteration,
                        Method::LinearProgram,
                        Method::IntervalIteration,
                        Method::FastMarching,
                    ][i];
                }
            }
            "tolerance" => {
                if let Some(t) = self.real_in(st, 0.0, 1.0, true, "in (0, 1]") {
                    solve.tolerance = t;
                }
            }
            "max_iterations" => {
                if let Some(n) = self.positive_int(st, 1) {
                    solve.max_iterations = n;
                }
            }
            "use" => {
                if let Some(i) = self.setting_word(st, &["actions", "behaviors", "all"]) {
                    solve.use_ = [Use::Actions, Use::Behaviors, Use::All][i];
                }
            }
            "max_steps" => {
                if let Some(n) = self.positive_int(st, 1) {
                    solve.max_steps = n;
                }
            }
            _ => {}
        }
    }

    /// A `learn` setting.
    fn learn_setting(&mut self, st: &ast::Setting, name: &str, learn: &mut LearnSettings) {
        match name {
            "algorithm" => {
                let names = [
                    "td0",
                    "td0_control",
                    "q_learning",
                    "sarsa",
                    "smdp_q",
                    "intra_option",
                ];
                if let Some(i) = self.setting_word(st, &names) {
                    learn.algorithm = [
                        Algorithm::Td0,
                        Algorithm::Td0Control,
                        Algorithm::QLearning,
                        Algorithm::Sarsa,
                        Algorithm::SmdpQ,
                        Algorithm::IntraOption,
                    ][i];
                }
            }
            "episodes" => match self.positive_int(st, 1) {
                Some(n) if n > super::MAX_EPISODES => {
                    self.err(
                        Diagnostic::error(
                            codes::SETTING_RANGE,
                            format!(
                                "`episodes` must be at most {}, not {n}",
                                super::MAX_EPISODES
                            ),
                            st.span,
                        )
                        .with_label("too large")
                        .with_help("the learning curve keeps one record per episode"),
                    );
                }
                Some(n) => learn.episodes = n,
                None => {}
            },
            "alpha" => {
                if let Some(a) = self.real_in(st, 0.0, 1.0, true, "in (0, 1]") {
                    learn.alpha = a;
                }
            }
            "epsilon" => {
                if let Some(a) = self.real_in(st, 0.0, 1.0, false, "in [0, 1]") {
                    learn.epsilon = a;
                }
            }
            "seed" => {
                if let Some(n) = self.positive_int(st, 0) {
                    learn.seed = n;
                }
            }
            "max_steps" => {
                if let Some(n) = self.positive_int(st, 1) {
                    learn.max_steps = n;
                }
            }
            _ => {}
        }
    }
}
