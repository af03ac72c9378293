//! The project's own diagnostic type: errors and warnings as data.
//!
//! Every stage returns its diagnostics as values of [`Diagnostic`]; only `render.rs` turns them
//! into text. Invariant: every diagnostic has a code from [`codes`] and a primary span into the
//! source it was made from.

use crate::span::Span;

/// How bad a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// The model cannot be compiled.
    Error,
    /// The model compiles but something is probably not what the user meant.
    Warning,
}

/// One finding about the source.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// Stable code, `H0001`.. for errors and `W0001`.. for warnings (see [`codes`]).
    pub code: &'static str,
    /// One-line statement of the problem.
    pub message: String,
    /// Where the problem is.
    pub span: Span,
    /// Text for the primary span (may be empty).
    pub label: String,
    /// Secondary spans with their text.
    pub labels: Vec<(Span, String)>,
    /// Extra facts.
    pub notes: Vec<String>,
    /// What to do about it.
    pub help: Option<String>,
}

impl Diagnostic {
    /// An error with the given code, message and primary span.
    pub fn error(code: &'static str, message: impl Into<String>, span: Span) -> Diagnostic {
        Diagnostic {
            severity: Severity::Error,
            code,
            message: message.into(),
            span,
            label: String::new(),
            labels: Vec::new(),
            notes: Vec::new(),
            help: None,
        }
    }

    /// A warning with the given code, message and primary span.
    pub fn warning(code: &'static str, message: impl Into<String>, span: Span) -> Diagnostic {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(code, message, span)
        }
    }

    /// Sets the text of the primary label.
    pub fn with_label(mut self, label: impl Into<String>) -> Diagnostic {
        self.label = label.into();
        self
    }

    /// Adds a secondary label.
    pub fn with_secondary(mut self, span: Span, text: impl Into<String>) -> Diagnostic {
        self.labels.push((span, text.into()));
        self
    }

    /// Adds a note.
    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    /// Sets the help line.
    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// True when any of the diagnostics is an error.
pub fn has_errors(diagnostics: &[Diagnostic]) -> bool {
    diagnostics.iter().any(Diagnostic::is_error)
}

/// Most spans one grouped diagnostic labels (its primary span included); the rest are counted
/// in a note.
pub const MAX_GROUP_LABELS: usize = 10;

/// One diagnostic per cause: diagnostics that differ only in their primary span (the same
/// severity, code, message, label, notes and help, and no secondary labels: one cause met at
/// several places, such as every use of a state variable in a constant) become the first of
/// them, with the others' spans as secondary labels (with the same label text), at most [`MAX_GROUP_LABELS`] spans in
/// all, and a note counting the rest. The order of first occurrences is kept.
pub fn group_repeats(diagnostics: Vec<Diagnostic>) -> Vec<Diagnostic> {
    use std::collections::HashMap;
    type Key = (
        Severity,
        &'static str,
        String,
        String,
        Vec<String>,
        Option<String>,
    );
    let key = |d: &Diagnostic| -> Key {
        (
            d.severity,
            d.code,
            d.message.clone(),
            d.label.clone(),
            d.notes.clone(),
            d.help.clone(),
        )
    };
    let mut out: Vec<Diagnostic> = Vec::with_capacity(diagnostics.len());
    let mut first: HashMap<Key, usize> = HashMap::new();
    let mut more: Vec<usize> = Vec::new();
    for d in diagnostics {
        if !d.labels.is_empty() {
            out.push(d);
            more.push(0);
            continue;
        }
        let k = key(&d);
        match first.get(&k) {
            Some(&i) => {
                let g = &mut out[i];
                if g.span == d.span {
                    continue;
                }
                if g.labels.len() + 1 < MAX_GROUP_LABELS {
                    let text = if d.label.is_empty() {
                        "the same here".to_string()
                    } else {
                        d.label.clone()
                    };
                    g.labels.push((d.span, text));
                } else {
                    more[i] += 1;
                }
            }
            None => {
                first.insert(k, out.len());
                out.push(d);
                more.push(0);
            }
        }
    }
    for (d, n) in out.iter_mut().zip(more) {
        if n > 0 {
            d.notes.push(format!(
                "and {n} more place{} with the same problem",
                if n == 1 { "" } else { "s" }
            ));
        }
    }
    out
}

