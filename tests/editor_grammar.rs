//! The editor support in `editors/vscode` stays in step with the language: its files parse as
//! JSON, every reserved word of `grammar/hyb.pest` (and the words the checker recognises in
//! their places: `any`, `one`, `of`, `periodic`, `clamp`) is highlighted by the TextMate
//! grammar's keyword patterns, and every built-in function of `Func::ALL` by its function
//! pattern. A keyword added to the language without the grammar fails here.

use std::path::Path;

use hybridc_ir::expr::Func;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn json(path: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(root().join(path)).expect(path);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The words of every `\b(a|b|c)\b` alternation in the `match` patterns under `node`.
fn alternatives(node: &serde_json::Value, out: &mut Vec<String>) {
    match node {
        serde_json::Value::Object(map) => {
            if let Some(serde_json::Value::String(m)) = map.get("match")
                && let Some(start) = m.find("\\b(")
                && let Some(len) = m[start + 3..].find(')')
            {
                let inner = &m[start + 3..start + 3 + len];
                out.extend(inner.split('|').map(str::to_string));
            }
            map.values().for_each(|v| alternatives(v, out));
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| alternatives(v, out)),
        _ => {}
    }
}

/// The quoted words of the `keyword` rule of the pest grammar.
fn reserved_words() -> Vec<String> {
    let pest = std::fs::read_to_string(root().join("grammar/hyb.pest")).expect("hyb.pest");
    let start = pest.find("keyword = @{").expect("the keyword rule");
    let body = &pest[start..start + pest[start..].find('}').expect("its end")];
    body.split('"')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

#[test]
fn the_extension_files_are_json_and_name_the_grammar() {
    let package = json("editors/vscode/package.json");
    let grammar = &package["contributes"]["grammars"][0];
    assert_eq!(grammar["scopeName"], "source.hyb");
    assert_eq!(
        package["contributes"]["languages"][0]["extensions"][0],
        ".hyb"
    );
    let config = json("editors/vscode/language-configuration.json");
    assert_eq!(config["comments"]["lineComment"], "//");
    let path = grammar["path"].as_str().expect("a grammar path");
    let tm = json(&format!("editors/vscode/{}", path.trim_start_matches("./")));
    assert_eq!(tm["scopeName"], "source.hyb");
}

#[test]
fn every_reserved_word_and_function_is_highlighted() {
    let tm = json("editors/vscode/syntaxes/hyb.tmLanguage.json");
    let mut keywords = Vec::new();
    alternatives(&tm["repository"]["keywords"], &mut keywords);
    let words = reserved_words();
    assert!(
        words.len() >= 40,
        "the keyword rule has {} words",
        words.len()
    );
    let contextual = ["any", "one", "of", "periodic", "clamp"];
    for w in words.iter().map(String::as_str).chain(contextual) {
        assert!(keywords.iter().any(|k| k == w), "`{w}` is not highlighted");
    }
    let mut functions = Vec::new();
    alternatives(&tm["repository"]["functions"], &mut functions);
    for (_, name, _) in Func::ALL {
        assert!(
            functions.iter().any(|f| f == name),
            "function `{name}` is not highlighted"
        );
    }
    // `mod` (the remainder, also `a % b`) is built from other operators, not a `Func`.
    assert!(
        functions.iter().any(|f| f == "mod"),
        "`mod` is not highlighted"
    );
    assert_eq!(
        functions.len(),
        Func::ALL.len() + 1,
        "functions that do not exist: {functions:?}"
    );
}
