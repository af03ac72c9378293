//! A short deterministic fuzz run of the whole pipeline, as a normal test: the examples and
//! the diagnostic tests, mutated byte-wise and spliced with a fixed seed and case count, go
//! through decode, the front end (16 MiB budget), lowering for every `use`, cranelift and a
//! few value-iteration sweeps. The case itself is the one the `pipeline` cargo-fuzz target
//! runs (`fuzz/src/pipeline_case.rs`); `docs/fuzzing.md` describes both.

#[path = "../../fuzz/src/pipeline_case.rs"]
mod pipeline_case;

use pipeline_case::Reached;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::path::Path;

/// Cases of the mutation run (fixed, like the seed, so the run is the same everywhere).
const CASES: u32 = 1500;

/// Every `.hyb` file of `examples/`, `tests/diagnostics/` and `fuzz/seeds/` (small variants
/// of the examples that fit the case's budget), sorted by path.
fn seeds() -> Vec<Vec<u8>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut paths = Vec::new();
    for dir in ["examples", "tests/diagnostics", "fuzz/seeds"] {
        for entry in std::fs::read_dir(root.join(dir)).expect("seed folder") {
            let path = entry.expect("seed entry").path();
            if path.extension().is_some_and(|e| e == "hyb") {
                paths.push(path);
            }
        }
    }
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read(p).expect("seed"))
        .collect()
}

/// Applies byte edits (remove, insert, overwrite) and an optional splice of another seed.
fn mutate(
    seeds: &[Vec<u8>],
    which: usize,
    edits: &[(usize, u8, u8)],
    splice: Option<(usize, usize, usize)>,
) -> Vec<u8> {
    let mut bytes = seeds[which % seeds.len()].clone();
    if let Some((other, from, len)) = splice {
        let other = &seeds[other % seeds.len()];
        if !other.is_empty() && !bytes.is_empty() {
            let from = from % other.len();
            let end = (from + len % 200).min(other.len());
            let at = from % bytes.len();
            bytes.splice(at..at, other[from..end].iter().copied());
        }
    }
    for &(pos, byte, op) in edits {
        if bytes.is_empty() {
            break;
        }
        let p = pos % bytes.len();
        match op {
            0 => {
                bytes.remove(p);
            }
            1 => bytes.insert(p, byte),
            2 => bytes[p] = byte,
            // Digits and operators are where the numeric edge cases are.
            _ => bytes[p] = b"0123456789.-+*/^e"[byte as usize % 17],
        }
    }
    bytes
}

#[test]
fn every_seed_goes_through_the_pipeline_without_a_panic() {
    let seeds = seeds();
    assert!(seeds.len() >= 6, "the seeds are missing");
    let solved = seeds
        .iter()
        .filter(|s| pipeline_case::run(s) == Reached::Solved)
        .count();
    // The examples reach the solver, so the mutation run below starts from models that do.
    assert!(solved >= 5, "only {solved} seeds reached the solver");
}

#[test]
fn mutated_seeds_go_through_the_pipeline_without_a_panic() {
    let seeds = seeds();
    let config = Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let reached = std::cell::RefCell::new([0usize; 3]);
    let strategy = (
        any::<usize>(),
        proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..4), 1..6),
        proptest::option::weighted(0.2, (any::<usize>(), any::<usize>(), any::<usize>())),
    );
    runner
        .run(&strategy, |(which, edits, splice)| {
            let bytes = mutate(&seeds, which, &edits, splice);
            let r = pipeline_case::run(&bytes);
            reached.borrow_mut()[r as usize] += 1;
            Ok(())
        })
        .expect("no case panics");
    // Not vacuous: some mutants still check, compile and are solved.
    let reached = reached.into_inner();
    assert!(reached[Reached::Solved as usize] > 0, "{reached:?}");
}
