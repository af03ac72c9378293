//! The pipeline: one source file taken through decode, parse, check, mode graph, size
//! estimate, lowering and code generation, as one API that every command of the CLI calls.
//!
//! Input: a file's name and bytes ([`Pipeline::new`]), then the command line's `--set`
//! overrides and memory budget ([`Pipeline::front_end`]), the choice set to lower for
//! ([`Pipeline::lower`]), and the IR to compile ([`Pipeline::compile`]).
//! Output: each stage's product by value ([`Checked`], [`KernelIr`], [`CompiledKernel`]), so a
//! command holds the products it needs side by side while the pipeline keeps the source, every
//! diagnostic found so far and the time each stage took.
//!
//! Invariants:
//! - A stage runs only on the product of the stage before it (the types enforce the order: no
//!   model without a front end that found no error, no kernel without an IR).
//! - `Err(Halt::Diagnosed)` means at least one error is among [`Pipeline::diagnostics`]; a
//!   failure of a stage is always said there, never only in the return value, except
//!   [`Halt::Codegen`] (a cranelift failure is a bug of `hybridc`, with no place in the source).
//! - Lowering errors ([`LowerError`](crate::lower::LowerError)) become diagnostics with the code
//!   [`codes::UNSUPPORTED`] (H0039), so every command reports them in the same form.
//! - Diagnostics are only appended, in the order found; [`Pipeline::render_new`] renders each
//!   one exactly once, so a caller reporting after every stage never repeats itself.
//! - The pipeline does no IO: reading files and writing text is the caller's.

use crate::check::Override;
use crate::diagnostic::{Diagnostic, Severity, codes, has_errors};
use crate::lower::{self, KernelIr};
use crate::model::{Model, Use};
use crate::{ast, render};
use hybridc_jit::{CodegenError, CompiledKernel};
use std::time::Instant;

/// The product of the front end: the syntax tree and the checked model, which has no error.
pub struct Checked {
    /// The parsed file.
    pub ast: ast::File,
    /// The checked model (typed, resolved, folded; its size within the budget).
    pub model: Model,
}

/// Why a stage stopped.
#[derive(Debug)]
pub enum Halt {
    /// The model has an error, among the pipeline's diagnostics.
    Diagnosed,
    /// Cranelift could not compile the kernels (a bug of `hybridc`, reported rather than
    /// hidden).
    Codegen(CodegenError),
}

impl std::fmt::Display for Halt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Halt::Diagnosed => f.write_str("the model has errors"),
            Halt::Codegen(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for Halt {}

/// Seconds spent in each stage so far (0 for a stage that has not run).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Seconds {
    /// Parsing (the pre-scan included).
    pub parse: f64,
    /// Checking, the mode graph and the size estimate.
    pub check: f64,
    /// Lowering to the kernel IR (the last call).
    pub lower: f64,
    /// Code generation (the last call).
    pub compile: f64,
}

/// One source file on its way through the stages: the text, the diagnostics so far and the
/// time each stage took.
pub struct Pipeline {
    name: String,
    text: String,
    /// False when the bytes are not UTF-8 (`text` is then a lossy copy, only for rendering).
    decoded: bool,
    diagnostics: Vec<Diagnostic>,
    /// How many diagnostics [`Pipeline::render_new`] has rendered.
    rendered: usize,
    seconds: Seconds,
    /// The front end's lowering, for the model's own `use` setting.
    lowered: Option<(Use, KernelIr)>,
    /// The choice set of the front end's lowering once it has been handed over: its warnings
    /// are already reported.
    front_use: Option<Use>,
    /// The memory budget the front end was given (the size estimate for another `use`).
    budget: u128,
}

impl Pipeline {
    /// Starts a pipeline on a file's bytes; `name` is how diagnostics name the file. Bytes that
    /// are not UTF-8 give an error diagnostic (H0005) and a pipeline whose front end stops.
    pub fn new(name: impl Into<String>, bytes: &[u8]) -> Pipeline {
        let (text, decoded, diagnostics) = match crate::decode(bytes) {
            Ok(t) => (t.to_string(), true, Vec::new()),
            Err(d) => (String::from_utf8_lossy(bytes).into_owned(), false, vec![d]),
        };
        Pipeline {
            lowered: None,
            front_use: None,
            budget: crate::estimate::DEFAULT_BUDGET,
            name: name.into(),
            text,
            decoded,
            diagnostics,
            rendered: 0,
            seconds: Seconds::default(),
        }
    }

