//! The hybridc compiler: `.hyb` text to a checked model, its mode graph and its kernels.
//!
//! Stages, one folder each (each a function from one form to the next plus diagnostics):
//! [`front`] (`parser::parse`: text -> [`ast::File`]; `check::check`: AST ->
//! [`model::Model`]) -> [`analysis`] (`graph`: mode graph, Zeno cycles, DOT; `estimate`:
//! state-space size) -> [`lower`] (the kernel IR of `hybridc-ir`) -> `hybridc-jit` (cranelift
//! kernels) or `hybridc_ir::interp` (the reference interpreter); [`pipeline`] chains them for
//! the CLI. The stage modules are re-exported at the crate root (`hybridc_compiler::model`).

#![forbid(unsafe_code)]
// Diagnostics are returned by value on the error path of a few small functions; they are
// built once per failure, so their size does not matter.
#![allow(clippy::result_large_err)]

pub mod analysis;
pub mod back;
pub mod diagnostic;
pub mod front;
pub mod pipeline;
pub mod render;

pub use analysis::{chains, dynamics, estimate, graph, interval};
pub use back::{behavior, learn, prism, shoot, simulate};
pub use front::{ast, check, model, parser};
pub use hybridc_ir::{eval, span};

use diagnostic::Diagnostic;

/// The front end's result: the AST and checked model (when there is no error) and every
/// diagnostic found.
pub struct Front {
    /// The parsed file, unless the text does not parse.
    pub ast: Option<ast::File>,
    /// The checked model, unless there is an error.
    pub model: Option<model::Model>,
    /// The model lowered for its own `use` setting (so that `check` reports what `run` would
    /// refuse, H0039, and the lowering warnings), unless there is an error.
    pub ir: Option<lower::KernelIr>,
    /// All diagnostics, errors and warnings.
    pub diagnostics: Vec<Diagnostic>,
    /// Seconds spent parsing and checking (graph and size estimate included).
    pub seconds: (f64, f64),
}

/// Runs the front end: parse, check, mode graph, the laws of `lqr` behaviors, size estimate,
/// and lowering for the model's own `use` setting.
pub fn front_end(source: &str, overrides: &[check::Override], memory_budget: u128) -> Front {
    let start = std::time::Instant::now();
    let (ast, mut diagnostics) = parser::parse(source);
    let parsed = start.elapsed().as_secs_f64();
    let Some(file) = ast else {
        return Front {
            ast: None,
            model: None,
            ir: None,
            diagnostics,
            seconds: (parsed, 0.0),
        };
    };
    let (model, mut check_diags) = check::check(&file, overrides);
    // The mode graph's diagnostics (unreachable modes, Zeno cycles) join the checker's, in
    // source order.
    if let Some(m) = &model {
        check_diags.extend(graph::ModeGraph::new(m).diagnostics(m));
        check_diags.sort_by_key(|d| (d.span.start, d.span.end));
    }
    let model = model.filter(|_| !diagnostic::has_errors(&check_diags));
    diagnostics.extend(check_diags);
    // The laws of `lqr` behaviors: derived before anything reads the behaviors' laws.
    let model = model.and_then(|mut m| {
        let derived = analysis::lqr::derive_laws(&mut m);
        let failed = diagnostic::has_errors(&derived);
        diagnostics.extend(derived);
        (!failed).then_some(m)
    });
    let model = model.and_then(|m| match estimate::check_size(&m, memory_budget) {
        Some(d) => {
            diagnostics.push(d);
            None
        }
        None => Some(m),
    });
    let ir = model
        .as_ref()
        .and_then(|m| match lower::lower(m, m.solve.use_) {
            Ok(ir) => {
                let dt_line = solve_setting_span(&file, "dt");
                diagnostics.extend(lower::warnings(m, &ir).into_iter().map(|mut d| {
                    if d.code == diagnostic::codes::SMALL_STEP
                        && let Some(span) = dt_line
                    {
                        d.span = span;
                        d.label = "this time step".into();
                    }
                    d
                }));
                Some(ir)
            }
            Err(e) => {
                diagnostics.push(e.diagnostic());
                None
            }
        });
    let model = model.filter(|_| ir.is_some());
    Front {
        ast: Some(file),
        model,
        ir,
        diagnostics,
        seconds: (parsed, start.elapsed().as_secs_f64() - parsed),
    }
}

/// The line of setting `name` in the file's `solve` block, if it has one.
fn solve_setting_span(file: &ast::File, name: &str) -> Option<span::Span> {
    file.items.iter().find_map(|item| match &item.kind {
        ast::ItemKind::Solve(settings) => settings
            .iter()
            .find(|s| s.name.name == name)
            .map(|s| s.span),
        _ => None,
    })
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
pub mod lower;
