//! `hybridc emit`: one stage's product as stable text (the graph as DOT).

use crate::cli::{self, ModelArgs};
use crate::failure::Failure;
use crate::output;
use clap::ValueEnum;
use hybridc_compiler::{ast, graph, model};

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum Stage {
    /// The syntax tree.
    Ast,
    /// The checked model.
    Model,
    /// The mode graph as DOT.
    Graph,
    /// The kernel IR.
    Kernel,
    /// The CLIF of the compiled kernels (checked by cranelift's verifier).
    Clif,
}

/// Runs `hybridc emit STAGE`: the text on stdout.
pub fn emit(stage: Stage, args: &ModelArgs) -> Result<(), Failure> {
    let (mut session, checked) = cli::open(args)?;
    let model = &checked.model;
    let text = match stage {
        Stage::Ast => ast::print_file(&checked.ast),
        Stage::Model => model::print_model(model),
        Stage::Graph => graph::ModeGraph::new(model).to_dot(model),
        Stage::Kernel => hybridc_ir::print::print_kernel(&session.lower(model, model.solve.use_)?),
        Stage::Clif => {
            let ir = session.lower(model, model.solve.use_)?;
            session.compile_with_clif(ir)?.clif().to_string()
        }
    };
    output::print(&text)
}