    /// The file's name as given to [`Pipeline::new`].
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The source text (lossy when the file is not UTF-8).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Every diagnostic found so far, errors and warnings, in the order found.
    pub fn diagnostics(&self) -> &[Diagnostic] {
        &self.diagnostics
    }

    /// True when a diagnostic so far is an error.
    pub fn has_errors(&self) -> bool {
        has_errors(&self.diagnostics)
    }

    /// How many of the diagnostics so far are warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics
            .iter()
            .filter(|d| d.severity == Severity::Warning)
            .count()
    }

    /// Seconds spent in each stage so far.
    pub fn seconds(&self) -> Seconds {
        self.seconds
    }

    /// Renders the diagnostics found since the last call (empty when there are none), with
    /// colour when asked for.
    pub fn render_new(&mut self, color: bool) -> String {
        let new = &self.diagnostics[self.rendered..];
        self.rendered = self.diagnostics.len();
        if new.is_empty() {
            return String::new();
        }
        render::render(new, &self.name, &self.text, color)
    }

    /// Parse, check, mode graph and size estimate (with the `--set` overrides and the memory
    /// budget in bytes). The model comes back only when none of the diagnostics is an error.
    pub fn front_end(
        &mut self,
        overrides: &[Override],
        memory_budget: u128,
    ) -> Result<Checked, Halt> {
        if !self.decoded {
            return Err(Halt::Diagnosed);
        }
        self.budget = memory_budget;
        let front = crate::front_end(&self.text, overrides, memory_budget);
        // One diagnostic per cause (the checker's are grouped already; so are the graph's,
        // the estimate's and lowering's warnings here).
        self.diagnostics
            .extend(crate::diagnostic::group_repeats(front.diagnostics));
        self.seconds.parse = front.seconds.0;
        self.seconds.check = front.seconds.1;
        self.lowered = front
            .model
            .as_ref()
            .zip(front.ir)
            .map(|(m, ir)| (m.solve.use_, ir));
        match (front.ast, front.model) {
            (Some(ast), Some(model)) if !self.has_errors() => Ok(Checked { ast, model }),
            _ => Err(Halt::Diagnosed),
        }
    }

    /// Lowers the model for planning with `use_`. A construct this version cannot lower is an
    /// error diagnostic with the code H0039. The front end already lowered the model for its
    /// own `use` setting (and reported the warnings, W0003-W0005); for another `use` the
    /// warnings of that lowering are added here.
    pub fn lower(&mut self, model: &Model, use_: Use) -> Result<KernelIr, Halt> {
        // The front end's lowering is handed over, not copied (a flow model's IR is large);
        // lowering that choice set again would report its warnings a second time.
        let front_use = self.lowered.as_ref().map(|(u, _)| *u);
        if front_use == Some(use_)
            && let Some((_, ir)) = self.lowered.take()
        {
            self.front_use = Some(use_);
            return Ok(ir);
        }
        // Another choice set has its own size (behavior steps, the planning table).
        if let Some(d) = crate::estimate::check_size_for(model, use_, self.budget) {
            self.diagnostics.push(d);
            return Err(Halt::Diagnosed);
        }
        let start = Instant::now();
        let lowered = lower::lower(model, use_);
        self.seconds.lower = start.elapsed().as_secs_f64();
        if let Ok(ir) = &lowered
            && self.front_use != Some(use_)
        {
            self.diagnostics
                .extend(crate::diagnostic::group_repeats(lower::warnings(model, ir)));
        }
        lowered.map_err(|e| {
            self.diagnostics.push(e.diagnostic());
            Halt::Diagnosed
        })
    }

    /// A run-time failure of the model that points at its source (a cost, probability or flow
    /// step that is not a finite number at some state), as an error diagnostic (H0040) at
    /// that expression; false, and nothing added, for one without a source position.
    pub fn runtime_error(&mut self, e: &hybridc_runtime::ModelError) -> bool {
        let Some((start, end)) = e.source else {
            return false;
        };
        self.diagnostics.push(
            Diagnostic::error(
                codes::NOT_FINITE,
                e.message.clone(),
                crate::span::Span::new(start, end),
            )
            .with_label("this is not a finite number there"),
        );
        true
    }

    /// Compiles the IR into native kernels with cranelift (the kernel keeps the IR:
    /// `kernel.interpreter().ir()`).
    pub fn compile(&mut self, ir: KernelIr) -> Result<CompiledKernel, Halt> {
        self.compile_as(ir, false)
    }

    /// Compiles the IR as [`Pipeline::compile`] does, keeping the CLIF text of the kernels
    /// (`kernel.clif()`, for `hybridc emit clif`).
    pub fn compile_with_clif(&mut self, ir: KernelIr) -> Result<CompiledKernel, Halt> {
        self.compile_as(ir, true)
    }

    fn compile_as(&mut self, ir: KernelIr, text: bool) -> Result<CompiledKernel, Halt> {
        let start = Instant::now();
        let compiled = if text {
            CompiledKernel::compile_with_clif(ir)
        } else {
            CompiledKernel::compile(ir)
        };
        self.seconds.compile = start.elapsed().as_secs_f64();
        compiled.map_err(Halt::Codegen)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str =
        "system s\nstate x: int in 0..3\ntarget x == 3\naction up { x := x + 1 } cost 1\n";

    fn budget() -> u128 {
        crate::estimate::DEFAULT_BUDGET
    }

    #[test]
    fn a_good_model_goes_through_every_stage() {
        let mut p = Pipeline::new("good.hyb", GOOD.as_bytes());
        let checked = p.front_end(&[], budget()).expect("checks");
        assert_eq!(checked.model.name, "s");
        let ir = p.lower(&checked.model, Use::Actions).expect("lowers");
        let kernel = p.compile_with_clif(ir).expect("compiles");
        assert!(!kernel.clif().is_empty());
        assert!(p.diagnostics().is_empty());
        assert_eq!(p.render_new(false), "");
    }

    #[test]
    fn bytes_that_are_not_text_stop_the_front_end_with_h0005() {
        let mut p = Pipeline::new("bin.hyb", &[0xff, 0xfe, 0x00]);
        assert!(matches!(p.front_end(&[], budget()), Err(Halt::Diagnosed)));
        assert!(p.has_errors());
        assert_eq!(p.diagnostics()[0].code, codes::NOT_TEXT);
        assert!(p.render_new(false).contains("H0005"));
    }

    #[test]
    fn a_lowering_error_is_an_h0039_diagnostic_rendered_once() {
        let mut p = Pipeline::new("good.hyb", GOOD.as_bytes());
        let checked = p.front_end(&[], budget()).expect("checks");
        assert_eq!(p.render_new(false), "");
        assert!(matches!(
            p.lower(&checked.model, Use::Behaviors),
            Err(Halt::Diagnosed)
        ));
        assert!(p.has_errors());
        assert_eq!(p.diagnostics()[0].code, codes::UNSUPPORTED);
        let text = p.render_new(false);
        assert!(
            text.contains("H0039") && text.contains("in this model"),
            "{text}"
        );
        assert_eq!(p.render_new(false), "");
    }

    #[test]
    fn a_model_error_gives_no_model_and_warnings_are_counted() {
        let mut p = Pipeline::new(
            "bad.hyb",
            b"system s\nstate x: int in 0..3\ntarget y == 3\n",
        );
        assert!(matches!(p.front_end(&[], budget()), Err(Halt::Diagnosed)));
        assert!(p.has_errors());
        let mut p = Pipeline::new("warn.hyb", b"system s\nstate x: int in 0..3\n");
        let _ = p.front_end(&[], budget());
        assert!(p.warnings() >= 1);
        assert_eq!(p.warnings(), p.diagnostics().len());
    }
}
