//! The remainder `a % b` (`mod(a, b)`, docs/language.md "Types"): `a - b * floor(a / b)`,
//! with the sign of `b`. Constants fold to the hand-computed remainders; a model that prices
//! odd cells and every third cell is solved to the values of a backward pass written here
//! by hand; a constant divisor 0 is H0026.

mod common;

use common::{compiled, hybridc, lowered, solved};
use hybridc_compiler::model::Use;

/// A walk to 20: `step` costs 1, 3 more on odd cells and 2 more where `x` is a multiple of
/// 3 (written as `mod(x - 3, 3) == 0`); `leap` skips two cells for 1 from cells 4, 9, 14, 19
/// (`x % 5 == 4`; from 19 it would leave the range and is not allowed).
const PARITY: &str = "system parity
state x: int in 0..20
target x == 20
start x == 0
action step { x := x + 1 } cost 1 + 3 * (x % 2) + 2 * (if mod(x - 3, 3) == 0 then 1 else 0)
action leap when x % 5 == 4 && x <= 18 { x := x + 2 } cost 1
";

/// The values of `PARITY` by a backward pass over the cells.
fn parity_values() -> Vec<f64> {
    let mut v = vec![0.0; 22];
    for x in (0..20).rev() {
        let step = 1 + 3 * (x % 2) + if x % 3 == 0 { 2 } else { 0 };
        let mut best = step as f64 + v[x + 1];
        if x % 5 == 4 && x <= 18 {
            best = best.min(1.0 + v[x + 2]);
        }
        v[x] = best;
    }
    v.truncate(21);
    v
}

#[test]
fn a_model_priced_by_remainders_has_the_hand_computed_values() {
    let m = compiled(&lowered(PARITY, Use::Actions));
    let sol = solved(&m);
    let exact = parity_values();
    assert_eq!(exact[0], 48.0);
    for (x, v) in exact.iter().enumerate() {
        assert!(
            (sol.values[x] - v).abs() <= 1e-9,
            "V({x}) = {}, not {v}",
            sol.values[x]
        );
    }
}

#[test]
fn constant_remainders_take_the_sign_of_the_divisor() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("consts.hyb");
    let source = "system consts
const A = 7 % 3
const B = -7 % 3
const C = 7 % -3
const D = mod(7.5, 2)
const E = 2 + 9 % 4 * 3
state x: int in 0..1
target x == 0
action a { x := x - 1 } cost 1
";
    std::fs::write(&path, source).expect("written");
    let out = hybridc(&["emit", "model", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    // `%` binds like `*`: 2 + ((9 % 4) * 3) = 5.
    for line in [
        "const A = 1 : int",
        "const B = 2 : int",
        "const C = -2 : int",
        "const D = 1.5 : real",
        "const E = 5 : int",
    ] {
        assert!(text.contains(line), "{line} not in:\n{text}");
    }
}

#[test]
fn a_constant_zero_divisor_is_an_error_at_the_divisor() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("zero.hyb");
    std::fs::write(
        &path,
        "system zero\nstate x: int in 0..3\ntarget x == 0\naction a { x := x - 1 } cost x % 0\n",
    )
    .expect("written");
    let out = hybridc(&["run", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("H0026") && err.contains("the divisor of `mod` is 0"),
        "{err}"
    );
    assert!(err.contains("zero.hyb:4:"), "{err}");
}
