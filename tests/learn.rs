//! `hybridc learn`: curves are reproducible, algorithms must fit the choice set, divergence
//! is reported, and learning reaches the planner's values.

mod common;

use common::{
    assert_success, compiled, example, final_rms_error, hybridc, lowered, solved_exactly,
};
use hybridc_compiler::behavior;
use hybridc_compiler::learn::{self, LearnOptions, Learned};
use hybridc_compiler::model::{Algorithm, Use};
use hybridc_ir::interp::{existing_states, start_states};
use hybridc_runtime::explicit::ExplicitModel;
use hybridc_runtime::{Method, Model, Solution};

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

/// What TD(0) control learned on a model over one choice set, beside the planner's solution
/// of the same choice set (value iteration to 1e-12, what `hybridc run --use SET` plans).
struct Control {
    learned: Learned,
    planned: Solution,
    /// The value of the learned greedy policy, evaluated exactly on the planner's model.
    greedy: Vec<f64>,
    starts: Vec<usize>,
}

/// The learn options of TD(0) control with the given settings (one episode at most 1000
/// steps, a behavior at most 10000).
fn control_options(episodes: u64, alpha: f64, alpha_decay: f64, epsilon: f64) -> LearnOptions {
    LearnOptions {
        algorithm: Algorithm::Td0Control,
        episodes,
        alpha,
        alpha_decay,
        epsilon,
        epsilon_decay: 0.0,
        seed: 1,
        max_steps: 1000,
        behavior_max_steps: 10_000,
        record_errors: true,
        progress: None,
    }
}

/// Learns `source` over `use_` with `opts` (through the library, as `hybridc learn` does),
/// plans it, and evaluates the learned greedy policy.
fn td_control(source: &str, use_: Use, opts: &LearnOptions) -> Control {
    let ir = lowered(source, use_);
    let kernel = compiled(&ir);
    let planning = (!ir.behaviors.is_empty())
        .then(|| behavior::planning_model(&kernel, &ir, 10_000).expect("macro models"));
    let planner: &dyn Model = match &planning {
        Some(m) => m,
        None => &kernel,
    };
    let planned = solved_exactly(planner, Method::ValueIteration);
    let n = kernel.num_states();
    let starts = start_states(&ir, &existing_states(&ir));
    let learned = learn::learn(
        &kernel,
        &ir,
        &starts,
        &planned.values[..n],
        &planned.policy[..n],
        opts,
    )
    .expect("learns");
    let greedy = policy_values(planner, &learned.policy);
    Control {
        learned,
        planned,
        greedy,
        starts,
    }
}

/// The values of following `policy` (over the kernel's states, the first `policy.len()` of
/// `m`'s) in `m`: value iteration on `m` restricted to the policy's choice at each of those
/// states (a planner's running states, after them, keep their only choice). This is policy
/// evaluation by a second method, independent of the learner.
fn policy_values(m: &dyn Model, policy: &[u32]) -> Vec<f64> {
    let full = ExplicitModel::from_model(m).expect("tabulates");
    let (n, k) = (m.num_states(), m.num_choices() as u32);
    let mut restricted = ExplicitModel::new(n, k as usize, m.objective());
    for c in 0..k {
        restricted.set_renormalized(c, m.renormalized(c));
    }
    for s in 0..n {
        if let Some(t) = m.terminal(s) {
            restricted.set_target(s, t);
            continue;
        }
        for c in 0..k {
            if s < policy.len() && c != policy[s] {
                continue;
            }
            if let Some((step, succ)) = full.choice(s, c) {
                let succ = succ.to_vec();
                restricted.add_choice(s, c, step.cost, step.discount, &succ);
            }
        }
    }
    solved_exactly(&restricted, Method::ValueIteration).values[..policy.len()].to_vec()
}

/// The largest relative gap `|a - b| / max(|b|, 1)` over `states`.
fn max_gap(a: &[f64], b: &[f64], states: &[usize]) -> f64 {
    states
        .iter()
        .map(|&s| (a[s] - b[s]).abs() / b[s].abs().max(1.0))
        .fold(0.0, f64::max)
}

