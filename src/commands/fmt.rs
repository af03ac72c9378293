//! `hybridc fmt`: rewrites `.hyb` files in the canonical layout (`compiler::front::format`).
//!
//! Input: file names, `--check`, `--stdout`. Output: each file rewritten in place (only when
//! its layout changes), or with `--check` the names of the files that are not in the layout
//! (exit 1 when there is one), or with `--stdout` the formatted text. Invariant: a file that
//! does not parse, or whose layout would not keep its syntax tree and comments, is never
//! written: its diagnostics go to stderr and the command exits 1.

use std::path::PathBuf;

use hybridc_compiler::front::format::{FormatError, format};
use hybridc_compiler::render;

use crate::failure::Failure;
use crate::output::{self, Out, outln};

/// The arguments of `hybridc fmt`.
#[derive(clap::Args)]
pub struct FmtArgs {
    /// The `.hyb` files to format.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Change nothing: list the files that are not in the canonical layout (exit 1 if any).
    #[arg(long, conflicts_with = "stdout")]
    check: bool,
    /// Print the formatted text instead of rewriting the file.
    #[arg(long)]
    stdout: bool,
}

/// Runs `hybridc fmt`.
pub fn fmt(args: &FmtArgs) -> Result<(), Failure> {
    let mut out = Out::new();
    let mut failed = false;
    for path in &args.files {
        let name = path.display().to_string();
        let bytes =
            std::fs::read(path).map_err(|e| Failure::Io(format!("cannot read {name}: {e}")))?;
        let Ok(source) = String::from_utf8(bytes) else {
            return Err(Failure::Usage(format!("{name} is not UTF-8 text")));
        };
        let formatted = match format(&source) {
            Ok(f) => f,
            Err(FormatError::Syntax(diagnostics)) => {
                let color = output::stderr_is_terminal();
                output::stderr(&render::render(&diagnostics, &name, &source, color));
                failed = true;
                continue;
            }
            Err(FormatError::Unsafe(why)) => {
                output::stderr(&format!("error: {name}: {why}\n"));
                failed = true;
                continue;
            }
        };
        if args.stdout {
            out.text(&formatted);
        } else if args.check {
            if formatted != source {
                outln!(out, "{name}: not in the canonical layout");
                failed = true;
            }
        } else if formatted != source {
            std::fs::write(path, &formatted)
                .map_err(|e| Failure::Io(format!("cannot write {name}: {e}")))?;
            outln!(out, "{name}: formatted");
        }
    }
    out.print()?;
    if failed {
        Err(Failure::Diagnosed)
    } else {
        Ok(())
    }
}
