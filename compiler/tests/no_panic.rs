//! Property tests: no input — generated token soup or mutated examples — makes the front end
//! panic; every rejected input gets at least one diagnostic. Mutated hybrid models that still
//! check are also lowered, compiled and stepped without a panic.

use hybridc_compiler::{behavior, estimate, front_end, lower, model::Use};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::Model;
use proptest::prelude::*;

const TOKENS: &[&str] = &[
    "system",
    "s",
    "\n",
    ";",
    "state",
    "x",
    ":",
    "int",
    "real",
    "in",
    "0",
    "..",
    "10",
    "[",
    "]",
    ",",
    "(",
    ")",
    "{",
    "}",
    "mode",
    "m",
    "flow",
    "x'",
    "=",
    ":=",
    "+",
    "-",
    "*",
    "/",
    "^",
    "if",
    "then",
    "else",
    "action",
    "up",
    "when",
    "jump",
    "switch",
    "->",
    "cost",
    "reward",
    "target",
    "start",
    "forbid",
    "discount",
    "0.9",
    "1e400",
    "99999999999999999999",
    "behavior",
    "repeat",
    "until",
    "blocked",
    "solve",
    "grid",
    "method",
    "|",
    "0.5",
    "any",
    "one",
    "of",
    "&&",
    "||",
    "!",
    "==",
    "<",
    "sqrt",
    "/*",
    "*/",
    "//",
    "let",
    "const",
    "periodic",
    "clamp",
];

fn check_input(text: &str) {
    let f = front_end(text, &[], estimate::DEFAULT_BUDGET);
    if f.model.is_none() {
        assert!(
            !f.diagnostics.is_empty(),
            "rejected without a diagnostic: {text:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn token_soup_never_panics(toks in proptest::collection::vec(0..TOKENS.len(), 0..60)) {
        let text = std::iter::once("system s\n").chain(toks.iter().map(|&i| TOKENS[i])).collect::<Vec<_>>().join(" ");
        check_input(&text);
    }

    #[test]
    fn mutated_examples_never_panic(which in 0usize..6, edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 1..8)) {
        let names = ["peg_in_hole", "slip_grid", "thermostat", "bouncing_ball", "gearbox", "stairs"];
        let path = format!("{}/../examples/{}.hyb", env!("CARGO_MANIFEST_DIR"), names[which]);
        let mut bytes = std::fs::read(path).expect("example");
        for (pos, byte, op) in edits {
            if bytes.is_empty() { break; }
            let p = pos % bytes.len();
            match op {
                0 => { bytes.remove(p); }
                1 => bytes.insert(p, byte % 128),
                _ => bytes[p] = byte % 128,
            }
        }
        if let Ok(text) = std::str::from_utf8(&bytes) {
            check_input(text);
        }
    }

}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Mutated models with flows, jumps, switches and `hold` behaviors that still check are
    /// lowered, compiled and stepped: lowering refuses what it cannot do with an error, and
    /// the kernels, the behavior models and one sweep never panic.
    #[test]
    fn mutated_hybrid_models_lower_compile_and_step_without_panics(
        which in 0usize..3,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 1..4),
    ) {
        let mut bytes = HYBRID[which].as_bytes().to_vec();
        for (pos, byte, op) in edits {
            if bytes.is_empty() { break; }
            let p = pos % bytes.len();
            match op {
                0 => { bytes.remove(p); }
                1 => bytes.insert(p, byte % 128),
                _ => bytes[p] = byte % 128,
            }
        }
        let Ok(text) = std::str::from_utf8(&bytes) else { return Ok(()); };
        let f = front_end(text, &[], estimate::DEFAULT_BUDGET);
        let Some(model) = f.model else { return Ok(()); };
        let Ok(ir) = lower::lower(&model, Use::All) else { return Ok(()); };
        let n = ir.layout.num_states as usize;
        if n > 5000 { return Ok(()); }
        // A lowered model always compiles: a verifier error would be a bug of the lowering.
        let jit = CompiledKernel::compile(ir.clone());
        prop_assert!(jit.is_ok(), "{:?}\n{}", jit.as_ref().err(), text);
        let jit = jit.expect("checked");
        let read = vec![0.0; n];
        let (mut v, mut p) = (vec![0.0; n], vec![0u32; n]);
        let _ = jit.update_block(0, &read, &mut v, &mut p, true, true);
        let _ = jit.update_block_rows(0, &read, &mut v, &mut p, true, false);
        for b in 0..ir.behaviors.len() {
            for s in (0..n).step_by(7) {
                let _ = behavior::macro_step(&jit, &ir, b, s, 200);
            }
        }
    }
}

/// The seeds of the hybrid-model mutations: a `hold` model with a jump, and the same with two
/// jumps, a switch with a destination set and a discrete mode with an urgent jump; a model
/// with a `periodic` and a `clamp` axis, a wrapping reset and a jump at the clamped end.
const HYBRID: [&str; 3] = [
    "system hold_line
state x: real in [0, 2]
control u: real in [0, 1]
mode a {
  invariant x <= 1.2
  flow { x' = u }
  cost 1
  jump when x >= 1 -> b { x := 1 }
}
mode b {
  flow { x' = u }
  cost 2
}
target x >= 1.5
behavior run_a = hold u = 1 until jumped
behavior half = hold u = 0.5 until time >= 0.4
solve { grid x: 21; control u: 3; dt 0.1; use all }
",
    "system mixed
state x: real in [0, 2]
state k: int in 0..3
control u: real in [-1, 1]
discount rate 0.5
mode a {
  flow { x' = u }
  cost x^2 + u^2
  jump up when x >= 1.5 -> b { x := x - 1; k := min(k + 1, 3) }
  jump edge when x >= 1.8 -> b { x := 0 }
  switch hop when x <= 0.5 -> b { x := any in [x, x + 0.4] } cost 0.1
}
mode b {
  action tick { k := max(k - 1, 0) } cost 1
  jump back when k == 0 -> a cost 0.2
}
behavior go = hold u = clamp(1 - x, -1, 1) in a until x >= 1 || time >= 2
solve { grid x: 11; control u: 3; dt 0.2 }
",
    "system ring
const PI = 3.141592653589793
state th: real in [-PI, PI] periodic
state v: real in [0, 2] clamp
control u in {-1, 0, 1}
discount rate 0.5
mode a {
  flow { th' = v; v' = u }
  cost 1
  jump stop when v >= 2 -> b { v := v - 3; th := th + PI }
  switch turn -> a { th := any in [th - 1, th + 1] } cost 0.5
}
mode b {
  flow { th' = -1 }
  cost 1
}
target abs(th) <= 0.2
behavior spin = hold u = 1 until jumped || time >= 1
solve { grid th: 12; grid v: 5; dt 0.3 }
",
];
