//! The state-space size estimate: refuses models whose discretization would not fit in memory
//! before anything is allocated.
//!
//! Input: a checked [`Model`] and a memory budget in bytes. Output: the [`Estimate`] and, when
//! it is over budget, a diagnostic naming the setting to change. Invariant: computed in u128
//! with saturation, never by materializing a range.

use crate::diagnostic::{Diagnostic, codes};
use crate::model::{Domain, Model};

/// Bytes the solver keeps per state: value, snapshot copy, policy, plus a second value
/// array for interval iteration.
pub const BYTES_PER_STATE: u128 = 8 + 8 + 4 + 8;

/// Default memory budget: 8 GiB.
pub const DEFAULT_BUDGET: u128 = 8 << 30;

/// The discretization's size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Estimate {
    /// Modes x grid points x int values (before removing forbidden states).
    pub states: u128,
    /// Bytes the solver would allocate.
    pub bytes: u128,
}

/// Computes the estimate.
pub fn estimate(model: &Model) -> Estimate {
    let per_mode = model
        .states
        .iter()
        .fold(1u128, |acc, s| acc.saturating_mul(s.domain.count()));
    let states = per_mode.saturating_mul(model.modes.len() as u128);
    Estimate {
        states,
        bytes: states.saturating_mul(BYTES_PER_STATE),
    }
}

/// Human-readable bytes.
pub fn show_bytes(b: u128) -> String {
    const UNITS: [&str; 7] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// The diagnostic for a model over the budget, if it is.
pub fn check_size(model: &Model, budget: u128) -> Option<Diagnostic> {
    let e = estimate(model);
    if e.bytes <= budget {
        return None;
    }
    // The axis with the most values is the one to shrink.
    let big = model.states.iter().max_by_key(|s| s.domain.count())?;
    let help = match big.domain {
        Domain::Real { .. } => format!("use fewer grid points: `solve {{ grid {}: N }}`", big.name),
        Domain::Int { .. } => format!(
            "narrow the range of `{}` (or lower the constant it uses, e.g. with `--set`)",
            big.name
        ),
    };
    Some(
        Diagnostic::error(
            codes::TOO_LARGE,
            format!(
                "the discretized state space has {} states and needs about {}, over the limit of {}",
                e.states,
                show_bytes(e.bytes),
                show_bytes(budget)
            ),
            big.span,
        )
        .with_label(format!("`{}` has {} values", big.name, big.domain.count()))
        .with_help(help),
    )
}
