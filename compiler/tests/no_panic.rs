//! Property tests: no input — generated token soup or mutated examples — makes the front end
//! panic; every rejected input gets at least one diagnostic.

use hybridc_compiler::{estimate, front_end};
use proptest::prelude::*;

const TOKENS: &[&str] = &[
    "system",
    "s",
    "\n",
    ";",
    "state",
    "x",
    ":",
    "int",
    "real",
    "in",
    "0",
    "..",
    "10",
    "[",
    "]",
    ",",
    "(",
    ")",
    "{",
    "}",
    "mode",
    "m",
    "flow",
    "x'",
    "=",
    ":=",
    "+",
    "-",
    "*",
    "/",
    "^",
    "if",
    "then",
    "else",
    "action",
    "up",
    "when",
    "jump",
    "switch",
    "->",
    "cost",
    "reward",
    "target",
    "start",
    "forbid",
    "discount",
    "0.9",
    "1e400",
    "99999999999999999999",
    "behavior",
    "repeat",
    "until",
    "blocked",
    "solve",
    "grid",
    "method",
    "|",
    "0.5",
    "any",
    "one",
    "of",
    "&&",
    "||",
    "!",
    "==",
    "<",
    "sqrt",
    "/*",
    "*/",
    "//",
    "let",
    "const",
];

fn check_input(text: &str) {
    let f = front_end(text, &[], estimate::DEFAULT_BUDGET);
    if f.model.is_none() {
        assert!(
            !f.diagnostics.is_empty(),
            "rejected without a diagnostic: {text:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn token_soup_never_panics(toks in proptest::collection::vec(0..TOKENS.len(), 0..60)) {
        let text = std::iter::once("system s\n").chain(toks.iter().map(|&i| TOKENS[i])).collect::<Vec<_>>().join(" ");
        check_input(&text);
    }

    #[test]
    fn mutated_examples_never_panic(which in 0usize..6, edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 1..8)) {
        let names = ["peg_in_hole", "slip_grid", "thermostat", "bouncing_ball", "gearbox", "stairs"];
        let path = format!("{}/../examples/{}.hyb", env!("CARGO_MANIFEST_DIR"), names[which]);
        let mut bytes = std::fs::read(path).expect("example");
        for (pos, byte, op) in edits {
            if bytes.is_empty() { break; }
            let p = pos % bytes.len();
            match op {
                0 => { bytes.remove(p); }
                1 => bytes.insert(p, byte % 128),
                _ => bytes[p] = byte % 128,
            }
        }
        if let Ok(text) = std::str::from_utf8(&bytes) {
            check_input(text);
        }
    }
}
