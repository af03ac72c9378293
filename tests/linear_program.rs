//! `method linear_program` against independent references and against value iteration.
//!
//! - every example (on a grid small enough for the LP's size limit) agrees with value
//!   iteration run to a residual of 1e-12: the same infinite states, values within 1e-7
//!   relative, and a policy that is greedy for value iteration's values;
//! - the slip grid at N = 6 (undiscounted, probabilistic) is exact against policy
//!   iteration in numpy (`tests/linear_program/slip_grid.py`);
//! - the peg (a maximizing model) is exact against the hand-computed table of `tests/peg.rs`;
//! - the inventory example's (s, S) band and values are those of
//!   `tests/inventory/reference.py` (value iteration in numpy and an exhaustive search over
//!   the (s, S) policies, each evaluated by a linear solve), under value iteration, policy
//!   iteration and the linear program; at a discount of 0.999 the LP matches its exact V(0);
//! - a model above the size limit is refused by `run` with exit 1 and a message that names
//!   the limit and the alternatives.

mod common;

use common::{compiled, example, hybridc, solved_to};
use hybridc_compiler::check::Override;
use hybridc_compiler::{estimate, lower};
use hybridc_ir::kernel::KernelIr;
use hybridc_runtime::{Method, Model, NO_CHOICE, Solution};

/// The kernel IR of an example with overrides (`--set`, `--grid`, `--control`).
fn lowered_with(name: &str, overrides: &[Override]) -> KernelIr {
    let front = hybridc_compiler::front_end(&example(name), overrides, estimate::DEFAULT_BUDGET);
    let errors: Vec<_> = front.diagnostics.iter().filter(|d| d.is_error()).collect();
    assert!(errors.is_empty(), "{name}: {errors:?}");
    let model = front.model.expect("checks");
    lower::lower(&model, model.solve.use_).expect("lowers")
}

/// The Q-value of choice `c` at `s` under `values`, read as every method reads it (the
/// feasible corners of an interpolated step renormalized); `None` where not allowed.
fn q_value(model: &dyn Model, values: &[f64], s: usize, c: u32) -> Option<f64> {
    let mut succ = Vec::new();
    let step = model.successors(s, c, &mut succ).expect("evaluates")?;
    if model.renormalized(c)
        && !hybridc_runtime::within_feasible(&mut succ, |t| values[t].is_finite())
    {
        return None;
    }
    let mean: f64 = succ
        .iter()
        .filter(|e| e.1 != 0.0)
        .map(|&(t, p)| p * values[t])
        .sum();
    Some(step.cost + step.discount * mean)
}

/// Asserts that `lp` agrees with value iteration's `vi`: the same infinite states, values
/// within `rel`, and the LP's choice at every state is within `rel` of the best Q-value
/// under value iteration's values.
fn assert_agrees(name: &str, model: &dyn Model, vi: &Solution, lp: &Solution, rel: f64) {
    let objective = model.objective();
    for s in 0..model.num_states() {
        let (a, b) = (vi.values[s], lp.values[s]);
        assert_eq!(
            a.is_finite(),
            b.is_finite(),
            "{name}: state {s}: {a} vs {b}"
        );
        if !a.is_finite() {
            assert_eq!(lp.policy[s], NO_CHOICE, "{name}: state {s}");
            continue;
        }
        let scale = a.abs().max(1.0);
        assert!(
            (a - b).abs() <= rel * scale,
            "{name}: state {s}: {a} vs {b}"
        );
        if model.terminal(s).is_some() {
            continue;
        }
        let best = (0..model.num_choices() as u32)
            .filter_map(|c| q_value(model, &vi.values, s, c))
            .reduce(|x, y| if objective.better(y, x) { y } else { x })
            .expect("a feasible state has a choice");
        let taken = q_value(model, &vi.values, s, lp.policy[s]).expect("allowed");
        assert!(
            (taken - best).abs() <= rel * scale,
            "{name}: state {s}: the LP's choice `{}` gives {taken}, the best {best}",
            model.choice_name(lp.policy[s])
        );
    }
}

#[test]
fn every_example_agrees_with_value_iteration() {
    // Each example at a grid whose LP is within the size limit (the discrete ones as
    // written, the slip grid at N = 20).
    let cases: Vec<(&str, Vec<Override>)> = vec![
        ("peg_in_hole", vec![]),
        ("slip_grid", vec![Override::constant("N", "20")]),
        ("inventory", vec![]),
        ("thermostat", vec![]),
        (
            "bouncing_ball",
            vec![Override::grid("h", "21"), Override::grid("v", "21")],
        ),
        (
            "gearbox",
            vec![Override::grid("x", "16"), Override::grid("v", "11")],
        ),
        ("stairs", vec![Override::grid("x", "31")]),
    ];
    for (name, overrides) in cases {
        let ir = lowered_with(name, &overrides);
        let kernel = compiled(&ir);
        let vi = solved_to(&kernel, Method::ValueIteration, 1e-12);
        let lp = solved_to(&kernel, Method::LinearProgram, 1e-9);
        assert_eq!(lp.method, Method::LinearProgram);
        assert!(
            lp.converged && lp.residual <= 1e-9,
            "{name}: {}",
            lp.residual
        );
        assert_agrees(name, &kernel, &vi, &lp, 1e-7);
    }
}

