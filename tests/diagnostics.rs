//! The malformed-input corpus: every file under tests/diagnostics gets a snapshot of its
//! source and its rendered diagnostics, and the codes it produces must be exactly those its
//! `// expect:` header names.

mod common;

use hybridc_compiler::{self as compiler, render};
use std::collections::BTreeSet;

fn rendered(name: &str, bytes: &[u8]) -> (String, BTreeSet<String>) {
    let (diags, text) = match compiler::decode(bytes) {
        Ok(text) => (common::front(text).diagnostics, text.to_string()),
        Err(d) => (vec![d], String::from_utf8_lossy(bytes).into_owned()),
    };
    let codes = diags.iter().map(|d| d.code.to_string()).collect();
    (render::render(&diags, name, &text, false), codes)
}

fn expected(bytes: &[u8]) -> Option<BTreeSet<String>> {
    let text = String::from_utf8_lossy(bytes);
    let first = text
        .trim_start_matches('\u{feff}')
        .lines()
        .next()?
        .to_string();
    let rest = first.strip_prefix("// expect:")?;
    let list = rest.split('—').next().unwrap_or("");
    Some(
        list.split(',')
            .map(|c| c.trim().to_string())
            .filter(|c| !c.is_empty())
            .collect(),
    )
}

#[test]
fn corpus_snapshots_and_codes() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/diagnostics");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("corpus exists")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "hyb"))
        .collect();
    files.sort();
    assert!(files.len() >= 30, "at least 30 malformed inputs");
    let mut all_codes = BTreeSet::new();
    for path in files {
        let bytes = std::fs::read(&path).expect("readable");
        let name = format!(
            "tests/diagnostics/{}",
            path.file_name().and_then(|n| n.to_str()).expect("name")
        );
        // Deeply nested inputs recurse in the parser: run on a large stack, as the CLI does.
        let n2 = name.clone();
        let b2 = bytes.clone();
        let (out, codes) = std::thread::Builder::new()
            .stack_size(256 << 20)
            .spawn(move || rendered(&n2, &b2))
            .expect("thread")
            .join()
            .expect("no panic");
        assert!(!codes.is_empty(), "{name} produces no diagnostic");
        if let Some(want) = expected(&bytes) {
            assert_eq!(
                codes, want,
                "{name}: codes differ from its expect header\n{out}"
            );
        }
        all_codes.extend(codes);
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("stem")
            .to_string();
        let source = String::from_utf8_lossy(&bytes).replace('\0', "\\0");
        let mut settings = insta::Settings::clone_current();
        settings.set_prepend_module_to_snapshot(false);
        settings.set_snapshot_path("diagnostics/snapshots");
        settings.bind(|| {
            insta::assert_snapshot!(stem, format!("{source}\n----- diagnostics -----\n{out}"))
        });
    }
    // Every code the compiler can emit from a file is exercised (H0038 only comes from
    // `--set` and the other command-line overrides, tested in cli.rs).
    for code in [
        "H0001", "H0002", "H0003", "H0004", "H0005", "H0010", "H0011", "H0012", "H0013", "H0014",
        "H0015", "H0016", "H0017", "H0020", "H0021", "H0022", "H0023", "H0024", "H0025", "H0026",
        "H0027", "H0028", "H0030", "H0031", "H0032", "H0033", "H0034", "H0035", "H0036", "H0037",
        "H0039", "H0041", "W0001", "W0002",
    ] {
        assert!(all_codes.contains(code), "no corpus file produces {code}");
    }
}
