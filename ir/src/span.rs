//! Byte spans into the source text.
//!
//! Invariant: `start <= end`, both byte offsets into the source the span came from, on
//! character boundaries.

/// A half-open byte range `start..end` of the source.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// The span `start..end`.
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn to(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }

    /// As a range, for slicing and for ariadne.
    pub fn range(self) -> std::ops::Range<usize> {
        self.start..self.end
    }
}
