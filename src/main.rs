//! The `hybridc` command line: reads files, runs the compiler and runtime, writes results.
//!
//! Input: command-line arguments. Output: text on stdout/stderr, files under `--out`, and the
//! exit code: 0 success (warnings allowed; also when the reader of stdout closes it early), 1
//! the model is wrong (diagnostics printed), 2 usage or I/O error, 3 `run` stopped by its
//! iteration limit (last iterate written). All IO of the project
//! happens here; the compiler and runtime crates do none.
//!
//! Modules: `commands` (the command line and one module per command) uses the shared
//! modules `cli` (model arguments, opening a model through the compiler's pipeline),
//! `results` (state sets, `values.csv`), `output` (stdout and stderr), `progress`
//! (`--progress`, `--quiet`: the progress of long work on stderr), `failure` (the one mapping
//! from failures to exit codes) and `plot` (the views of a solution: tables, figures).

// No unsafe code, except the one allocator setting in `return_large_blocks`.
#![deny(unsafe_code)]

mod cli;
mod commands;
mod failure;
mod output;
mod plot;
mod progress;
mod results;

fn main() {
    return_large_blocks();
    // The front end recurses over expressions; a large stack keeps deep (but bounded) input
    // from overflowing the default 8 MiB main-thread stack.
    let worker = std::thread::Builder::new()
        .name("hybridc".into())
        .stack_size(512 << 20)
        .spawn(|| failure::exit_code(commands::main()));
    let code = match worker {
        Ok(handle) => handle.join().unwrap_or(101),
        Err(e) => failure::exit_code(Err(failure::Failure::Io(format!(
            "cannot start the compiler thread: {e}"
        )))),
    };
    std::process::exit(code);
}

/// Makes glibc map every block of 128 KiB or more on its own and unmap it when freed. By
/// default glibc raises that threshold after the first large block is freed (up to 32 MiB),
/// so that the per-state vectors of a solve's later phases are served from memory the
/// process keeps: on the slip grid of 10^6 states that kept the peak about 7 MiB above the
/// live data. The solvers allocate few, large blocks, so mapping them costs nothing
/// measurable.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn return_large_blocks() {
    // SAFETY: `mallopt` only sets an allocator parameter; it is called before any other
    // thread starts, and a rejected value (return 0) leaves the default in place.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn return_large_blocks() {}