/// TD(0) control on the peg (deterministic, so alpha 1 makes every greedy update the exact
/// backup `V(s) = max_c Q(s, c)`: value iteration along the episodes) with exploration 0.3,
/// over primitive actions and over behaviors: the learned values at the start cells and the
/// greedy policy's values are the optimum of the choice set to 1e-9 relative. The optimum is
/// value iteration's (`hybridc run --use SET`) and, independently, the hand-derived tables of
/// examples/peg_in_hole.hyb at the corner (1, 3): over actions right, right, down, down,
/// `-1 - 0.9 - 0.81 - 0.729 + 0.9^4 * 1000 = 652.661`; over behaviors `down_to_contact` (a
/// move and a blocked push, `-1 - 0.9`), `right_to_contact` from (1, 2) (`-5 - 4.5`, ending
/// at (3, 2)) and `down_to_contact` into the hole (`-1 + 0.9 * 1000 = 899`): `-1.9 + 0.81 *
/// (-9.5 + 0.81 * 899) = 580.2389`. Every cell's greedy value is checked, not only the starts'.
#[test]
fn td0_control_learns_the_optimal_peg_values_over_actions_and_behaviors() {
    let source = example("peg_in_hole");
    for (use_, corner) in [(Use::Actions, 652.661), (Use::Behaviors, 580.2389)] {
        let c = td_control(&source, use_, &control_options(2000, 1.0, 0.0, 0.3));
        let existing: Vec<usize> = (0..c.greedy.len())
            .filter(|&s| c.planned.values[s].is_finite())
            .collect();
        let rms = c.learned.curve.last().expect("a curve").rms_error;
        assert!(rms < 1e-9, "{use_:?}: final rms error {rms}");
        let start_gap = max_gap(&c.learned.values, &c.planned.values, &c.starts);
        assert!(
            start_gap < 1e-9,
            "{use_:?}: learned vs planned at the starts {start_gap}"
        );
        let policy_gap = max_gap(&c.greedy, &c.planned.values, &existing);
        assert!(
            policy_gap < 1e-9,
            "{use_:?}: greedy policy vs optimum {policy_gap}"
        );
        // The first start is (x, z) = (1, 3), the hand-derived corner value.
        let first = c.starts[0];
        assert!(
            (c.learned.values[first] - corner).abs() < 1e-3,
            "{use_:?}: {} at the corner",
            c.learned.values[first]
        );
    }
}

/// The 5 x 5 walker of tests/models/slip_behaviors.hyb (each move slips sideways with
/// probability 0.2, cost 1 a move, discount 0.99, the far corner the target), a stochastic
/// model that is not the peg, over its four moves and over its two behaviors (`climb` and
/// `run`, repeated until blocked). Sampled targets are noisy, so the step size decays,
/// `1 / (1 + 0.05 visits)` (summing to infinity, its squares finitely: the Robbins-Monro
/// conditions of the convergence in docs/language.md), with exploration 0.3 over 20000
/// episodes from (0, 0). Against value iteration's optimum of each choice set: the learned
/// value at the start is within TOLERANCE relative, and so is the learned greedy policy's
/// value at every cell.
#[test]
fn td0_control_learns_a_stochastic_slip_grid_over_actions_and_behaviors() {
    const TOLERANCE: f64 = 0.01;
    let source = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/models/slip_behaviors.hyb"
    ))
    .expect("the model")
    .replace("const N = 50", "const N = 5");
    for use_ in [Use::Actions, Use::Behaviors] {
        let c = td_control(&source, use_, &control_options(20_000, 1.0, 0.05, 0.3));
        let start = c.starts[0];
        let existing: Vec<usize> = (0..c.greedy.len())
            .filter(|&s| c.planned.values[s].is_finite())
            .collect();
        let start_gap = max_gap(&c.learned.values, &c.planned.values, &[start]);
        let policy_gap = max_gap(&c.greedy, &c.planned.values, &existing);
        let rms = c.learned.curve.last().expect("a curve").rms_error;
        eprintln!(
            "{use_:?}: learned {} planned {} greedy {} start gap {start_gap:.3e} policy gap {policy_gap:.3e} rms {rms:.3e}",
            c.learned.values[start], c.planned.values[start], c.greedy[start]
        );
        assert!(start_gap < TOLERANCE, "{use_:?}: start gap {start_gap}");
        assert!(policy_gap < TOLERANCE, "{use_:?}: policy gap {policy_gap}");
    }
}

