//! `hybridc check`: the front end's diagnostics only.

use crate::cli::{self, ModelArgs};
use crate::failure::Failure;
use crate::output::{Out, outln};

/// Runs `hybridc check`: the diagnostics on stderr, `FILE: ok` (with the count of warnings)
/// on stdout.
pub fn check(args: &ModelArgs) -> Result<(), Failure> {
    let (session, _) = cli::open(args)?;
    let mut out = Out::new();
    match session.warnings() {
        0 => outln!(out, "{}: ok", session.name()),
        1 => outln!(out, "{}: ok, 1 warning", session.name()),
        n => outln!(out, "{}: ok, {n} warnings", session.name()),
    }
    out.print()
}
