//! `hybridc fmt` on every example and every file of the diagnostics corpus: a file that parses
//! is formatted without loss (the same syntax tree, spans aside; the same comments; for the
//! examples, the same compiled kernel, as `emit kernel` prints it), formatting is idempotent,
//! and the command's modes (`--check`, `--stdout`, in place) and refusals behave as documented.

mod common;

use common::hybridc;
use hybridc_compiler::front::format::{FormatError, format};
use hybridc_compiler::parser;
use std::path::{Path, PathBuf};

/// Every `.hyb` file of `examples/` and `tests/diagnostics/`, sorted.
fn corpus() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<PathBuf> = ["examples", "tests/diagnostics"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root.join(d)).expect("corpus folder"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "hyb"))
        .collect();
    files.sort();
    files
}

/// The syntax tree's debug text without its spans (written here independently of the
/// formatter's own check).
fn tree(source: &str) -> Option<String> {
    let (file, _) = parser::parse(source);
    let text = format!("{:?}", file?);
    let mut out = String::new();
    for (i, part) in text.split("Span {").enumerate() {
        if i == 0 {
            out.push_str(part);
        } else {
            out.push_str(part.split_once('}').map_or("", |(_, rest)| rest));
        }
    }
    Some(out)
}

/// The comments of a text (`//` to the end of the line; the corpus has no `//` elsewhere).
fn comments(source: &str) -> Vec<&str> {
    source
        .lines()
        .filter_map(|l| l.find("//").map(|i| &l[i..]))
        .collect()
}

#[test]
fn every_file_that_parses_is_formatted_without_loss_and_idempotently() {
    // The parser (and the trees' debug text) recurse as deep as the nesting limit allows, as
    // on the binary's own 512 MiB stack; `70_nesting_at_limit.hyb` needs more than 2 MiB.
    std::thread::Builder::new()
        .stack_size(512 << 20)
        .spawn(format_the_corpus)
        .expect("thread")
        .join()
        .expect("the corpus formats");
}

fn format_the_corpus() {
    let (mut formatted, mut refused) = (0, 0);
    for path in corpus() {
        let name = path.display().to_string();
        let Ok(source) = std::fs::read_to_string(&path) else {
            continue; // the corpus's invalid UTF-8 file: the command refuses it (tested below)
        };
        match format(&source) {
            Ok(out) => {
                formatted += 1;
                assert_eq!(tree(&out), tree(&source), "{name}: the syntax tree changed");
                assert_eq!(
                    comments(&out),
                    comments(&source),
                    "{name}: comments changed"
                );
                assert_eq!(format(&out).as_ref(), Ok(&out), "{name}: not idempotent");
                assert!(
                    !out.lines().any(|l| l.ends_with(' ')),
                    "{name}: trailing spaces"
                );
            }
            Err(FormatError::Syntax(d)) => {
                refused += 1;
                assert!(tree(&source).is_none() && !d.is_empty(), "{name}");
            }
            Err(FormatError::Unsafe(why)) => panic!("{name}: {why}"),
        }
    }
    // The examples and most of the corpus parse (its syntax-error files do not).
    assert!(formatted >= 60, "{formatted} formatted, {refused} refused");
    assert!(refused >= 5, "{refused} refused");
}

#[test]
fn formatted_examples_compile_to_the_same_kernel() {
    let dir = tempfile::tempdir().expect("tempdir");
    for name in common::EXAMPLES {
        let path = format!("{}/examples/{name}.hyb", env!("CARGO_MANIFEST_DIR"));
        let tidy = dir.path().join(format!("{name}.hyb"));
        std::fs::write(&tidy, format(&common::example(name)).expect(name)).expect("write");
        let tidy = tidy.to_str().expect("path");
        let (a, b) = (
            hybridc(&["emit", "kernel", &path]),
            hybridc(&["emit", "kernel", tidy]),
        );
        assert_eq!(a.status.code(), Some(0), "{name}");
        assert_eq!(a.stdout, b.stdout, "{name}: the kernel changed");
    }
}

#[test]
fn check_stdout_in_place_and_refusals() {
    let dir = tempfile::tempdir().expect("tempdir");
    let messy =
        "system  s\nstate n :int in 0..3\ntarget n==3   // done\naction up{n:=n+1} cost 1\n";
    let tidy = "system s\nstate n: int in 0..3\ntarget n == 3   // done\naction up { n := n + 1 } cost 1\n";
    let p = dir.path().join("m.hyb");
    std::fs::write(&p, messy).expect("write");
    let p = p.to_str().expect("path");
    // --check changes nothing and fails; --stdout prints the layout.
    let o = hybridc(&["fmt", "--check", p]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("not in the canonical layout"));
    assert_eq!(std::fs::read_to_string(p).expect("read"), messy);
    let o = hybridc(&["fmt", "--stdout", p]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(String::from_utf8_lossy(&o.stdout), tidy);
    // In place, then --check passes.
    assert_eq!(hybridc(&["fmt", p]).status.code(), Some(0));
    assert_eq!(std::fs::read_to_string(p).expect("read"), tidy);
    assert_eq!(hybridc(&["fmt", "--check", p]).status.code(), Some(0));
    // A syntax error: diagnostics, exit 1, the file untouched.
    let bad = dir.path().join("bad.hyb");
    std::fs::write(&bad, "system\nstate x int\n").expect("write");
    let bad = bad.to_str().expect("path");
    let o = hybridc(&["fmt", bad]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("Error"),
        "{o:?}"
    );
    assert_eq!(
        std::fs::read_to_string(bad).expect("read"),
        "system\nstate x int\n"
    );
    // Not UTF-8, and a missing file: exit 2.
    let raw = dir.path().join("raw.hyb");
    std::fs::write(&raw, [0xff, 0xfe, b'\n']).expect("write");
    assert_eq!(
        hybridc(&["fmt", raw.to_str().expect("path")]).status.code(),
        Some(2)
    );
    assert_eq!(
        hybridc(&["fmt", "/nonexistent/x.hyb"]).status.code(),
        Some(2)
    );
}
