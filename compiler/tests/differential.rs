//! Differential tests: the compiled kernels and the reference interpreter give the same
//! successors, the same Bellman updates (values, policy, change) and the same errors, on
//! randomly generated models and expressions.

use hybridc_compiler::{behavior::Stepper, estimate, front_end, lower, model::Use};
use hybridc_ir::interp::Interpreter;
use hybridc_jit::CompiledKernel;
use hybridc_runtime::Model;
use proptest::prelude::*;

fn int_expr() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("x".to_string()),
        Just("y".to_string()),
        (-3i64..4).prop_map(|v| format!("({v})"))
    ];
    leaf.prop_recursive(3, 16, 3, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("min({a}, {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("max({a}, {b})")),
            inner.clone().prop_map(|a| format!("abs({a})")),
            inner.clone().prop_map(|a| format!("sign({a})")),
            inner.clone().prop_map(|a| format!("floor({a} / 2)")),
            (inner.clone(), 1i64..4).prop_map(|(a, d)| format!("({a} % {d})")),
            (inner.clone(), 1i64..4).prop_map(|(a, d)| format!("mod({a}, -{d})")),
            inner.clone().prop_map(|a| format!("round({a} * 0.5)")),
            (inner.clone(), inner.clone(), inner.clone())
                .prop_map(|(c, a, b)| format!("(if {c} > 0 then {a} else {b})")),
        ]
    })
}

fn real_expr() -> impl Strategy<Value = String> {
    (int_expr(), int_expr(), 0usize..8).prop_map(|(a, b, f)| match f {
        0 => format!("sqrt(abs({a}))"),
        1 => format!("exp({a} * 0.1)"),
        2 => format!("sin({a}) + cos({b})"),
        3 => format!("{a} / ({b} * {b} + 1)"),
        4 => format!("atan2({a}, {b} + 0.5)"),
        5 => format!("tanh({a}) * 2 ^ ({b} * 0.25)"),
        6 => format!("ln(abs({a}) + 1) - clamp({b} * 0.3, -1, 1)"),
        _ => format!("max({a} * 0.5, {b} * 0.25)"),
    })
}

