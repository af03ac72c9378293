//! `hybridc export prism`: the discretized model in the PRISM language, with its properties,
//! for Storm or PRISM.

use crate::cli::{self, ModelArgs};
use crate::failure::Failure;
use crate::output::{Out, outln};
use clap::ValueEnum;
use hybridc_compiler::model::Use;
use hybridc_compiler::prism::{self, PrismExport};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum ExportFormat {
    /// The PRISM language (Storm, PRISM).
    Prism,
}

/// Where `hybridc export` writes (stdout when neither is given).
#[derive(clap::Args, Clone)]
pub struct ExportArgs {
    /// Output file; the properties go beside it with the extension `.props`.
    #[arg(short = 'o', long = "output", conflicts_with = "out")]
    output: Option<PathBuf>,
    /// Write SYSTEM.prism and SYSTEM.props here (SYSTEM: the model's `system` name).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The choice set to export in place of the model's `use`: `actions` or `all` (the same
    /// primitive model); `behaviors` cannot be exported.
    #[arg(long = "use", value_enum, value_name = "SET")]
    use_: Option<cli::UseArg>,
}

/// Runs `hybridc export FORMAT`.
pub fn export(format: ExportFormat, args: &ModelArgs, to: &ExportArgs) -> Result<(), Failure> {
    let ExportFormat::Prism = format;
    let (mut session, checked) = cli::open(args)?;
    let model = &checked.model;
    // The export covers primitive choices only. Planning over actions and behaviors together
    // has the optimum of the actions alone (a behavior is a policy over them), so `use all`
    // exports the actions; `use behaviors` restricts the planner to the behaviors, a problem
    // PRISM's language cannot state, and is refused rather than exported as another problem.
    let use_ = cli::UseArg::or_model(to.use_, model);
    if use_ == Use::Behaviors {
        return Err(Failure::Model(format!(
            "cannot export {} to PRISM: it plans over behaviors only (`use behaviors`), whose \
             runs PRISM cannot state as actions; `--use actions` (or `all`, the same optimum) \
             exports the primitive model, a different problem whose optimum is at least as \
             good as the behaviors' one",
            session.name()
        )));
    }
    let use_ = if model.behaviors.is_empty() {
        use_
    } else {
        Use::Actions
    };
    let ir = session.lower(model, use_)?;
    let export = prism::export_with(&ir, crate::results::precision())
        .map_err(|e| Failure::Model(format!("cannot export {} to PRISM: {e}", session.name())))?;
    let model_path = match (&to.output, &to.out) {
        (Some(file), _) => file.clone(),
        (None, Some(dir)) => {
            std::fs::create_dir_all(dir)
                .map_err(|e| Failure::Io(format!("cannot write {}: {e}", dir.display())))?;
            dir.join(format!("{}.prism", model.name))
        }
        (None, None) => {
            let mut out = Out::new();
            out.text(&export.model);
            out.text(&format!("// properties\n// {}", export.properties));
            return out.print();
        }
    };
    write_files(&model_path, &export)
}

/// Writes the model to `path` and the properties beside it (`.props`).
fn write_files(path: &Path, export: &PrismExport) -> Result<(), Failure> {
    let props = path.with_extension("props");
    std::fs::write(path, &export.model)
        .and_then(|()| std::fs::write(&props, &export.properties))
        .map_err(|e| Failure::Io(format!("cannot write {}: {e}", path.display())))?;
    let mut out = Out::new();
    outln!(out, "wrote {} and {}", path.display(), props.display());
    out.print()
}
