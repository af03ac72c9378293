//! `hybridc learn --compare actions,behaviors --seeds N`: the seed's Figure 3 on the peg.
//! The CSV has one row per set, seed and episode; the actions' learner reaches the optimum;
//! the behaviors' learner reaches its own solution but stays above a floor against the
//! optimum, derived below from the pinned planned values of tests/peg.rs; seeds are
//! deterministic; the figure decodes; bad inputs are usage errors.

mod common;

use common::{assert_success, hybridc};
use std::collections::HashSet;
use std::path::Path;

const SEEDS: usize = 10;
const EPISODES: usize = 1500;

/// The settings of Figure 3 (docs/outputs.md): intra-option Q-learning over behaviors (on the
/// actions it is Q-learning), alpha 1 (the peg is deterministic: every update is an exact
/// backup), exploration 0.3.
const SETTINGS: [&str; 6] = [
    "--algorithm",
    "intra_option",
    "--alpha",
    "1",
    "--epsilon",
    "0.3",
];

/// The floor of the behaviors' error against the optimum. The metric (docs/outputs.md) is
/// the rms over the 10 existing non-target cells of `|v - opt| / max(|opt|, 1)`. The planned
/// behavior values (tests/peg.rs, BEHAVIOR_TABLE) equal the optimal ones (TABLE) except in
/// the four off-centre cells of height 3:
/// - (1,3), (5,3): 652.661 - 580.2389 = 72.4221, relative 72.4221 / 652.661 = 0.1109643;
/// - (2,3), (4,3): 726.29 - 649.421 = 76.869, relative 76.869 / 726.29 = 0.1058393.
///
/// So the own solution's error vs the optimum is sqrt((2 * 0.1109643^2 + 2 * 0.1058393^2)
/// / 10) = 0.0685780. For learned values `v`, the triangle inequality of that weighted norm
/// gives error_vs_optimal >= 0.0685780 - |v - own| in the optimum's weights, and since the
/// own values are at most the optimal ones (1 / |opt| <= 1 / |own|) the latter is at most
/// error_vs_own: error_vs_optimal >= FLOOR - error_vs_own at every episode.
const FLOOR: f64 = 0.068_578_049_5;

/// The largest relative gap of one cell: 72.4221 / 652.661 at (1,3) and (5,3).
const MAX_GAP: f64 = 0.110_964_344;

struct Row {
    set: String,
    seed: usize,
    episode: usize,
    vs_optimal: f64,
    vs_own: f64,
    max_vs_optimal: f64,
}

fn compare(extra: &[&str], dir: &Path) -> String {
    let out = dir.display().to_string();
    let mut args = vec![
        "learn",
        "examples/peg_in_hole.hyb",
        "--compare",
        "actions,behaviors",
        "--out",
        &out,
    ];
    args.extend_from_slice(&SETTINGS);
    args.extend_from_slice(extra);
    let o = hybridc(&args);
    assert_success(&o, "learn --compare");
    String::from_utf8(o.stdout).expect("utf-8")
}

fn rows(csv: &str) -> Vec<Row> {
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "set,seed,episode,error_vs_optimal,error_vs_own,max_error_vs_optimal,max_error_vs_own,return,steps"
        )
    );
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), 9, "{l}");
            let num = |k: usize| c[k].parse::<f64>().unwrap_or_else(|_| panic!("{l}"));
            Row {
                set: c[0].to_string(),
                seed: c[1].parse().expect("seed"),
                episode: c[2].parse().expect("episode"),
                vs_optimal: num(3),
                vs_own: num(4),
                max_vs_optimal: num(5),
            }
        })
        .collect()
}

fn last<'a>(rows: &'a [Row], set: &str, seed: usize) -> &'a Row {
    rows.iter()
        .rfind(|r| r.set == set && r.seed == seed)
        .expect("a row")
}

