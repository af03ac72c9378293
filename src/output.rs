//! Standard output and standard error, written without panicking.
//!
//! Input: text. Output: the text on stdout ([`Out`], [`print()`]) or stderr ([`stderr`],
//! [`warn`]). Invariants: stdout is written through one explicit, flushed write whose failure
//! becomes a [`Failure`]: a closed pipe is [`Failure::ClosedOutput`] (a quiet exit 0), any
//! other error [`Failure::Io`] (exit 2); a failure to write stderr is ignored, since there is
//! nowhere left to report it. No `print!`-family macro is used in the binary.

use crate::failure::Failure;
use std::io::{ErrorKind, IsTerminal, Write};

/// The failure of a write to standard output.
pub fn stdout_failure(e: std::io::Error) -> Failure {
    if e.kind() == ErrorKind::BrokenPipe {
        Failure::ClosedOutput
    } else {
        Failure::Io(format!("cannot write to standard output: {e}"))
    }
}

/// Writes the text to standard output and flushes it.
pub fn print(text: &str) -> Result<(), Failure> {
    let mut lock = std::io::stdout().lock();
    lock.write_all(text.as_bytes())
        .and_then(|()| lock.flush())
        .map_err(stdout_failure)
}

/// Writes the text to standard error; a failure is ignored (nowhere is left to report it).
pub fn stderr(text: &str) {
    let mut lock = std::io::stderr().lock();
    let _ = lock.write_all(text.as_bytes()).and_then(|()| lock.flush());
}

/// Writes `warning: MESSAGE` to standard error.
pub fn warn(message: impl std::fmt::Display) {
    stderr(&format!("warning: {message}\n"));
}

/// True when standard error is a terminal (colour, progress bars).
pub fn stderr_is_terminal() -> bool {
    std::io::stderr().is_terminal()
}

/// The text a command prints, built in memory and written once by [`Out::print`].
#[derive(Default)]
pub struct Out(String);

impl Out {
    /// An empty text.
    pub fn new() -> Out {
        Out::default()
    }

    /// Appends one formatted line (see [`outln!`]).
    pub fn line(&mut self, args: std::fmt::Arguments<'_>) {
        use std::fmt::Write as _;
        // Formatting into a String fails only when a Display impl does; none of ours do.
        let _ = self.0.write_fmt(args);
        self.0.push('\n');
    }

    /// Appends text as it is.
    pub fn text(&mut self, text: &str) {
        self.0.push_str(text);
    }

    /// The text so far (a report repeats it).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Writes the text to standard output.
    pub fn print(self) -> Result<(), Failure> {
        print(&self.0)
    }
}

/// Appends one line to an [`Out`]: `outln!(out, "states {}", n)`.
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {
        $out.line(format_args!($($arg)*))
    };
}
pub(crate) use outln;

/// Checks, before long work starts, that files can be written under `dir`: creates it where
/// it is missing, then writes and removes an empty probe file. A run whose `--out` cannot be
/// written fails at once instead of after its solve, which would be lost.
pub fn writable_dir(dir: &std::path::Path) -> Result<(), Failure> {
    let probe = dir.join(".hybridc-write-check");
    std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&probe, b""))
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| {
            Failure::Io(format!(
                "cannot write {}: {e} (checked before the work starts)",
                dir.display()
            ))
        })
}