fn model_source() -> impl Strategy<Value = String> {
    (
        int_expr(),
        int_expr(),
        real_expr(),
        real_expr(),
        int_expr(),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(u1, u2, c1, c2, g, maximize, discount)| {
            let objective = if maximize {
                "objective maximize reward"
            } else {
                "objective minimize cost"
            };
            let word = if maximize { "reward" } else { "cost" };
            let disc = if discount { "discount 0.9" } else { "" };
            format!(
                "system random\n{objective}\n{disc}\nstate x: int in -2..3\nstate y: int in 0..4\n\
                 forbid x == 1 && y == 2\ntarget x == 3 && y == 4 {word} 5\n\
                 action a when {g} > -2 {{ 0.5: x := {u1} | 0.5: y := {u2} }} {word} {c1}\n\
                 action b {{ x := x + 1; y := clamp({u2}, 0, 4) }} {word} {c2}\n\
                 action c {{ y := y + 1 }} {word} 1\n"
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn jit_equals_interpreter(source in model_source(), seed in any::<u64>()) {
        let front = front_end(&source, &[], estimate::DEFAULT_BUDGET);
        let model = front.model.unwrap_or_else(|| panic!("generated model must check: {:?}\n{source}", front.diagnostics));
        let ir = lower::lower(&model, Use::Actions).expect("lowers");
        let jit = CompiledKernel::compile(ir.clone()).expect("compiles");
        let interp = Interpreter::new(ir);
        let n = jit.num_states();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for s in 0..n {
            for c in 0..jit.num_choices() as u32 {
                let x = jit.successors_blocked(s, c, &mut a).map(|o| o.map(|st| (st.cost.to_bits(), st.discount.to_bits())));
                let y = interp.successors_blocked(s, c, &mut b).map(|o| o.map(|st| (st.cost.to_bits(), st.discount.to_bits())));
                prop_assert_eq!(x.is_ok(), y.is_ok(), "state {} choice {}", s, c);
                if let (Ok(x), Ok(y)) = (x, y) {
                    prop_assert_eq!(x, y);
                    prop_assert_eq!(&a, &b);
                }
            }
        }
        // Sampling: the compiled sampler picks the same branch as the interpreter's rule.
        let mut r = seed | 1;
        for s in 0..n {
            for c in 0..jit.num_choices() as u32 {
                r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let u = (r >> 11) as f64 / (1u64 << 53) as f64;
                let x = Stepper::sample(&jit, s, c, u).map(|o| o.map(|(t, cost, d, b)| (t, cost.to_bits(), d.to_bits(), b)));
                let y = Stepper::sample(&interp, s, c, u).map(|o| o.map(|(t, cost, d, b)| (t, cost.to_bits(), d.to_bits(), b)));
                prop_assert_eq!(x.is_ok(), y.is_ok());
                if let (Ok(x), Ok(y)) = (x, y) {
                    prop_assert_eq!(x, y, "state {} choice {} u {}", s, c, u);
                }
            }
        }
        // Random values (a simple LCG from the seed), one Bellman update both ways.
        let mut r = seed | 1;
        let read: Vec<f64> = (0..n).map(|_| { r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((r >> 11) as f64 / (1u64 << 53) as f64) * 20.0 - 10.0 }).collect();
        for (in_place, forward) in [(false, true), (true, true), (true, false)] {
            let (mut va, mut vb) = (read.clone(), read.clone());
            let (mut pa, mut pb) = (vec![0u32; n], vec![0u32; n]);
            let ra = jit.update_block(0, &read, &mut va, &mut pa, in_place, forward);
            let rb = interp.update_block(0, &read, &mut vb, &mut pb, in_place, forward);
            prop_assert_eq!(ra.is_ok(), rb.is_ok());
            if let (Ok(ca), Ok(cb)) = (ra, rb) {
                prop_assert_eq!(ca.to_bits(), cb.to_bits());
                prop_assert_eq!(va.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), vb.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
                prop_assert_eq!(pa, pb);
            }
        }
        // The row orders, over the whole space and over a block of whole rows inside it: the
        // compiled odometer visits the states in the interpreter's order (Gauss-Seidel
        // results depend on it).
        let row = jit.row_len();
        prop_assert_eq!(row, interp.row_len());
        let blocks = [(0, n), (row, n.saturating_sub(2 * row))];
        for (first, len) in blocks.into_iter().filter(|&(_, len)| len > 0) {
            for (in_place, rows_forward) in [(true, true), (true, false), (false, true)] {
                let (mut va, mut vb) = (read[first..first + len].to_vec(), read[first..first + len].to_vec());
                let (mut pa, mut pb) = (vec![0u32; len], vec![0u32; len]);
                let ra = jit.update_block_rows(first, &read, &mut va, &mut pa, in_place, rows_forward);
                let rb = interp.update_block_rows(first, &read, &mut vb, &mut pb, in_place, rows_forward);
                prop_assert_eq!(ra.is_ok(), rb.is_ok());
                if let (Ok(ca), Ok(cb)) = (ra, rb) {
                    prop_assert_eq!(ca.to_bits(), cb.to_bits());
                    prop_assert_eq!(va.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), vb.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), "rows {} first {} len {}", rows_forward, first, len);
                    prop_assert_eq!(pa, pb);
                }
            }
        }
    }
}

/// A flow model (two real axes, a control, every integrator, a mode switch with a real reset
/// and a rate discount), with constrained axes and with a `periodic` and a `clamp` one:
/// compiled and interpreted kernels agree bit for bit on successors and Bellman updates.
#[test]
fn flows_jit_equals_interpreter() {
    let boundaries = [("", ""), (" periodic", " clamp")];
    for (scheme, (bx, bv)) in ["euler", "rk2", "rk4"]
        .into_iter()
        .flat_map(|s| boundaries.map(|b| (s, b)))
    {
        let source = format!(
            "system f\nstate x: real in [-1, 1]{bx}\nstate v: real in [-2, 2]{bv}\ncontrol u: real in [-1, 1]\n\
             discount rate 0.5\ntarget abs(x) <= 0.1 && abs(v) <= 0.2\n\
             mode a {{\n  flow {{ x' = v; v' = u - 0.3 * v^2 * sign(v) }}\n  cost x^2 + 0.1 * u^2\n\
             switch coast when v > 0 -> b {{ v := v / 2 }} cost 0.5\n}}\n\
             mode b {{\n  flow {{ x' = v; v' = -0.5 * v }}\n  cost 1 + x^2\n  switch back -> a cost 0.2\n}}\n\
             solve {{ grid x: 9; grid v: 7; control u: 3; scheme {scheme}; dt 0.1 }}\n"
        );
        assert_agree(&source, &format!("{scheme}{bx}{bv}"));
    }
}

/// A mode with six autonomous jumps that chain after a flow step (`tests/models/chains.hyb`,
/// on a 7 x 7 grid): compiled and interpreted kernels agree on every sequence's choice.
#[test]
fn jump_chains_jit_equals_interpreter() {
    let source = include_str!("../../tests/models/chains.hyb")
        .replace("grid x: 11", "grid x: 7")
        .replace("grid y: 11", "grid y: 7");
    assert_agree(&source, "chains");
}

/// Compiled and interpreted kernels of `source` (under `use actions`) agree bit for bit on
/// the successors of every state and choice and on a Bellman update in each order.
fn assert_agree(source: &str, what: &str) {
    let front = front_end(source, &[], estimate::DEFAULT_BUDGET);
    let model = front
        .model
        .unwrap_or_else(|| panic!("{:?}", front.diagnostics));
    let ir = lower::lower(&model, Use::Actions).expect("lowers");
    let jit = CompiledKernel::compile(ir.clone()).expect("compiles");
    let interp = Interpreter::new(ir);
    let n = jit.num_states();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for s in 0..n {
        for c in 0..jit.num_choices() as u32 {
            let x = jit.successors_blocked(s, c, &mut a).expect("compiled");
            let y = interp
                .successors_blocked(s, c, &mut b)
                .expect("interpreted");
            assert_eq!(
                x.map(|st| (st.cost.to_bits(), st.discount.to_bits())),
                y.map(|st| (st.cost.to_bits(), st.discount.to_bits()))
            );
            assert_eq!(a, b, "{what}: state {s} choice {c}");
        }
    }
    let read: Vec<f64> = (0..n).map(|s| (s as f64 * 0.37).sin() * 5.0).collect();
    let (mut va, mut vb) = (read.clone(), read.clone());
    let (mut pa, mut pb) = (vec![0u32; n], vec![0u32; n]);
    let ca = jit
        .update_block(0, &read, &mut va, &mut pa, true, true)
        .expect("compiled");
    let cb = interp
        .update_block(0, &read, &mut vb, &mut pb, true, true)
        .expect("interpreted");
    assert_eq!(ca.to_bits(), cb.to_bits());
    assert_eq!(
        va.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        vb.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(pa, pb);
    for rows_forward in [true, false] {
        let (mut va, mut vb) = (read.clone(), read.clone());
        let (mut pa, mut pb) = (vec![0u32; n], vec![0u32; n]);
        let ca = jit
            .update_block_rows(0, &read, &mut va, &mut pa, true, rows_forward)
            .expect("compiled");
        let cb = interp
            .update_block_rows(0, &read, &mut vb, &mut pb, true, rows_forward)
            .expect("interpreted");
        assert_eq!(ca.to_bits(), cb.to_bits());
        assert_eq!(
            va.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            vb.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "{what}: row order {rows_forward}"
        );
        assert_eq!(pa, pb);
    }
}
