//! The one error exit: every way a command can fail, and the one place where a failure becomes
//! a message on stderr and an exit code.
//!
//! Input: the result of a command. Output: the exit code, after writing the failure's message.
//! The contract (README, "Commands"): 0 success, warnings allowed, and also when the reader of
//! stdout closes it early (`hybridc emit clif ... | head`); 1 the model is wrong or cannot be
//! compiled, solved, learned or simulated; 2 usage or I/O error (also a view, `table` or `plot`,
//! that does not apply to the model); 3 `run` (or a view) stopped by the iteration limit before the
//! tolerance, or `run` by Ctrl-C (its last iterate reported and written).
//! Invariant: nothing else in the binary picks an exit code or prints an `error:` line.

use crate::output;

/// Why a command stopped.
#[derive(Debug)]
pub enum Failure {
    /// The command line does not parse, or asks for help or the version (clap's own text).
    Args(clap::Error),
    /// A value on the command line is wrong.
    Usage(String),
    /// The model is wrong; its diagnostics have been written already.
    Diagnosed,
    /// The model cannot be compiled, solved, learned or simulated, for the reason given.
    Model(String),
    /// Reading or writing a file or standard output failed (the message names which).
    Io(String),
    /// The solve reached its iteration limit first (or was interrupted by Ctrl-C); its last
    /// iterate was reported and
    /// written (`"converged": false`), and the message says how far it got.
    Unconverged(String),
    /// The reader of standard output closed it: the command stops without a word.
    ClosedOutput,
}

impl Failure {
    /// The exit code of this failure.
    pub fn code(&self) -> i32 {
        match self {
            Failure::Args(e) if !e.use_stderr() => 0,
            Failure::ClosedOutput => 0,
            Failure::Diagnosed | Failure::Model(_) => 1,
            Failure::Args(_) | Failure::Usage(_) | Failure::Io(_) => 2,
            Failure::Unconverged(_) => 3,
        }
    }
}

/// Writes what went wrong to stderr (never failing: a full stderr leaves only the exit code to
/// say it) and returns the exit code of the result.
pub fn exit_code(result: Result<(), Failure>) -> i32 {
    let failure = match result {
        Ok(()) => return 0,
        Err(f) => f,
    };
    match &failure {
        Failure::Args(e) => {
            // Help and version go to stdout: a failure to write them is an I/O error like any
            // other write to stdout.
            if let Err(io) = e.print()
                && !e.use_stderr()
            {
                return exit_code(Err(output::stdout_failure(io)));
            }
        }
        Failure::Usage(m) | Failure::Model(m) | Failure::Io(m) | Failure::Unconverged(m) => {
            output::stderr(&format!("error: {m}\n"));
        }
        Failure::Diagnosed | Failure::ClosedOutput => {}
    }
    failure.code()
}
