//! The size estimate counts, without building them, exactly the choices lowering builds: for
//! every example and every choice set it applies to, `estimate(model, use).choices` equals the
//! lowered primitive choices plus the `hold` behaviors' steps.

use hybridc_compiler::estimate::{DEFAULT_BUDGET, estimate};
use hybridc_compiler::lower;
use hybridc_compiler::model::Use;

#[test]
fn the_estimate_counts_the_choices_lowering_builds() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples");
    let mut seen = 0;
    for entry in std::fs::read_dir(dir).expect("examples") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "hyb") {
            continue;
        }
        let text = std::fs::read_to_string(&path).expect("read");
        let front = hybridc_compiler::front_end(&text, &[], DEFAULT_BUDGET);
        let model = front.model.expect("the examples check");
        for use_ in [Use::Actions, Use::Behaviors, Use::All] {
            let Ok(ir) = lower::lower(&model, use_) else {
                continue;
            };
            let built = (ir.choices.len() + ir.behavior_steps.len()) as u128;
            let counted = estimate(&model, use_).choices;
            assert_eq!(counted, built, "{} under {use_:?}", path.display());
            seen += 1;
        }
    }
    assert!(seen >= 6, "{seen} lowerings compared");
}

/// Expression nodes of the kernel IR's choices (guards, costs, probabilities, updates):
/// `(as trees, as built)`. A shared value is one node as built (a DAG) and one per use as a
/// tree; the estimate counts each occurrence of a variable as a copy of the value replacing
/// it, as the trees do, an upper bound on what is built.
fn ir_nodes(ir: &hybridc_compiler::lower::KernelIr) -> (u128, u128) {
    let (mut tree, mut dag) = (0u128, 0u128);
    let mut count = |e: &hybridc_ir::expr::GExpr| {
        tree += u128::from(e.tree_size());
        dag += e.dag_size() as u128;
    };
    for c in ir.choices.iter().chain(&ir.behavior_steps) {
        count(&c.guard);
        count(&c.cost);
        for b in &c.branches {
            count(&b.probability);
            b.updates.iter().for_each(&mut count);
        }
    }
    (tree, dag)
}

/// Six jumps that chain (`tests/models/chains.hyb`): the estimate counts the jump sequences
/// lowering builds (those whose guards can hold together, 189 of 1,555 per control level) and
/// their expression nodes as trees within a factor of two (and above the nodes built).
#[test]
fn the_estimate_counts_the_jump_sequences_lowering_builds() {
    let text = include_str!("../../tests/models/chains.hyb");
    let front = hybridc_compiler::front_end(text, &[], DEFAULT_BUDGET);
    let model = front.model.expect("checks");
    let ir = lower::lower(&model, Use::Actions).expect("lowers");
    let e = estimate(&model, Use::Actions);
    assert_eq!(e.choices, ir.choices.len() as u128);
    assert_eq!(e.choices, 3 * 189);
    let (tree, built) = ir_nodes(&ir);
    assert!(
        e.nodes >= tree / 2 && e.nodes <= tree * 2,
        "estimated {} nodes, {tree} as trees",
        e.nodes
    );
    assert!(
        built <= e.nodes,
        "estimated {} nodes, built {built}",
        e.nodes
    );
}

/// Twelve jumps whose guards hold everywhere (each sequence of up to four of them a choice:
/// 22,621 per control level, 113,105 in all): refused by the estimate, naming the mode and
/// its choices, before anything is lowered; the same jumps landing where no guard can hold
/// give 13 sequences per level and pass.
#[test]
fn too_many_jump_sequences_are_refused_before_lowering() {
    let model = |reset: &str| {
        let mut s = String::from(
            "system many\nstate x: real in [0, 1]\ncontrol u: real in [-1, 1]\ntarget x >= 0.9\n\
             flow { x' = u }\ncost 1\n",
        );
        for k in 0..12 {
            s.push_str(&format!("jump j{k} when x <= 0.5 -> main {reset} cost 1\n"));
        }
        s.push_str("solve { grid x: 11; control u: 5; dt 0.1 }\n");
        s
    };
    let front = hybridc_compiler::front_end(&model(""), &[], DEFAULT_BUDGET);
    let refusal = front
        .diagnostics
        .iter()
        .find(|d| d.code == "H0035")
        .expect("refused");
    assert!(
        refusal.message.contains("113105 choices"),
        "{}",
        refusal.message
    );
    assert!(
        refusal.message.contains("mode `main`"),
        "{}",
        refusal.message
    );
    let front = hybridc_compiler::front_end(&model("{ x := 0.8 }"), &[], DEFAULT_BUDGET);
    let m = front.model.expect("checks");
    assert!(front.diagnostics.iter().all(|d| d.code != "H0035"));
    assert_eq!(estimate(&m, Use::Actions).choices, 5 * 13);
    assert_eq!(
        lower::lower(&m, Use::Actions)
            .expect("lowers")
            .choices
            .len(),
        5 * 13
    );
}