/// TD(0) control is named on the command line and in the `learn` block; its alpha and
/// epsilon are checked when the command line is parsed, like every algorithm's.
#[test]
fn td0_control_runs_from_the_command_line_and_refuses_bad_options() {
    let (curve, values) = learn_curve(&[
        "--algorithm",
        "td0_control",
        "--use",
        "actions",
        "--episodes",
        "2000",
        "--epsilon",
        "0.3",
        "--alpha",
        "1",
    ]);
    assert!(final_rms_error(&curve) < 1e-9, "{curve}");
    assert!(values.contains("main,1,3,652.66"), "{values}");
    for (flag, value, says) in [
        ("--alpha", "0", "above 0"),
        ("--alpha", "nan", "finite"),
        ("--epsilon", "1.5", "[0, 1]"),
    ] {
        let o = hybridc(&[
            "learn",
            "examples/peg_in_hole.hyb",
            "--algorithm",
            "td0_control",
            flag,
            value,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(flag) && err.contains(says), "{err}");
    }
}

/// A newcomer's walk where one behavior ends by its own length (`hop = repeat jumpy until
/// steps >= 2`): whether it would have ended after a step that another choice took depends
/// on how long it would have been running, so intra-option learning must not learn it from
/// such steps. The old build did, as if each were its first, and learned x = 8 worth 11.05
/// (5% off) with `go_left` its choice. The exact values over behaviors, 14.4978774559 at x =
/// 10 and 10.501852119 at x = 8 with `hop`, are the planner's, which the new-user check's
/// own solver (each behavior's cost and end distribution enumerated, then policy iteration
/// with sparse LU) matched to 1e-11.
#[test]
fn intra_option_learning_leaves_a_behavior_that_counts_its_steps_to_its_own_runs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = dir.path().join("walk.hyb");
    std::fs::write(
        &model,
        "system walk1d\nconst K = 12\ndiscount 0.95\nstate x: int in 0..K\ntarget x == 3\n\
         start x == 10\n\
         action left  { 0.8: x := x - 1 | 0.2: x := x + 1 } cost 1 + 0.1 * x\n\
         action right { 0.8: x := x + 1 | 0.2: x := x - 1 } cost 1 + 0.1 * x\n\
         action jumpy when x >= 6 { 0.5: x := x - 4 | 0.5: x := x + 2 } cost 3\n\
         behavior go_left  = repeat left until blocked\n\
         behavior go_right = repeat right until x == K\n\
         behavior hop      = repeat jumpy until steps >= 2\n",
    )
    .expect("write");
    let out = dir.path().join("out");
    let (m, o) = (model.display().to_string(), out.display().to_string());
    let args = [
        "learn",
        &m,
        "--use",
        "behaviors",
        "--algorithm",
        "intra_option",
        "--episodes",
        "200000",
        "--alpha",
        "0.5",
        "--alpha-decay",
        "0.01",
        "--epsilon",
        "0.3",
        "--seed",
        "2",
        "--out",
        &o,
    ];
    assert_success(&hybridc(&args), "learn");
    let values = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    let row = |x: &str| -> (f64, String) {
        let line = values
            .lines()
            .find(|l| l.starts_with(&format!("main,{x},")))
            .expect("row");
        let f: Vec<&str> = line.split(',').collect();
        (f[2].parse().expect("value"), f[3].to_string())
    };
    for (x, exact, within) in [("10", 14.4978774559, 0.01), ("8", 10.501852119, 0.02)] {
        let (v, _) = row(x);
        assert!(
            (v - exact).abs() <= within * exact,
            "x = {x}: {v} against {exact}"
        );
    }
    assert_eq!(row("8").1, "hop");
}
