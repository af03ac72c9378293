//! Snapshot tests of every stage's output for every example: AST, checked model, mode graph,
//! kernel IR and CLIF (or, for models this version cannot lower, the reason); and a check that
//! the kernel printer's shared bindings stand for exactly the IR's expressions.
//!
//! CLIF: the small examples (the peg and the slip grid, under [`FULL_CLIF_LINES`] lines) are
//! snapshotted in full; the flow models expand to 140,000-250,000 lines before cranelift's
//! optimizer merges the repeated expressions, so for them the snapshot is a summary: each
//! function's signature, its block and instruction counts, its traps and calls, and the
//! instructions of each block in layout order. All of it has passed cranelift's verifier. CLIF
//! snapshots are taken in debug builds only: there the generated code includes a trap on
//! every successor out of the state range (`trapnz`), which release builds leave out.

mod common;

use common::{example_paths, front, stage_settings};
use hybridc_compiler::{ast, graph, lower, model};
use hybridc_ir::expr::{Coord, GExprKind, print_expr};
use hybridc_ir::kernel::KernelIr;
use hybridc_jit as jit;
use std::collections::HashMap;

/// The CLIF of a kernel up to this many lines is snapshotted in full, a longer one as its
/// summary ([`clif_summary`]).
const FULL_CLIF_LINES: usize = 5000;

fn snapshot(name: &str, source: &str, text: &str) {
    stage_settings(source).bind(|| insta::assert_snapshot!(name.to_string(), text));
}

/// Per function of the CLIF text: its signature line, its blocks and instructions, the traps
/// and calls among them, and the instruction count of every block in layout order (a run of
/// consecutive blocks with one count as `blockA..blockB: N each`), wrapped at 100 columns.
fn clif_summary(clif: &str) -> String {
    struct Function {
        signature: String,
        blocks: Vec<(String, usize)>,
        traps: usize,
        calls: usize,
    }
    let mut functions: Vec<Function> = Vec::new();
    for line in clif.lines() {
        if line.starts_with("function ") {
            functions.push(Function {
                signature: line.trim_end_matches(" {").to_string(),
                blocks: Vec::new(),
                traps: 0,
                calls: 0,
            });
        } else if let Some(f) = functions.last_mut() {
            if line.starts_with("block") {
                let name = line.split(['(', ':']).next().unwrap_or(line);
                f.blocks.push((name.to_string(), 0));
            } else if line.starts_with("    ")
                && !line.trim_start().starts_with(';')
                && let Some(b) = f.blocks.last_mut()
            {
                b.1 += 1;
                let op = line.split(" = ").nth(1).unwrap_or(line.trim_start());
                let op = op.split_whitespace().next().unwrap_or("");
                f.traps += usize::from(op.starts_with("trap"));
                f.calls += usize::from(op.starts_with("call"));
            }
        }
    }
    let mut out = format!(
        "{} functions, {} lines of CLIF (summary; verified)\n",
        functions.len(),
        clif.lines().count()
    );
    for (i, f) in functions.iter().enumerate() {
        let total: usize = f.blocks.iter().map(|b| b.1).sum();
        out += &format!(
            "#{} {}\n  {} blocks, {total} instructions, {} traps, {} calls\n",
            i + 1,
            f.signature,
            f.blocks.len(),
            f.traps,
            f.calls
        );
        let mut runs: Vec<(String, String, usize)> = Vec::new();
        let mut last_index: Option<u64> = None;
        for (name, n) in &f.blocks {
            let index = name.trim_start_matches("block").parse::<u64>().ok();
            match runs.last_mut() {
                Some(r) if r.2 == *n && index.is_some() && index == last_index.map(|i| i + 1) => {
                    r.1 = name.clone();
                }
                _ => runs.push((name.clone(), name.clone(), *n)),
            }
            last_index = index;
        }
        let items: Vec<String> = runs
            .into_iter()
            .map(|(first, last, n)| {
                if first == last {
                    format!("{first}: {n}")
                } else {
                    format!("{first}..{last}: {n} each")
                }
            })
            .collect();
        let mut line = String::from(" ");
        for (i, item) in items.iter().enumerate() {
            let sep = if i + 1 < items.len() { "," } else { "" };
            if line.len() + 1 + item.len() + sep.len() > 100 {
                out += &line;
                out.push('\n');
                line = String::from(" ");
            }
            line += &format!(" {item}{sep}");
        }
        out += &line;
        out.push('\n');
    }
    out
}

#[test]
fn every_stage_of_every_example() {
    let paths = example_paths();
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
        let front = front(&source);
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
                let k = jit::CompiledKernel::compile_with_clif(ir).expect("compiles and verifies");
                if cfg!(debug_assertions) {
                    let clif = k.clif();
                    let text = if clif.lines().count() <= FULL_CLIF_LINES {
                        clif.to_string()
                    } else {
                        clif_summary(clif)
                    };
                    snapshot(&format!("{name}__clif"), &source, &text);
                }
            }
            Err(e) => snapshot(
                &format!("{name}__kernel"),
                &source,
                &format!("not lowered: {}\n", e.message),
            ),
        }
    }
}

/// The printout with every `%N` of a block replaced by the text it names, the binding lines
/// left out: what the printer would write without sharing.
fn expand_bindings(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut bound: HashMap<String, String> = HashMap::new();
    for line in text.lines() {
        let body = line.trim_start();
        let indent = &line[..line.len() - body.len()];
        if line.starts_with("mode #")
            || line.starts_with("behavior ")
            || body.starts_with("choice #")
        {
            bound.clear();
        }
        if let Some((name, value)) = body.split_once(" = ")
            && name.starts_with('%')
            && name[1..].chars().all(|c| c.is_ascii_digit())
        {
            assert!(!bound.contains_key(name), "{name} bound twice in a block");
            let value = substitute(value, &bound);
            bound.insert(name.to_string(), value);
            continue;
        }
        out.push(format!("{indent}{}", substitute(body, &bound)));
    }
    out
}

