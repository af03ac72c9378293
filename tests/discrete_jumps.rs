//! Autonomous jumps in a mode without a flow are urgent: where a jump's guard holds, the
//! enabled jumps are the only choices. Values pinned by hand.
//!
//! The model: `x` in 0..4, target `x == 4` (in both modes), `inc` moves `x` up by one at a
//! cost of 1. In `low` the jump `trap` is forced at `x == 3`: back to `x = 0` in `high`, cost 5. So
//! V(high, x) = 4 - x; V(low, 3) = 5 + V(high, 0) = 9 (`inc` is not allowed there);
//! V(low, x) = (3 - x) + 9 for x < 3: 12, 11, 10.

mod common;

use common::{METHODS, chosen, compiled, lowered, solved_exactly};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_runtime::{Method, Model};

const URGENT: &str = "system urgent
state x: int in 0..4
target x == 4
mode low {
  action inc { x := x + 1 } cost 1
  jump trap when x == 3 -> high { x := 0 } cost 5
}
mode high {
  action inc { x := x + 1 } cost 1
}
";

#[test]
fn a_jump_in_a_mode_without_a_flow_is_taken_where_its_guard_holds() {
    let ir = lowered(URGENT, Use::All);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    let table = [
        (0, 0, 12.0, "inc"),
        (0, 1, 11.0, "inc"),
        (0, 2, 10.0, "inc"),
        (0, 3, 9.0, "jump:trap"),
        (0, 4, 0.0, ""),
        (1, 0, 4.0, "inc"),
        (1, 3, 1.0, "inc"),
        (1, 4, 0.0, ""),
    ];
    for (name, m) in [("compiled", &jit as &dyn Model), ("interpreted", &interp)] {
        for method in METHODS {
            let sol = solved_exactly(m, method);
            for (mode, x, value, action) in table {
                let s = ir.layout.encode(mode, &[x]).expect("in range") as usize;
                assert!(
                    (sol.values[s] - value).abs() < 1e-9,
                    "{name} {method}: V({mode}, {x}) = {}",
                    sol.values[s]
                );
                assert_eq!(
                    chosen(m, &sol, s),
                    action,
                    "{name} {method}: policy at ({mode}, {x})"
                );
            }
        }
    }
}

/// A discrete action in a model with a real variable it does not assign: the real variable
/// keeps its grid index (it used to be written as its point, an invalid kernel that cranelift's
/// verifier rejected with a panic). Every step costs 1 and is discounted by exp(-0.5), so every
/// state's value is 1 / (1 - exp(-0.5)).
#[test]
fn an_action_beside_a_real_variable_keeps_its_grid_index() {
    let source = "system mixed\nstate x: real in [0, 2]\nstate k: int in 0..3\ndiscount rate 0.5\n\
                  action tick { k := k - 1 } cost 1\nsolve { grid x: 11 }\n";
    let jit = compiled(&lowered(source, Use::All));
    let want = 1.0 / (1.0 - (-0.5f64).exp());
    let sol = solved_exactly(&jit, Method::ValueIteration);
    for (s, v) in sol.values.iter().enumerate() {
        assert!((v - want).abs() < 1e-9, "state {s}: {v} (want {want})");
    }
}
