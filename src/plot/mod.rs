//! Views of a solved model for people: the seed's tables (`hybridc table`), plots (`hybridc
//! plot`) and the HTML report (`--report`).
//!
//! Input: the model arguments (a model solved as `run` solves it: [`solved`]), the view's
//! choices (mode, axes, slices: [`grid`]). Output: text tables ([`table`]). Invariant: every
//! view reads one [`grid::Grid`], so a table and a plot of the same view show the same cells.

pub mod grid;
pub mod solved;
pub mod table;
