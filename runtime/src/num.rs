//! How every output of the project writes a value: the one rule the solver's messages, the
//! compiler's and the command line's outputs share.
//!
//! Input: an f64 (a value, a time step, a residual). Output: text, or the f64 that a JSON
//! writer prints as that text.
//!
//! Invariants: a value in [`Precision::Readable`] (the default) is rounded to
//! [`READABLE_DIGITS`] significant digits and written in the shortest form that reads back as
//! the rounded number (`652.661`, not `652.6610000000001`); in [`Precision::Full`] it is the
//! shortest text that reads back as the f64 itself, bit for bit (`-0` reads as `-0`).
//! Infinities are `inf` and `-inf`, a NaN is `NaN`. Magnitudes in `[1e-5, 1e16)` and zero
//! are positional, others use an exponent (`1.5e-7`). Grid coordinates are
//! `hybridc_ir::num::grid_point`'s.

/// Significant digits of a value in [`Precision::Readable`].
pub const READABLE_DIGITS: usize = 12;

/// How many digits a value is written with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// [`READABLE_DIGITS`] significant digits (the default).
    #[default]
    Readable,
    /// The shortest text that reads back as the exact f64.
    Full,
}

impl Precision {
    /// The number a writer in this precision stands for: `v` rounded to
    /// [`READABLE_DIGITS`] significant digits, or `v` itself in [`Precision::Full`].
    /// Non-finite values are returned unchanged.
    pub fn round(self, v: f64) -> f64 {
        match self {
            Precision::Full => v,
            Precision::Readable => round_significant(v, READABLE_DIGITS),
        }
    }

    /// `v` as text in this precision (`inf`, `-inf`, `NaN` for the non-finite).
    pub fn show(self, v: f64) -> String {
        let r = self.round(v);
        if self == Precision::Readable && r == 0.0 {
            // No `-0` in readable output.
            return "0".into();
        }
        shortest(r)
    }
}

/// `v` rounded to `digits` significant decimal digits (at least 1), the nearest f64 to that
/// decimal; non-finite values unchanged.
pub fn round_significant(v: f64, digits: usize) -> f64 {
    if !v.is_finite() {
        return v;
    }
    let text = format!("{:.*e}", digits.max(1) - 1, v);
    text.parse().unwrap_or(v)
}

/// The shortest text that reads back as `v`: positional for magnitudes in `[1e-5, 1e16)`
/// and zero, with an exponent otherwise; `inf`, `-inf`, `NaN`.
pub fn shortest(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else if v.is_nan() {
        "NaN".into()
    } else if v == 0.0 || (1e-5..1e16).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v` in scientific notation with [`READABLE_DIGITS`] significant digits at most
/// (`1.23456789012e20`), for messages about values out of range.
pub fn scientific(v: f64) -> String {
    if v.is_finite() {
        format!("{:e}", round_significant(v, READABLE_DIGITS))
    } else {
        shortest(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_readable_or_exact() {
        assert_eq!(Precision::Readable.show(652.6610000000001), "652.661");
        assert_eq!(Precision::Full.show(652.6610000000001), "652.6610000000001");
        assert_eq!(Precision::Readable.show(0.4999999999999999), "0.5");
        assert_eq!(Precision::Readable.show(f64::INFINITY), "inf");
        assert_eq!(Precision::Readable.show(f64::NEG_INFINITY), "-inf");
        assert_eq!(Precision::Readable.show(f64::NAN), "NaN");
        assert_eq!(Precision::Readable.show(-0.0), "0");
        assert_eq!(Precision::Readable.show(1.5e-7), "1.5e-7");
        assert_eq!(Precision::Readable.show(3.0), "3");
        assert_eq!(scientific(1.0000000000000002e15), "1e15");
        for v in [
            0.1 + 0.2,
            1.0 / 3.0,
            -2.0 / 7.0,
            1e-300,
            6.02e23,
            1e16,
            9e15,
            -0.0,
        ] {
            let text = Precision::Full.show(v);
            assert_eq!(text.parse::<f64>().ok(), Some(v), "{text}");
        }
    }
}
