//! The front end: text to a checked model.
//!
//! [`parser`] (text to [`ast::File`], grammar in `grammar/hyb.pest`), then [`check`] (AST to
//! [`model::Model`]: names resolved, expressions typed and folded, every error reported).
//! Input: source text. Output: the model and every diagnostic. Invariant: nothing after this
//! stage sees the AST or the source text except through spans.

pub mod ast;
pub mod check;
pub mod format;
pub mod model;
pub mod parser;