/// `s` with every `%N` replaced by its binding (which must exist: bindings come before use).
fn substitute(s: &str, bound: &HashMap<String, String>) -> String {
    let mut out = String::new();
    let mut chars = s.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        if c != '%' {
            out.push(c);
            continue;
        }
        let mut end = i + 1;
        while let Some((j, d)) = chars.peek().copied()
            && d.is_ascii_digit()
        {
            end = j + 1;
            chars.next();
        }
        let name = &s[i..end];
        if name.len() == 1 {
            out.push('%');
            continue;
        }
        out += bound
            .get(name)
            .unwrap_or_else(|| panic!("{name} used before its binding in `{s}`"));
    }
    out
}

/// `print_expr`'s text with its trailing bindings (` where %1 = ..., %2 = ...`, each bound
/// before it is used) substituted: the expression as a tree.
fn inline(printed: String) -> String {
    let Some(at) = printed.find(" where %1 = ") else {
        return printed;
    };
    let (body, mut rest) = (&printed[..at], &printed[at + " where ".len()..]);
    let mut bound = HashMap::new();
    let mut k = 1;
    while !rest.is_empty() {
        let head = format!("%{k} = ");
        rest = rest.strip_prefix(head.as_str()).expect("the next binding");
        let next = format!(", %{} = ", k + 1);
        let end = rest.find(next.as_str()).unwrap_or(rest.len());
        let value = substitute(&rest[..end], &bound);
        bound.insert(format!("%{k}"), value);
        rest = rest[end..].strip_prefix(", ").unwrap_or("");
        k += 1;
    }
    substitute(body, &bound)
}

/// The lines the printer writes for the IR's expressions, unshared (`print_expr`, its
/// bindings substituted), in order.
fn unshared_lines(ir: &KernelIr) -> Vec<String> {
    let m = &ir.names;
    let print_expr = |names: &hybridc_ir::kernel::Names, e: &hybridc_ir::expr::GExpr| {
        inline(print_expr(names, e))
    };
    let mut out = Vec::new();
    let choice = |out: &mut Vec<String>, c: &hybridc_ir::kernel::ChoiceIr| {
        out.push(format!("when {}", print_expr(m, &c.guard)));
        out.push(format!("cost {} discount", print_expr(m, &c.cost)));
        for b in &c.branches {
            let ups: Vec<String> = b
                .updates
                .iter()
                .enumerate()
                .filter(|(i, e)| !matches!(e.kind, GExprKind::State(Coord(j)) if j == *i))
                .map(|(i, e)| format!("{} := {}", m.states[i], print_expr(m, e)))
                .collect();
            let ups = if ups.is_empty() {
                "stay".to_string()
            } else {
                ups.join("; ")
            };
            out.push(format!("| p = {}: {ups}", print_expr(m, &b.probability)));
        }
    };
    for mode in &ir.modes {
        out.push(format!("start: {}", print_expr(m, &mode.start)));
        out.push(format!("exists: {}", print_expr(m, &mode.exists)));
        out.push(format!("target: {}", print_expr(m, &mode.target)));
        out.push(format!("terminal: {}", print_expr(m, &mode.terminal)));
        for c in &ir.choices[mode.choices.clone()] {
            choice(&mut out, c);
        }
    }
    for c in &ir.behavior_steps {
        choice(&mut out, c);
    }
    for b in &ir.behaviors {
        out.push(format!("when {}", print_expr(m, &b.guard)));
        out.push(format!("until {} (or", print_expr(m, &b.until)));
    }
    out
}

/// The kernel printout of every example (and of its behaviors' IR), its bindings expanded,
/// has exactly the IR's expressions where the unshared printer put them: a binding names the
/// text it replaces, and is bound before it is used.
#[test]
fn the_kernel_printers_bindings_stand_for_the_irs_expressions() {
    for path in example_paths() {
        let source = std::fs::read_to_string(&path).expect("readable example");
        let m = front(&source).model.expect("checked");
        for use_ in [m.solve.use_, model::Use::All] {
            let Ok(ir) = lower::lower(&m, use_) else {
                continue;
            };
            let text = hybridc_ir::print::print_kernel(&ir);
            let expanded = expand_bindings(&text);
            let printed: Vec<&str> = expanded
                .iter()
                .map(|l| l.trim_start())
                .filter(|l| {
                    ["start: ", "exists: ", "target: ", "terminal: "]
                        .iter()
                        .any(|p| l.starts_with(p))
                        || l.starts_with("when ")
                        || l.starts_with("cost ")
                        || l.starts_with("| p = ")
                        || l.starts_with("until ")
                })
                .collect();
            let want = unshared_lines(&ir);
            assert_eq!(printed.len(), want.len(), "{}", path.display());
            for (got, want) in printed.iter().zip(&want) {
                assert!(
                    got.starts_with(want.as_str()),
                    "{}: printed\n{got}\nwhere the IR has\n{want}",
                    path.display()
                );
            }
            // Within a block a shared expression is bound once and no line gets long.
            for line in text.lines().filter(|l| !l.starts_with("//")) {
                assert!(line.len() <= 200, "{}: {line}", path.display());
            }
        }
    }
}
