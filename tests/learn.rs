//! `hybridc learn`: curves are reproducible, algorithms must fit the choice set, divergence
//! is reported, and learning reaches the planner's values.

mod common;

use common::{assert_success, final_rms_error, hybridc};

fn learn_curve(extra: &[&str]) -> (String, String) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let o = out.display().to_string();
    let mut args = vec!["learn", "examples/peg_in_hole.hyb", "--out", &o];
    args.extend_from_slice(extra);
    assert_success(&hybridc(&args), "learn");
    let curve = std::fs::read_to_string(out.join("curve.csv")).expect("curve.csv");
    let values = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    (curve, values)
}

#[test]
fn the_same_seed_gives_the_same_curve_and_another_seed_another() {
    let args = [
        "--algorithm",
        "q_learning",
        "--use",
        "actions",
        "--episodes",
        "300",
        "--seed",
        "7",
    ];
    let (a, _) = learn_curve(&args);
    let (b, _) = learn_curve(&args);
    assert_eq!(a, b);
    assert!(a.starts_with("episode,rms_error,max_error,return,steps\n"));
    assert_eq!(a.lines().count(), 301);
    let (c, _) = learn_curve(&[
        "--algorithm",
        "q_learning",
        "--use",
        "actions",
        "--episodes",
        "300",
        "--seed",
        "8",
    ]);
    assert_ne!(a, c);
}

/// Intra-option Q-learning over the peg's behaviors, with exploration 0.3 and alpha 1 (the
/// peg is deterministic, so every update is an exact backup): after enough episodes the
/// learned values are the planned behavior values of tests/peg.rs.
#[test]
fn learning_with_behaviors_reaches_the_planned_behavior_values() {
    let (curve, values) = learn_curve(&[
        "--algorithm",
        "intra_option",
        "--use",
        "behaviors",
        "--episodes",
        "3000",
        "--epsilon",
        "0.3",
        "--alpha",
        "1",
        "--seed",
        "1",
    ]);
    let rms = final_rms_error(&curve);
    assert!(rms < 1e-9, "final rms error {rms}");
    assert!(values.contains("main,1,3,580.238"), "{values}");
    assert!(values.contains(",down_to_contact"), "{values}");
}

#[test]
fn q_learning_over_primitive_actions_reaches_the_optimal_values() {
    let (curve, values) = learn_curve(&[
        "--algorithm",
        "q_learning",
        "--use",
        "actions",
        "--episodes",
        "3000",
        "--epsilon",
        "0.3",
        "--alpha",
        "1",
        "--seed",
        "1",
    ]);
    let rms = final_rms_error(&curve);
    assert!(rms < 1e-9, "final rms error {rms}");
    assert!(values.contains("main,1,3,652.66"), "{values}");
}

#[test]
fn algorithms_that_do_not_fit_the_choice_set_are_refused() {
    for algorithm in ["smdp_q", "intra_option"] {
        let o = hybridc(&[
            "learn",
            "examples/peg_in_hole.hyb",
            "--algorithm",
            algorithm,
            "--use",
            "actions",
        ]);
        assert_eq!(o.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&o.stderr).contains("learns over behaviors"));
    }
}

/// The command of the "done when": the peg's own learn block (q_learning, which over
/// behaviors is SMDP Q-learning) with behaviors.
#[test]
fn learning_the_peg_with_behaviors_from_its_learn_block_works() {
    let (curve, values) = learn_curve(&["--use", "behaviors"]);
    assert_eq!(
        curve.lines().count(),
        501,
        "the learn block asks for 500 episodes"
    );
    assert!(
        values.lines().count() == 12 && values.contains("_contact"),
        "{values}"
    );
}

#[test]
fn a_too_large_alpha_diverges_with_an_error_naming_the_episode() {
    let o = hybridc(&[
        "learn",
        "examples/peg_in_hole.hyb",
        "--algorithm",
        "q_learning",
        "--use",
        "actions",
        "--alpha",
        "3",
        "--episodes",
        "5000",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("diverged in episode") && err.contains("lower --alpha"),
        "{err}"
    );
}
