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