#[test]
fn figure3_on_the_peg_measures_both_sets_against_the_optimum() {
    let dir = tempfile::tempdir().expect("tempdir");
    let stdout = compare(
        &[
            "--seeds",
            &SEEDS.to_string(),
            "--episodes",
            &EPISODES.to_string(),
        ],
        dir.path(),
    );
    let csv = std::fs::read_to_string(dir.path().join("compare.csv")).expect("compare.csv");
    let rows = rows(&csv);
    // One row per set, seed and episode, in that order.
    assert_eq!(rows.len(), 2 * SEEDS * EPISODES);
    for (k, r) in rows.iter().enumerate() {
        let set = ["actions", "behaviors"][k / (SEEDS * EPISODES)];
        assert_eq!((r.set.as_str(), r.seed), (set, k / EPISODES % SEEDS));
        assert_eq!(r.episode, k % EPISODES + 1);
    }
    for seed in 0..SEEDS {
        // Actions: their own solution is the optimum, so both errors are one number; from
        // values near 0 (after one episode most cells are still 0: relative error 1) to 0.
        let first = &rows[seed * EPISODES];
        assert!(first.vs_optimal > 0.5, "seed {seed}: {}", first.vs_optimal);
        let a = last(&rows, "actions", seed);
        assert!(a.vs_optimal < 1e-9, "actions seed {seed}: {}", a.vs_optimal);
        // Behaviors: their own solution is reached, the optimum is not.
        let b = last(&rows, "behaviors", seed);
        assert!(b.vs_own < 1e-9, "behaviors seed {seed}: {}", b.vs_own);
        assert!((b.vs_optimal - FLOOR).abs() < 1e-8, "{}", b.vs_optimal);
        assert!(
            (b.max_vs_optimal - MAX_GAP).abs() < 1e-8,
            "{}",
            b.max_vs_optimal
        );
    }
    for r in &rows {
        if r.set == "actions" {
            assert_eq!(
                r.vs_optimal, r.vs_own,
                "seed {} episode {}",
                r.seed, r.episode
            );
        } else {
            assert!(
                r.vs_optimal >= FLOOR - r.vs_own - 1e-12,
                "seed {} episode {}: {} vs own {}",
                r.seed,
                r.episode,
                r.vs_optimal,
                r.vs_own
            );
        }
    }
    assert!(stdout.contains("behaviors (intra_option):"), "{stdout}");
    assert!(stdout.contains("actions (q_learning):"), "{stdout}");
    assert!(
        stdout.contains("1% of optimal  not reached (0 of 10 seeds)"),
        "{stdout}"
    );
    figure_is_drawn(dir.path());
}

/// The first episode of each seed whose error vs its own solution is at most 1%, averaged:
/// learning with behaviors gets there in fewer episodes (PROBLEMS.md, problem 2). Measured
/// with these settings: 333.6 episodes for the actions, 119.7 for the behaviors.
#[test]
fn behaviors_reach_their_own_solution_in_fewer_episodes() {
    let dir = tempfile::tempdir().expect("tempdir");
    compare(&["--seeds", "10", "--episodes", "1300"], dir.path());
    let csv = std::fs::read_to_string(dir.path().join("compare.csv")).expect("compare.csv");
    let rows = rows(&csv);
    let mean_first = |set: &str| {
        let firsts: Vec<usize> = (0..10)
            .map(|seed| {
                rows.iter()
                    .find(|r| r.set == set && r.seed == seed && r.vs_own <= 0.01)
                    .unwrap_or_else(|| panic!("{set} seed {seed} reaches 1%"))
                    .episode
            })
            .collect();
        firsts.iter().sum::<usize>() as f64 / 10.0
    };
    let (actions, behaviors) = (mean_first("actions"), mean_first("behaviors"));
    assert!(
        behaviors < actions,
        "behaviors {behaviors}, actions {actions}"
    );
}

fn figure_is_drawn(dir: &Path) {
    figure_is_drawn_for(dir, "intra_option");
}

/// The figure decodes, is not blank and names the behaviors' curve by `algorithm`.
fn figure_is_drawn_for(dir: &Path, algorithm: &str) {
    let file = std::fs::File::open(dir.join("figure3.png")).expect("figure3.png");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!((info.width, info.height), (960, 720));
    let channels = info.color_type.samples();
    let colours: HashSet<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    assert!(colours.len() > 20, "{} colours", colours.len());
    let svg = std::fs::read_to_string(dir.join("figure3.svg")).expect("figure3.svg");
    assert!(svg.contains(&format!("behaviors ({algorithm})")) && svg.contains("<polygon"));
}

