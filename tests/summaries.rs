//! Every example solves with `hybridc run` and no flags; its summary (states, choices,
//! iterations, the value at its start states, rounded) is pinned in a snapshot. Regression
//! pins: the peg's values are verified by hand and by Storm (tests/peg.rs, tests/storm), the
//! slip grid's by Storm, the flow discretization against an analytic solution
//! (tests/accuracy.rs); the gearbox's, thermostat's, bouncing ball's and stairs' by review of
//! their policies (docs/examples.md).

mod common;

use common::{EXAMPLES, assert_success, hybridc};

fn summary(example: &str) -> String {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let r = hybridc(&[
        "run",
        &format!("examples/{example}.hyb"),
        "--out",
        &out.display().to_string(),
    ]);
    assert_success(&r, example);
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("json");
    let mut text = format!(
        "states {}\nchoices {}\nmethod {}\niterations {}\nconverged {}\n",
        json["states"], json["choices"], json["method"], json["iterations"], json["converged"]
    );
    let starts = json["start"].as_array().expect("start states");
    let count = json["start_states"].as_u64().expect("start_states");
    let mean = json["start_mean"].as_f64().expect("start_mean");
    assert_eq!(
        starts.len() as u64,
        count.min(1000),
        "{example}: listed starts"
    );
    if count <= 1000 {
        let values: Vec<f64> = starts.iter().filter_map(|s| s["value"].as_f64()).collect();
        let listed = values.iter().sum::<f64>() / values.len().max(1) as f64;
        // Each is rounded to 12 significant digits (summary.json's readable precision).
        assert!(
            (listed - mean).abs() <= 1e-11 * mean.abs().max(1.0),
            "{example}: start_mean {mean} is the mean of the listed values, {listed}"
        );
    }
    text += &format!("start states {count}\nmean start value {mean:.6e}\n");
    for s in starts.iter().take(3) {
        text += &format!(
            "  {} = {:.6e}\n",
            s["state"].as_str().unwrap_or("?"),
            s["value"].as_f64().unwrap_or(f64::NAN)
        );
    }
    text
}

#[test]
fn every_example_solves_and_its_summary_is_pinned() {
    for example in EXAMPLES {
        let mut settings = insta::Settings::clone_current();
        settings.set_prepend_module_to_snapshot(false);
        settings.bind(|| insta::assert_snapshot!(format!("{example}__summary"), summary(example)));
    }
}
