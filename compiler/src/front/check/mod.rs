//! The checker: AST to checked model, with every diagnostic it can find.
//!
//! Input: an [`ast::File`] and the command-line [`Override`]s (constants, grid sizes, control
//! levels, scalar `solve` settings). Output: the
//! [`Model`] when there is no error, and all diagnostics (errors and warnings) in source order.
//! Invariants: the checker never stops at the first error; a declaration with an error is
//! left out of the model but its names stay declared, so one mistake does not cascade into
//! "unknown name" errors; nothing is allocated in proportion to an integer range.
//!
//! `Checker::run` runs the phases in this order, one file each (split the way rust-analyzer
//! splits `hir-ty/src/infer/`):
//! 1. `decl`: the objective, whose cost/reward word applies to every term;
//! 2. `modes`: every mode name, so that jumps may point forward;
//! 3. `decl`: the constants (each may use the ones before it);
//! 4. `settings`: the `solve` and `learn` blocks, which may use any constant, then the
//!    `overrides` of settings (checked as the settings they stand for);
//! 5. `decl`: lets, state variables and controls (real axes sized by the settings); then
//!    `overrides`: the `--set`s that named no constant; then `decl`: the discount, targets,
//!    starts and forbids;
//! 6. `modes`: each mode's invariant, flow, running cost, actions, jumps and switches;
//! 7. `behaviors`: `repeat` and `hold` behaviors over the checked modes (`laws`: the laws
//!    of `hold`, `lqr` controllers' weights and operating points);
//! 8. `decl`: the warning for a model with neither discount nor target; then, only when
//!    there is no error, the mode graph's diagnostics (reachability, Zeno cycles).
//!
//! `names` (the namespace, scopes and did-you-mean suggestions) and `expr` (typing, folding,
//! calls) serve every phase. All phases report into one list, sorted by span at the end, so
//! the order of the phases decides only the order of diagnostics at the same span.

mod behaviors;
mod decl;
mod expr;
mod laws;
mod modes;
mod names;
mod overrides;
mod settings;

pub use overrides::{Override, OverrideTarget};

pub(crate) use names::closest;

use crate::ast::{self, Sense};
use crate::diagnostic::Diagnostic;
use crate::model::*;
use crate::span::Span;
use names::Name;
use std::collections::HashMap;

/// Default grid points of a real axis without a `grid` setting.
pub const DEFAULT_GRID: u64 = 51;
/// Default levels of a real control without a `control` setting.
pub const DEFAULT_LEVELS: u64 = 5;
/// Most episodes of `learn`: the `learn` block's `episodes` (else H0028) and
/// `hybridc learn --episodes` (else a usage error). The learning curve keeps one record per
/// episode.
pub const MAX_EPISODES: u64 = 10_000_000;

/// Checks a parsed file.
pub fn check(file: &ast::File, overrides: &[Override]) -> (Option<Model>, Vec<Diagnostic>) {
    let mut c = Checker::new(overrides);
    let model = c.run(file);
    let mut diags = c.diags;
    diags.sort_by_key(|d| (d.span.start, d.span.end));
    // One diagnostic per cause: the same problem at many places is one report.
    let diags = crate::diagnostic::group_repeats(diags);
    let ok = !crate::diagnostic::has_errors(&diags);
    (model.filter(|_| ok), diags)
}

/// The checker's state across phases.
struct Checker<'o> {
    diags: Vec<Diagnostic>,
    names: HashMap<String, (Name, Span)>,
    overrides: &'o [Override],
    used_overrides: Vec<bool>,
    mode_names: Vec<(String, Span)>,
    sense: Sense,
    sense_span: Option<Span>,
    state_types: Vec<Type>,
    /// Names of lets, states and controls, known before they are declared, so that a
    /// constant using one gets the right message.
    later: HashMap<String, &'static str>,
    /// The flag of the override whose setting is being checked, quoted by messages in place
    /// of the file's setting.
    setting_flag: Option<String>,
}

impl<'o> Checker<'o> {
    fn new(overrides: &'o [Override]) -> Self {
        Checker {
            diags: Vec::new(),
            names: HashMap::new(),
            overrides,
            used_overrides: vec![false; overrides.len()],
            mode_names: Vec::new(),
            sense: Sense::Minimize,
            sense_span: None,
            state_types: Vec::new(),
            later: HashMap::new(),
            setting_flag: None,
        }
    }

    fn err(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// Runs the phases (see the module documentation) and assembles the model.
    fn run(&mut self, file: &ast::File) -> Option<Model> {
        // Objective first: the cost/reward word rule applies to every term.
        self.objective(file);
        // Modes: names first, so that jumps may point forward.
        let layout = self.mode_names(file);
        // Constants first (each may use the ones before it), so that every later declaration
        // and setting may use any constant; then the settings, lets, states and controls.
        self.forward_names(file);
        let consts = self.consts(file);
        let settings = self.settings(file);
        let (states, controls) = self.variables(file, &settings);
        self.unused_overrides(file, &consts);
        let globals = self.globals(file);
        let modes = self.modes(file, &layout, &states);
        let behaviors = self.behaviors(file, &modes);
        self.divergence(file, &globals);
        let model = Model {
            name: file.system.name.clone(),
            sense: self.sense,
            consts,
            states,
            controls,
            discount: globals.discount,
            discount_span: globals.discount_seen.unwrap_or_default(),
            targets: globals.targets,
            starts: globals.starts,
            forbids: globals.forbids,
            modes,
            behaviors,
            solve: settings.solve,
            learn: settings.learn,
        };
        if crate::diagnostic::has_errors(&self.diags) {
            return None;
        }
        self.worthless(file, &model);
        Some(model)
    }
}
