//! The operators of the language and the objective sense, shared by the model's expressions
//! (value space) and the kernel IR's (grid space).
//!
//! Input: none (definitions). Output: [`UnOp`], [`BinOp`], [`Sense`] and [`format_real`], the one
//! way reals are printed in every stage's text.
//! Invariant: [`format_real`] always prints something that reads back as a real.

/// Unary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnOp {
    /// `-e`
    Neg,
    /// `!e`
    Not,
}

/// Binary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `||`
    Or,
    /// `&&`
    And,
    /// `==`
    Eq,
    /// `!=`
    Ne,
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^`
    Pow,
}

impl BinOp {
    /// True for `== != < <= > >=`.
    pub fn is_comparison(self) -> bool {
        matches!(
            self,
            BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge
        )
    }

    /// The operator as written.
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Or => "||",
            BinOp::And => "&&",
            BinOp::Eq => "==",
            BinOp::Ne => "!=",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Gt => ">",
            BinOp::Ge => ">=",
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Pow => "^",
        }
    }
}

/// Objective sense.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sense {
    /// `minimize`
    Minimize,
    /// `maximize`
    Maximize,
}

/// Whether [`format_real`] writes the exact binary value (`--precision full`) rather than 12
/// significant digits (the default). Process-wide, like the binary's own `--precision`.
static EXACT_REALS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes [`format_real`] write exact values (`true`) or 12 significant digits (`false`).
pub fn set_exact_reals(exact: bool) {
    EXACT_REALS.store(exact, std::sync::atomic::Ordering::Relaxed);
}

/// Formats a real so that it always reads as a real (`1.0`, `0.5`, `1e-6`): rounded to 12
/// significant digits, so a constant the compiler computed (`3 * 0.05`) prints as `0.15`,
/// not `0.15000000000000002`; exactly (the shortest text that reads back as the same f64)
/// after `set_exact_reals(true)`.
pub fn format_real(v: f64) -> String {
    let v = if EXACT_REALS.load(std::sync::atomic::Ordering::Relaxed) {
        v
    } else {
        hybridc_runtime::num::round_significant(v, hybridc_runtime::num::READABLE_DIGITS)
    };
    if v.is_finite() && v == v.trunc() && v.abs() < 1e15 {
        format!("{v:.1}")
    } else {
        format!("{v:?}")
    }
}