/// Seed k of a comparison is the run `learn --use SET --seed k` makes: its error vs its own
/// solution is that run's curve, and it does not depend on how many seeds run.
#[test]
fn seeds_are_deterministic_and_the_runs_of_learn() {
    let (a, b) = (
        tempfile::tempdir().expect("tmp"),
        tempfile::tempdir().expect("tmp"),
    );
    compare(&["--seeds", "3", "--episodes", "40"], a.path());
    compare(&["--seeds", "2", "--episodes", "40"], b.path());
    let read = |d: &Path| std::fs::read_to_string(d.join("compare.csv")).expect("csv");
    let (three, two) = (read(a.path()), read(b.path()));
    let of = |csv: &str, set: &str, seed: &str| -> Vec<String> {
        csv.lines()
            .filter(|l| l.starts_with(&format!("{set},{seed},")))
            .map(String::from)
            .collect()
    };
    for set in ["actions", "behaviors"] {
        for seed in ["0", "1"] {
            assert_eq!(of(&three, set, seed), of(&two, set, seed), "{set} {seed}");
        }
        assert_ne!(of(&three, set, "0"), of(&three, set, "2"), "{set}");
    }
    let c = tempfile::tempdir().expect("tmp");
    let out = c.path().display().to_string();
    let mut args = vec!["learn", "examples/peg_in_hole.hyb", "--use", "behaviors"];
    args.extend_from_slice(&SETTINGS);
    args.extend_from_slice(&["--seed", "1", "--episodes", "40", "--out", &out]);
    assert_success(&hybridc(&args), "learn");
    let curve = std::fs::read_to_string(c.path().join("curve.csv")).expect("curve.csv");
    let own: Vec<&str> = curve
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).expect("rms_error"))
        .collect();
    let compared: Vec<String> = of(&three, "behaviors", "1")
        .iter()
        .map(|l| l.split(',').nth(4).expect("error_vs_own").to_string())
        .collect();
    assert_eq!(own, compared);
}

#[test]
fn bad_comparisons_are_usage_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out").display().to_string();
    let cases: [(&[&str], &str); 6] = [
        (
            &["examples/peg_in_hole.hyb", "--compare", "actions"],
            "at least two",
        ),
        (
            &["examples/peg_in_hole.hyb", "--compare", "actions,bogus"],
            "unknown choice set `bogus`",
        ),
        (
            &["examples/peg_in_hole.hyb", "--compare", "actions,actions"],
            "named twice",
        ),
        (
            &[
                "examples/peg_in_hole.hyb",
                "--compare",
                "actions,behaviors",
                "--seeds",
                "0",
            ],
            "from 1 to 100",
        ),
        (&["examples/peg_in_hole.hyb", "--seeds", "3"], "--compare"),
        (
            &["examples/thermostat.hyb", "--compare", "actions,behaviors"],
            "declares no behavior",
        ),
    ];
    for (args, message) in cases {
        let mut all = vec!["learn"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", &out]);
        let o = hybridc(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    assert!(!dir.path().join("out").exists(), "nothing is written");
}

/// Figure 3 with TD(0) control (`--algorithm td0_control`, alpha 1, exploration 0.3; the
/// peg is deterministic, so each greedy update is the exact backup): over actions every seed
/// reaches the optimum, over behaviors its own solution, and the behaviors' error vs the
/// optimum ends at the FLOOR derived above.
#[test]
fn figure3_with_td0_control_reaches_each_sets_own_optimum() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().display().to_string();
    let o = hybridc(&[
        "learn",
        "examples/peg_in_hole.hyb",
        "--compare",
        "actions,behaviors",
        "--out",
        &out,
        "--algorithm",
        "td0_control",
        "--alpha",
        "1",
        "--epsilon",
        "0.3",
        "--seeds",
        "5",
        "--episodes",
        "1500",
    ]);
    assert_success(&o, "learn --compare --algorithm td0_control");
    let stdout = String::from_utf8(o.stdout).expect("utf-8");
    assert!(stdout.contains("actions (td0_control):"), "{stdout}");
    assert!(stdout.contains("behaviors (td0_control):"), "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("compare.csv")).expect("compare.csv");
    let rows = rows(&csv);
    assert_eq!(rows.len(), 2 * 5 * 1500);
    for seed in 0..5 {
        let a = last(&rows, "actions", seed);
        assert!(a.vs_optimal < 1e-9, "actions seed {seed}: {}", a.vs_optimal);
        let b = last(&rows, "behaviors", seed);
        assert!(b.vs_own < 1e-9, "behaviors seed {seed}: {}", b.vs_own);
        assert!((b.vs_optimal - FLOOR).abs() < 1e-8, "{}", b.vs_optimal);
    }
    figure_is_drawn_for(dir.path(), "td0_control");
}
