//! The hybridc compiler: `.hyb` text to a checked model, its mode graph and its kernels.
//!
//! Stages (each a function from one form to the next plus diagnostics):
//! `parser::parse` (text -> [`ast::File`]) -> `check::check` (AST -> [`model::Model`]) ->
//! `graph` (mode graph, Zeno cycles, DOT) -> `estimate` (state-space size) -> `lower` (kernel
//! IR) -> `jit` (cranelift kernels) or `interp` (the reference interpreter).

#![forbid(unsafe_code)]
// Diagnostics are returned by value on the error path of a few small functions; they are
// built once per failure, so their size does not matter.
#![allow(clippy::result_large_err)]

pub mod ast;
pub mod behavior;
pub mod check;
pub mod diagnostic;
pub mod dynamics;
pub mod estimate;
pub mod flow;
pub mod graph;
pub mod interval;
pub mod model;
pub mod parser;
pub mod prism;
pub mod render;
pub mod simulate;

pub use hybridc_ir::{eval, span};

use diagnostic::Diagnostic;

/// The front end's result: the AST and checked model (when there is no error) and every
/// diagnostic found.
pub struct Front {
    /// The parsed file, unless the text does not parse.
    pub ast: Option<ast::File>,
    /// The checked model, unless there is an error.
    pub model: Option<model::Model>,
    /// All diagnostics, errors and warnings.
    pub diagnostics: Vec<Diagnostic>,
    /// Seconds spent parsing and checking (graph and size estimate included).
    pub seconds: (f64, f64),
}

/// Runs the front end: parse, check, mode graph, size estimate.
pub fn front_end(source: &str, overrides: &[check::Override], memory_budget: u128) -> Front {
    let start = std::time::Instant::now();
    let (ast, mut diagnostics) = parser::parse(source);
    let parsed = start.elapsed().as_secs_f64();
    let Some(file) = ast else {
        return Front {
            ast: None,
            model: None,
            diagnostics,
            seconds: (parsed, 0.0),
        };
    };
    let (model, check_diags) = check::check(&file, overrides);
    diagnostics.extend(check_diags);
    let model = model.and_then(|m| match estimate::check_size(&m, memory_budget) {
        Some(d) => {
            diagnostics.push(d);
            None
        }
        None => Some(m),
    });
    Front {
        ast: Some(file),
        model,
        diagnostics,
        seconds: (parsed, start.elapsed().as_secs_f64() - parsed),
    }
}

/// Decodes a file's bytes as source text, or says where it is not text.
pub fn decode(bytes: &[u8]) -> Result<&str, Diagnostic> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        Diagnostic::error(
            diagnostic::codes::NOT_TEXT,
            format!("the file is not UTF-8 text (invalid byte at offset {at})"),
            span::Span::new(at, at),
        )
        .with_label("not UTF-8")
        .with_help("a .hyb file is UTF-8 text")
    })
}
pub mod learn;
pub mod lower;
