//! The `hybridc` command line: reads files, runs the compiler and runtime, writes results.
//!
//! Input: command-line arguments. Output: text on stdout/stderr, files under `--out`, and the
//! exit code: 0 success (warnings allowed), 1 the model is wrong (diagnostics printed), 2 usage
//! or I/O error. All IO of the project happens here; the compiler and runtime crates do none.

mod cli;
mod learn;
mod run;
mod simulate;

fn main() {
    // The front end recurses over expressions; a large stack keeps deep (but bounded) input
    // from overflowing the default 8 MiB main-thread stack.
    let worker = std::thread::Builder::new()
        .name("hybridc".into())
        .stack_size(512 << 20)
        .spawn(cli::main);
    let code = match worker {
        Ok(handle) => handle.join().unwrap_or(101),
        Err(e) => {
            eprintln!("error: cannot start the compiler thread: {e}");
            2
        }
    };
    std::process::exit(code);
}
