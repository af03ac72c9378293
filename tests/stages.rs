//! Snapshot tests of every stage's output for every example: AST, checked model, mode graph,
//! kernel IR and CLIF (or, for models this version cannot lower, the reason).

use hybridc_compiler::{self as compiler, ast, estimate, graph, lower, model};
use hybridc_jit as jit;
use std::path::PathBuf;

fn examples() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/examples"))
        .expect("examples/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "hyb"))
        .collect();
    v.sort();
    v
}

/// The CLIF text, cut to its first 400 lines when it has more than 5000 (flow models expand to
/// megabytes before cranelift's optimizer merges the repeated expressions); all of it has
/// passed the verifier.
fn clif_for_review(clif: &str) -> String {
    let lines: Vec<&str> = clif.lines().collect();
    if lines.len() <= 5000 {
        return clif.to_string();
    }
    format!(
        "{}\n... ({} lines in all, verified; the rest is left out of the snapshot)\n",
        lines[..400].join("\n"),
        lines.len()
    )
}

fn snapshot(name: &str, source: &str, text: &str) {
    let mut settings = insta::Settings::clone_current();
    settings.set_prepend_module_to_snapshot(false);
    settings.set_description(source.to_string());
    settings.bind(|| insta::assert_snapshot!(name.to_string(), text));
}

#[test]
fn every_stage_of_every_example() {
    let paths = examples();
    assert!(
        paths.len() >= 6,
        "every problem of PROBLEMS.md has an example"
    );
    for path in paths {
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("utf-8 name")
            .to_string();
        let source = std::fs::read_to_string(&path).expect("readable example");
        let front = compiler::front_end(&source, &[], estimate::DEFAULT_BUDGET);
        let errors: Vec<_> = front.diagnostics.iter().filter(|d| d.is_error()).collect();
        assert!(errors.is_empty(), "{name} has errors: {errors:?}");
        let file = front.ast.expect("parsed");
        let m = front.model.expect("checked");
        snapshot(&format!("{name}__ast"), &source, &ast::print_file(&file));
        snapshot(&format!("{name}__model"), &source, &model::print_model(&m));
        snapshot(
            &format!("{name}__graph"),
            &source,
            &graph::ModeGraph::new(&m).to_dot(&m),
        );
        if !m.behaviors.is_empty()
            && let Ok(ir) = lower::lower(&m, model::Use::All)
        {
            snapshot(
                &format!("{name}__kernel_behaviors"),
                &source,
                &hybridc_ir::print::print_kernel(&ir),
            );
        }
        match lower::lower(&m, m.solve.use_) {
            Ok(ir) => {
                snapshot(
                    &format!("{name}__kernel"),
                    &source,
                    &hybridc_ir::print::print_kernel(&ir),
                );
                let k = jit::CompiledKernel::compile(ir).expect("compiles and verifies");
                snapshot(
                    &format!("{name}__clif"),
                    &source,
                    &clif_for_review(k.clif()),
                );
            }
            Err(e) => snapshot(
                &format!("{name}__kernel"),
                &source,
                &format!("not lowered: {}\n", e.message),
            ),
        }
    }
}
