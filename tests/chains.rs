//! Chains of autonomous jumps after a flow step (`tests/models/chains.hyb`: six wall and
//! threshold jumps in one mode whose guards can hold together, up to four in a row): the
//! sequences whose guards cannot hold together are not built, and the values and the policy
//! stay those of the version that built every sequence as its own choice. The pinned figures
//! were computed by that version (commit eb4039c, `hybridc run --tolerance 1e-12 --method
//! value_iteration`), from its `values.csv`; compiled, and for four jumps interpreted too.

mod common;

use common::{chosen, compiled, lowered, solved_exactly};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::{Method, Model};

const CHAINS: &str = include_str!("models/chains.hyb");

/// The model with its first `jumps` jumps.
fn with_jumps(jumps: usize) -> String {
    let mut seen = 0;
    CHAINS
        .lines()
        .filter(|l| {
            if l.starts_with("jump ") {
                seen += 1;
                seen <= jumps
            } else {
                true
            }
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

/// What eb4039c computed for a model: the number of infinite states, the sum of the finite
/// values, and at some states `(x, y)` the value and the choice taken.
struct Pinned {
    jumps: usize,
    /// Choices the old version built (every sequence of up to four jumps, per control level).
    old_choices: usize,
    inf: usize,
    sum: f64,
    at: &'static [((f64, f64), f64, &'static str)],
}

const PINNED: [Pinned; 2] = [
    Pinned {
        jumps: 4,
        old_choices: 3 * 341,
        inf: 0,
        sum: 1947.157161244937,
        at: &[
            ((0.0, 0.0), 43.96701420655076, "u=-1:jump:left:jump:bottom"),
            ((0.0, 2.0), 41.01325514550339, "u=1:jump:left"),
            ((2.0, 2.0), 25.330789604273697, "u=1"),
            ((5.0, 0.0), 13.89122645727176, "u=1:jump:bottom"),
        ],
    },
    Pinned {
        jumps: 6,
        old_choices: 3 * 1555,
        inf: 0,
        sum: 1537.765834542033,
        at: &[
            ((0.0, 0.0), 43.90295250037691, "u=-1:jump:left:jump:bottom"),
            ((2.0, 2.0), 25.278287092609432, "u=1"),
            ((9.0, 1.0), 9.888313810682329, "u=-1:jump:skew:jump:skew"),
            ((10.0, 3.0), 10.785005367568045, "u=1:jump:right"),
            (
                (10.0, 10.0),
                14.517240542784824,
                "u=-1:jump:top:jump:fold:jump:fold",
            ),
        ],
    },
];

#[test]
fn chained_jumps_keep_the_values_of_every_sequence_built() {
    for p in &PINNED {
        let ir = lowered(&with_jumps(p.jumps), Use::Actions);
        assert!(
            ir.choices.len() < p.old_choices,
            "{} jumps: {} choices",
            p.jumps,
            ir.choices.len()
        );
        let jit = compiled(&ir);
        let interp = Interpreter::new(ir.clone());
        // The interpreter solves the smaller model only (a debug build takes minutes on the
        // larger one; `compiler/tests/differential.rs` checks that the two agree on it).
        let models: Vec<&dyn Model> = if p.jumps <= 4 {
            vec![&jit, &interp]
        } else {
            vec![&jit]
        };
        for m in models {
            let sol = solved_exactly(m, Method::ValueIteration);
            let inf = sol.values.iter().filter(|v| v.is_infinite()).count();
            let sum: f64 = sol.values.iter().filter(|v| v.is_finite()).sum();
            assert_eq!(inf, p.inf, "{} jumps", p.jumps);
            assert!(
                (sum - p.sum).abs() <= 1e-9 * p.sum,
                "{} jumps: {sum}",
                p.jumps
            );
            for &((x, y), value, choice) in p.at {
                // The grid's step is 1: the grid index is the value.
                let s = ir.layout.encode(0, &[x as i64, y as i64]).expect("a state");
                let v = sol.values[s as usize];
                assert!((v - value).abs() <= 1e-9 * value, "({x}, {y}): {v}");
                assert_eq!(chosen(m, &sol, s as usize), choice, "({x}, {y})");
            }
        }
    }
}