#[test]
fn the_slip_grid_is_exact() {
    // tests/linear_program/slip_grid.py: policy iteration in numpy, exact linear solves.
    let reference = [
        ((0, 0), 12.2188348250577),
        ((2, 3), 6.42657017674136),
        ((4, 5), 1.40646507710137),
        ((5, 4), 1.40646507710137),
        ((5, 0), 6.90029494002927),
    ];
    let ir = lowered_with("slip_grid", &[Override::constant("N", "6")]);
    let kernel = compiled(&ir);
    let lp = solved_to(&kernel, Method::LinearProgram, 1e-12);
    for ((x, y), value) in reference {
        let s = ir.layout.encode(0, &[x, y]).expect("in range") as usize;
        assert!(
            (lp.values[s] - value).abs() <= 1e-11 * value,
            "V(x={x}, y={y}) = {} (want {value})",
            lp.values[s]
        );
    }
}

#[test]
fn the_peg_a_maximizing_model_is_exact() {
    // The hand-computed values of tests/peg.rs (V = max_a r + 0.9 V', V(goal) = 1000).
    let table = [
        ((1, 2), 718.69, "right"),
        ((1, 3), 652.661, "right"),
        ((2, 2), 804.1, "right"),
        ((2, 3), 726.29, "right"),
        ((3, 2), 899.0, "down"),
        ((3, 3), 808.1, "down"),
        ((4, 3), 726.29, "left"),
        ((5, 2), 718.69, "left"),
    ];
    let ir = lowered_with("peg_in_hole", &[]);
    let kernel = compiled(&ir);
    let lp = solved_to(&kernel, Method::LinearProgram, 1e-12);
    for ((x, z), value, action) in table {
        let s = ir.layout.encode(0, &[x, z]).expect("in range") as usize;
        assert!(
            (lp.values[s] - value).abs() < 1e-9,
            "V(x={x}, z={z}) = {}",
            lp.values[s]
        );
        assert_eq!(kernel.choice_name(lp.policy[s]), action, "at ({x}, {z})");
    }
    let solid = ir.layout.encode(0, &[1, 1]).expect("in range") as usize;
    assert_eq!(lp.values[solid], f64::NEG_INFINITY);
}

/// `tests/inventory/reference.py`: V(x) for x = -10..=20 (to 12 digits), the band s = 1,
/// S = 7.
const INVENTORY: [f64; 31] = [
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    135.805724617,
    130.844082373,
    128.176603876,
    126.358200092,
    124.728809005,
    123.997106451,
    123.805724617,
    124.201111246,
    125.19662131,
    126.740935938,
    128.833253013,
    131.454575485,
    134.58780993,
    138.219428273,
    142.334004611,
    146.917412093,
    151.955884609,
    157.435916669,
    163.34450906,
    169.669007173,
];

#[test]
fn the_inventory_policy_is_the_s_s_band() {
    let ir = lowered_with("inventory", &[]);
    let kernel = compiled(&ir);
    for method in [
        Method::ValueIteration,
        Method::PolicyIteration,
        Method::LinearProgram,
    ] {
        let sol = solved_to(&kernel, method, 1e-12);
        for (i, want) in INVENTORY.iter().enumerate() {
            let x = i as i64 - 10;
            let s = ir.layout.encode(0, &[x]).expect("in range") as usize;
            // The reference has 12 significant digits.
            assert!(
                (sol.values[s] - want).abs() <= 1e-11 * want,
                "{method}: V({x}) = {} (want {want})",
                sol.values[s]
            );
            let action = kernel.choice_name(sol.policy[s]);
            let band = if x <= 1 { "switch:order[x=7]" } else { "wait" };
            assert_eq!(action, band, "{method}: at x = {x}");
        }
    }
}

#[test]
fn the_inventory_near_a_discount_of_one_is_exact() {
    // `python3 tests/inventory/reference.py 0.999`: the best (s, S) policy, (1, 7) again,
    // evaluated by a linear solve: V(0) = 6466.069669547826. Value iteration's sweep
    // tolerance allows an error of up to tolerance / (1 - 0.999) here; the LP has none.
    let ir = lowered_with("inventory", &[Override::constant("BETA", "0.999")]);
    let kernel = compiled(&ir);
    let lp = solved_to(&kernel, Method::LinearProgram, 1e-12);
    let s = ir.layout.encode(0, &[0]).expect("in range") as usize;
    let want = 6466.069669547826;
    assert!(
        (lp.values[s] - want).abs() <= 1e-12 * want,
        "V(0) = {} (want {want})",
        lp.values[s]
    );
    assert_eq!(kernel.choice_name(lp.policy[s]), "switch:order[x=7]");
}

#[test]
fn run_solves_by_linear_program_and_refuses_a_model_above_the_limit() {
    let peg = format!("{}/examples/peg_in_hole.hyb", env!("CARGO_MANIFEST_DIR"));
    let o = hybridc(&["run", &peg, "--method", "linear_program"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("method     linear program"), "{out}");
    assert!(out.contains("expected value 713.2004"), "{out}");
    // The slip grid at N = 100: 10^4 states, 4 choices, 3 successors each.
    let grid = format!("{}/examples/slip_grid.hyb", env!("CARGO_MANIFEST_DIR"));
    let o = hybridc(&["run", &grid, "--method", "linear_program"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("error: the model is too large for method linear_program")
            && err.contains("the limit is 20000 (state, choice, successor) entries")
            && err.contains("use value_iteration, policy_iteration or interval_iteration"),
        "{err}"
    );
}
