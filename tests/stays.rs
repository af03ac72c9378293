//! Branches back to the state itself are solved for in each update (`docs/language.md`,
//! "Sweep order"): a slow chain converges in a few sweeps instead of climbing its own loops,
//! the values are those of the closed forms, and a choice that only stays is never taken
//! for free. Compiled and interpreted alike.

mod common;

use common::{chosen, compiled, lowered, solved_exactly};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::{Method, Model};

/// A chain of `N` + 1 states that moves on with probability 0.01 a step (else stays), cost
/// 1 a step, and a `wait` that only stays at cost 1.
const SLOW_CHAIN: &str = "system slow_chain
const N = 200
state x: int in 0..N
target x == N
start x == 0
action go { 0.01: x := x + 1 | 0.99: } cost 1
action wait { } cost 1
";

/// The same chain discounted by 0.9, maximizing a reward of 1 a step; it moves on with
/// probability 0.5.
const DISCOUNTED_CHAIN: &str = "system discounted_chain
objective maximize reward
discount 0.9
const N = 50
state x: int in 0..N
target x == N
start x == 0
action go { 0.5: x := x + 1 | 0.5: } reward 1
";

#[test]
fn a_slow_chain_is_solved_in_a_few_sweeps_to_its_closed_form() {
    let ir = lowered(SLOW_CHAIN, Use::Actions);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for m in [&jit as &dyn Model, &interp] {
        let sol = solved_exactly(m, Method::ValueIteration);
        for x in 0..=200i64 {
            let s = ir.layout.encode(0, &[x]).expect("a state") as usize;
            // Expected steps to move on are 1 / 0.01 = 100 per state left.
            let exact = 100.0 * (200 - x) as f64;
            let v = sol.values[s];
            assert!((v - exact).abs() <= 1e-9 * exact.max(1.0), "x = {x}: {v}");
            if x < 200 {
                assert_eq!(chosen(m, &sol, s), "go", "x = {x}");
            }
        }
        // Solving the loops makes one backward sweep exact; updating with the old value of
        // the state would need about 2,700 sweeps to shrink an error by 1e-12 (0.99^k).
        assert!(sol.sweeps <= 10, "{} sweeps", sol.sweeps);
    }
}

#[test]
fn a_discounted_chain_with_loops_has_the_values_of_its_recursion() {
    let ir = lowered(DISCOUNTED_CHAIN, Use::Actions);
    // V(N) = 0 and V(x) = 1 + 0.9 (0.5 V(x + 1) + 0.5 V(x)), so V(x) = (1 + 0.45 V(x + 1)) / 0.55.
    let mut exact = vec![0.0f64; 51];
    for x in (0..50).rev() {
        exact[x] = (1.0 + 0.45 * exact[x + 1]) / 0.55;
    }
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    for m in [&jit as &dyn Model, &interp] {
        let sol = solved_exactly(m, Method::ValueIteration);
        for (x, &e) in exact.iter().enumerate() {
            let s = ir.layout.encode(0, &[x as i64]).expect("a state") as usize;
            let v = sol.values[s];
            assert!(
                (v - e).abs() <= 1e-9 * e.max(1.0),
                "x = {x}: {v} against {e}"
            );
        }
        assert!(sol.error_bound.is_some_and(|e| e <= 1e-12));
    }
}