/// The diagnostic codes. Each is documented in `docs/language.md` ("Diagnostics").
pub mod codes {
    /// The text does not follow the grammar.
    pub const SYNTAX: &str = "H0001";
    /// A `/*` comment is never closed.
    pub const UNTERMINATED_COMMENT: &str = "H0002";
    /// Brackets, `if`s or prefix operators nested too deeply, or an expression too long.
    pub const TOO_COMPLEX: &str = "H0003";
    /// A number literal that does not fit its type.
    pub const BAD_NUMBER: &str = "H0004";
    /// The file is not text (not UTF-8, or contains NUL bytes).
    pub const NOT_TEXT: &str = "H0005";
    /// A name that is not declared.
    pub const UNKNOWN_NAME: &str = "H0010";
    /// A name declared twice.
    pub const DUPLICATE_NAME: &str = "H0011";
    /// An expression of the wrong type.
    pub const TYPE_MISMATCH: &str = "H0012";
    /// An update of an `int` variable from a `real` expression.
    pub const INT_UPDATE: &str = "H0013";
    /// A flow equation on something that is not a `real` state variable.
    pub const BAD_FLOW: &str = "H0014";
    /// An unknown function or a wrong number of arguments.
    pub const BAD_CALL: &str = "H0015";
    /// `blocked`, `jumped`, `steps`, `time` or `in MODE` outside a behavior's condition.
    pub const CONDITION_ONLY: &str = "H0016";
    /// An update of something that is not a state variable, or a variable updated twice.
    pub const BAD_UPDATE: &str = "H0017";
    /// A range or interval that is empty.
    pub const EMPTY_RANGE: &str = "H0020";
    /// A grid or control level count below 2.
    pub const GRID_COUNT: &str = "H0021";
    /// A discount factor outside (0, 1] or a negative rate.
    pub const DISCOUNT_RANGE: &str = "H0022";
    /// A probability outside [0, 1].
    pub const PROBABILITY_RANGE: &str = "H0023";
    /// Constant probabilities that do not sum to 1.
    pub const PROBABILITY_SUM: &str = "H0024";
    /// `cost` under `maximize reward`, or `reward` under `minimize cost`.
    pub const OBJECTIVE_WORD: &str = "H0025";
    /// Evaluating a constant failed (division by zero, overflow, not a number).
    pub const CONST_EVAL: &str = "H0026";
    /// A declaration needs a constant expression.
    pub const NOT_CONSTANT: &str = "H0027";
    /// A setting value out of its range (tolerance, dt, max_iterations, ...).
    pub const SETTING_RANGE: &str = "H0028";
    /// A mode that does not exist.
    pub const UNKNOWN_MODE: &str = "H0030";
    /// A behavior that names a missing action or control, or is malformed.
    pub const BAD_BEHAVIOR: &str = "H0031";
    /// An unknown setting, a setting on a missing axis, or a bad setting value.
    pub const BAD_SETTING: &str = "H0032";
    /// A declaration that may appear only once appears again.
    pub const DUPLICATE_DECL: &str = "H0033";
    /// A cycle of jumps or switches whose costs can add up to zero or less.
    pub const ZENO: &str = "H0034";
    /// The discretized state space would not fit in memory.
    pub const TOO_LARGE: &str = "H0035";
    /// A declaration in the wrong place (top-level mode items beside `mode` blocks, ...).
    pub const MISPLACED: &str = "H0036";
    /// A destination set where only a plain reset is allowed, or a probabilistic reset.
    pub const BAD_RESET: &str = "H0037";
    /// A `--set` override that names no constant or does not parse.
    pub const BAD_OVERRIDE: &str = "H0038";
    /// A construct this version cannot solve yet (said plainly, never approximated).
    pub const UNSUPPORTED: &str = "H0039";
    /// An expression that is not a finite number when the model runs (a cost, probability,
    /// flow step or terminal value at some state).
    pub const NOT_FINITE: &str = "H0040";
    /// A boundary modifier (`periodic`, `clamp`) on something that is not a real state axis.
    pub const BAD_BOUNDARY: &str = "H0041";
    /// An `lqr` law the compiler cannot derive: weights of the wrong size or not (semi)definite,
    /// an operating point outside the box or without a trim, a linearization that is not
    /// stabilizable.
    pub const NO_CONTROLLER: &str = "H0042";
    /// A mode that no start state can reach.
    pub const UNREACHABLE_MODE: &str = "W0001";
    /// A model with neither discount nor target: values may diverge.
    pub const MAY_DIVERGE: &str = "W0002";
    /// A `dt` whose fastest flow moves less than a cell per step.
    pub const SMALL_STEP: &str = "W0003";
    /// A flow step that can leap over the guard set of an autonomous jump.
    pub const JUMP_LEAP: &str = "W0004";
    /// A `hold` law that may leave its control's values.
    pub const LAW_RANGE: &str = "W0005";
    /// A model in which no step and no target costs or rewards anything: every value is 0.
    pub const NOTHING_COUNTS: &str = "W0006";
    /// A per-step `discount FACTOR` on flows whose time step the grid sets.
    pub const STEP_DISCOUNT: &str = "W0007";
}
