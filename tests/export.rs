//! `hybridc export prism` of gridded models: real variables become grid indices (with a
//! comment line per axis that maps them back), interpolation weights the probabilities, and
//! labels PRISM identifiers. The values of the exports of every example but the thermostat
//! are checked against Storm by `tests/storm/check.sh` (run by `.ci/run`).

mod common;

use hybridc_compiler::{model::Use, prism};

fn export(source: &str) -> Result<prism::PrismExport, String> {
    prism::export(&common::lowered(source, Use::All))
}

const FALL: &str = "system fall
state h: real in [0, 1]
control u in {0, 1}
mode air {
  flow { h' = -1 + 0.5 * u }
  cost 1 + u
  jump land when h <= 0.2 -> ground { h := 0 }
}
mode ground {
  flow { h' = 0 }
  cost 1
}
target h <= 0.1
solve { grid h: 6; dt 0.3 }
";

#[test]
fn a_gridded_model_exports_with_grid_indices_and_identifier_labels() {
    let out = export(FALL).expect("exports");
    assert!(
        out.model
            .contains("// grid h lo=0 step=0.2 points=6: the variable is the grid index"),
        "{}",
        out.model
    );
    assert!(out.model.contains("// mode 0 = air") && out.model.contains("// mode 1 = ground"));
    assert!(out.model.contains("  h : [0..5];"));
    // Every action label is an identifier.
    for line in out
        .model
        .lines()
        .filter(|l| l.trim_start().starts_with('['))
    {
        let label = &line[line.find('[').unwrap() + 1..line.find(']').unwrap()];
        assert!(
            label.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
            "label `{label}` in {line}"
        );
    }
    assert!(
        !out.model.contains("inf"),
        "no infinity in PRISM: {}",
        out.model
    );
    insta::assert_snapshot!("fall_prism", out.model);
    assert_eq!(out.properties, "R{\"value\"}min=? [ F hyb_done ]\n");
}

#[test]
fn discounted_flows_beside_undiscounted_switches_are_refused_with_the_reason() {
    let err = export(&common::example("thermostat"))
        .err()
        .expect("refused");
    assert!(err.contains("different discounts"), "{err}");
}
