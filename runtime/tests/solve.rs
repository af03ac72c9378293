//! End-to-end tests of the solvers on small hand-written models.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use hybridc_runtime::explicit::ExplicitModel;
use hybridc_runtime::reference::SlipGrid;
use hybridc_runtime::{
    Method, Model, ModelError, NO_CHOICE, Objective, Solution, SolveError, SolveOptions, Step,
    Sweep, solve,
};
use proptest::prelude::*;

fn options(method: Method) -> SolveOptions {
    SolveOptions {
        method,
        tolerance: 1e-12,
        ..SolveOptions::default()
    }
}

fn run(model: &dyn Model, method: Method) -> Solution {
    solve(model, &options(method)).unwrap_or_else(|e| panic!("{method}: {e}"))
}

const ALL: [Method; 4] = [
    Method::ValueIteration,
    Method::PolicyIteration,
    Method::IntervalIteration,
    Method::LinearProgram,
];

fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len());
    for (s, (x, y)) in a.iter().zip(b).enumerate() {
        let ok = x == y || (x - y).abs() <= tol * x.abs().max(1.0);
        assert!(ok, "{what}: state {s}: {x} vs {y}");
    }
}

fn assert_bounds(sol: &Solution, exact: &[f64]) {
    let (lo, hi) = (sol.lower.as_ref().unwrap(), sol.upper.as_ref().unwrap());
    for s in 0..exact.len() {
        assert!(
            lo[s] <= sol.values[s] && sol.values[s] <= hi[s],
            "state {s}"
        );
        if exact[s].is_infinite() {
            assert!(lo[s] == exact[s] && hi[s] == exact[s], "state {s}");
            continue;
        }
        let slack = 1e-9 * exact[s].abs().max(1.0);
        assert!(
            lo[s] <= exact[s] + slack,
            "lower {} > exact {}",
            lo[s],
            exact[s]
        );
        assert!(
            hi[s] >= exact[s] - slack,
            "upper {} < exact {}",
            hi[s],
            exact[s]
        );
    }
}

/// States `0..=len`, target 0; state `k` walks to `k - 1` at cost 1: `V(k) = k`.
fn walk(len: usize) -> ExplicitModel {
    let mut m = ExplicitModel::new(len + 1, 1, Objective::Minimize);
    m.set_target(0, 0.0);
    for k in 1..=len {
        m.add_choice(k, 0, 1.0, 1.0, &[(k - 1, 1.0)]);
    }
    m
}

#[test]
fn unit_walk_has_value_k() {
    let m = walk(50);
    let exact: Vec<f64> = (0..=50).map(|k| k as f64).collect();
    for method in ALL {
        for block_size in [1, 7, 4096] {
            let opts = SolveOptions {
                block_size,
                ..options(method)
            };
            let sol = solve(&m, &opts).unwrap();
            assert_close(
                &sol.values,
                &exact,
                1e-9,
                &format!("{method} bs {block_size}"),
            );
            assert_eq!(sol.policy[0], NO_CHOICE);
            assert!(sol.policy[1..].iter().all(|&c| c == 0));
            assert!(sol.converged);
            if method == Method::IntervalIteration {
                assert_bounds(&sol, &exact);
            }
        }
    }
}

#[test]
fn discounted_geometric_sum() {
    // State 0 loops at cost 1 with discount 0.9 (value 10); state 1 pays 2 then moves to 0
    // with discount 0.5 (value 2 + 0.5 * 10 = 7); no target.
    let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
    m.add_choice(0, 0, 1.0, 0.9, &[(0, 1.0)]);
    m.add_choice(1, 0, 2.0, 0.5, &[(0, 1.0)]);
    let exact = [10.0, 7.0];
    for method in ALL {
        let sol = run(&m, method);
        assert_close(&sol.values, &exact, 1e-9, &method.to_string());
        if method == Method::IntervalIteration {
            assert_bounds(&sol, &exact);
        }
    }
}

/// Two decision states and a target (state 2); see the test for the hand solution.
fn two_state() -> ExplicitModel {
    let mut m = ExplicitModel::new(3, 2, Objective::Minimize);
    m.set_target(2, 0.0);
    // State 0: `a` costs 1 and reaches the target with probability 1/2 (value 2);
    // `b` costs 3 and reaches it surely (value 3).
    m.add_choice(0, 0, 1.0, 1.0, &[(2, 0.5), (0, 0.5)]);
    m.add_choice(0, 1, 3.0, 1.0, &[(2, 1.0)]);
    // State 1: `a` costs 1 and moves to state 0 (value 3); `b` costs 2.5 to the target.
    m.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0)]);
    m.add_choice(1, 1, 2.5, 1.0, &[(2, 1.0)]);
    m.set_choice_name(0, "a");
    m.set_choice_name(1, "b");
    m
}

#[test]
fn two_state_mdp_by_hand() {
    let m = two_state();
    for method in ALL {
        let sol = run(&m, method);
        assert_close(&sol.values, &[2.0, 2.5, 0.0], 1e-9, &method.to_string());
        assert_eq!(sol.policy, vec![0, 1, NO_CHOICE], "{method}");
    }
}

#[test]
fn slip_grid_methods_agree() {
    let grid = SlipGrid { n: 5 };
    let vi = run(&grid, Method::ValueIteration);
    let jacobi = solve(
        &grid,
        &SolveOptions {
            sweep: Sweep::Jacobi,
            ..options(Method::ValueIteration)
        },
    )
    .unwrap();
    let pi = run(&grid, Method::PolicyIteration);
    let pi_iterative = solve(
        &grid,
        &SolveOptions {
            exact_threshold: 0,
            ..options(Method::PolicyIteration)
        },
    )
    .unwrap();
    let ii = run(&grid, Method::IntervalIteration);
    let lp = run(&grid, Method::LinearProgram);
    for (name, sol) in [
        ("jacobi", &jacobi),
        ("pi", &pi),
        ("pi iterative", &pi_iterative),
        ("interval", &ii),
    ] {
        assert_close(&vi.values, &sol.values, 1e-6, name);
    }
    // The linear program's vertex and policy iteration's dense solve are both exact.
    assert_close(&lp.values, &pi.values, 1e-10, "linear program");
    assert_bounds(&ii, &pi.values);
    assert_eq!(pi.policy, pi_iterative.policy);
    // Value iteration agrees with policy iteration on the policy wherever the best choice is
    // unique; where two choices tie exactly (the grid is symmetric about its diagonal, so at
    // (0, 0) `up` and `right` are equally good), rounding may pick either.
    let q = |s: usize, c: u32| {
        let mut out = Vec::new();
        let step = grid.successors(s, c, &mut out).unwrap().unwrap();
        step.cost + step.discount * out.iter().map(|(t, p)| p * pi.values[*t]).sum::<f64>()
    };
    for s in 0..25 {
        if vi.policy[s] != pi.policy[s] {
            let (a, b) = (q(s, vi.policy[s]), q(s, pi.policy[s]));
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1.0),
                "state {s}: {a} vs {b}"
            );
        }
    }
    // The corner next to the target goes straight to it.
    assert_eq!(pi.policy[4 * 5 + 3], 0); // (4, 3): up.
    assert_eq!(pi.policy[3 * 5 + 4], 3); // (3, 4): right.
    // Far corner: more than the 8 deterministic moves.
    assert!(pi.values[0] > 8.0 && pi.values[0] < 12.0);
    assert_eq!(pi.values[24], 0.0);
}

#[test]
fn larger_grid_with_iterative_evaluation() {
    // 2500 states: above the default dense threshold, so policy evaluation is iterative.
    let grid = SlipGrid { n: 50 };
    let opts = |method| SolveOptions {
        method,
        tolerance: 1e-10,
        block_size: 512,
        ..SolveOptions::default()
    };
    let vi = solve(&grid, &opts(Method::ValueIteration)).unwrap();
    let pi = solve(&grid, &opts(Method::PolicyIteration)).unwrap();
    let ii = solve(&grid, &opts(Method::IntervalIteration)).unwrap();
    assert_close(&vi.values, &pi.values, 1e-6, "pi");
    assert_close(&vi.values, &ii.values, 1e-6, "interval");
    assert_bounds(&ii, &ii.values);
    let (lo, hi) = (ii.lower.unwrap(), ii.upper.unwrap());
    for s in 0..2500 {
        assert!(lo[s] <= pi.values[s] + 1e-7 && pi.values[s] <= hi[s] + 1e-7);
    }
}

#[test]
fn hand_written_grid_equals_tabulated_grid() {
    let grid = SlipGrid { n: 6 };
    let table = ExplicitModel::from_model(&grid).unwrap();
    assert_eq!(table.state_name(7), "(x=1, y=1)");
    assert_eq!(table.choice_name(3), "right");
    for sweep in [Sweep::GaussSeidel, Sweep::Jacobi] {
        let opts = SolveOptions {
            sweep,
            block_size: 5,
            ..options(Method::ValueIteration)
        };
        let a = solve(&grid, &opts).unwrap();
        let b = solve(&table, &opts).unwrap();
        assert_eq!(a, b);
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let grid = SlipGrid { n: 9 };
    let configs = [
        (Method::ValueIteration, Sweep::GaussSeidel, 2000),
        (Method::ValueIteration, Sweep::Jacobi, 2000),
        (Method::PolicyIteration, Sweep::GaussSeidel, 0),
        (Method::IntervalIteration, Sweep::GaussSeidel, 0),
    ];
    for (method, sweep, exact_threshold) in configs {
        let solve_with = |threads| {
            let opts = SolveOptions {
                method,
                sweep,
                threads,
                block_size: 4,
                exact_threshold,
                tolerance: 1e-10,
                ..SolveOptions::default()
            };
            solve(&grid, &opts).unwrap()
        };
        let one = solve_with(1);
        for threads in [2, 3] {
            let other = solve_with(threads);
            assert_eq!(bits(&one.values), bits(&other.values), "{method} {threads}");
            assert_eq!(one.policy, other.policy);
            assert_eq!(one.iterations, other.iterations);
            assert_eq!(one.residual.to_bits(), other.residual.to_bits());
            if let (Some(a), Some(b)) = (&one.lower, &other.lower) {
                assert_eq!(bits(a), bits(b));
            }
        }
    }
}

/// State 0 is the target; states 1 and 2 form a loop of cost -1, and 1 may also exit to the
/// target at cost 5.
fn negative_loop() -> ExplicitModel {
    let mut m = ExplicitModel::new(3, 2, Objective::Minimize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, -1.0, 1.0, &[(2, 1.0)]);
    m.add_choice(1, 1, 5.0, 1.0, &[(0, 1.0)]);
    m.add_choice(2, 0, -1.0, 1.0, &[(1, 1.0)]);
    m.set_state_name(1, "(x=1)");
    m.set_state_name(2, "(x=2)");
    m.set_choice_name(0, "loop");
    m.set_choice_name(1, "exit");
    m
}

#[test]
fn negative_loop_without_discount_diverges() {
    let m = negative_loop();
    let opts = SolveOptions {
        max_iterations: 1000,
        ..options(Method::ValueIteration)
    };
    let err = solve(&m, &opts).unwrap_err();
    assert!(matches!(err, SolveError::Diverged { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("(x=1)") || msg.contains("(x=2)"), "{msg}");
    assert!(msg.contains("negative cost"), "{msg}");

    let err = solve(&m, &options(Method::PolicyIteration)).unwrap_err();
    assert!(matches!(err, SolveError::Diverged { .. }), "{err}");
    assert!(err.to_string().contains("loop"), "{err}");

    let err = solve(&m, &options(Method::IntervalIteration)).unwrap_err();
    assert!(matches!(err, SolveError::Unsupported(_)), "{err}");
    assert!(err.to_string().contains("nonnegative costs"), "{err}");

    // The linear program's rows V(1) <= -1 + V(2) and V(2) <= -1 + V(1) have no solution.
    let err = solve(&m, &options(Method::LinearProgram)).unwrap_err();
    assert!(matches!(err, SolveError::Diverged { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("the linear program has no solution: a loop with negative cost"),
        "{err}"
    );
}

#[test]
fn huge_values_are_reported_as_divergence() {
    let mut m = negative_loop();
    m.add_choice(2, 0, -1e14, 1.0, &[(1, 1.0)]);
    let err = solve(&m, &options(Method::ValueIteration)).unwrap_err();
    let SolveError::Diverged { message, .. } = &err else {
        panic!("{err}");
    };
    assert!(message.contains("1e15"), "{message}");
}

#[test]
fn unreachable_target_gives_infinite_value() {
    // 0 target; 1 walks to 0; 2 loops alone; 3 reaches the target only with probability 1/2
    // (else the dead end 4, which has no choice); 5 can go to 1 or to 3.
    let mut m = ExplicitModel::new(6, 2, Objective::Minimize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0)]);
    m.add_choice(2, 0, 1.0, 1.0, &[(2, 1.0)]);
    m.add_choice(3, 0, 1.0, 1.0, &[(0, 0.5), (4, 0.5)]);
    m.add_choice(5, 0, 1.0, 1.0, &[(3, 1.0)]);
    m.add_choice(5, 1, 7.0, 1.0, &[(1, 1.0)]);
    let inf = f64::INFINITY;
    for method in ALL {
        let sol = run(&m, method);
        let exact = [0.0, 1.0, inf, inf, inf, 8.0];
        assert_close(&sol.values, &exact, 1e-12, &method.to_string());
        assert_eq!(sol.policy[2..5], [NO_CHOICE; 3], "{method}");
        assert_eq!(sol.policy[5], 1, "{method}");
        assert_eq!(sol.infeasible_states, 3, "{method}");
    }
}

#[test]
fn zero_probability_successor_of_infeasible_state_is_harmless() {
    let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0), (2, 0.0)]);
    for method in ALL {
        let sol = run(&m, method);
        let exact = [0.0, 1.0, f64::INFINITY];
        assert_close(&sol.values, &exact, 1e-12, &method.to_string());
    }
}

#[test]
fn discounted_dead_end_is_infinite() {
    // State 1 has no allowed choice; state 0 can only move there; state 2 loops discounted.
    let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
    m.add_choice(0, 0, 1.0, 0.9, &[(1, 1.0)]);
    m.add_choice(2, 0, 1.0, 0.9, &[(2, 1.0)]);
    for method in ALL {
        let sol = run(&m, method);
        let exact = [f64::INFINITY, f64::INFINITY, 10.0];
        assert_close(&sol.values, &exact, 1e-9, &method.to_string());
        assert_eq!(sol.policy[..2], [NO_CHOICE; 2], "{method}");
    }
}

#[test]
fn maximize_works() {
    // Undiscounted, rewards -1 per step: V(k) = -k, and a state that cannot reach the target
    // gets -inf.
    let mut m = ExplicitModel::new(5, 2, Objective::Maximize);
    m.set_target(0, 3.0);
    m.add_choice(1, 0, -1.0, 1.0, &[(0, 1.0)]);
    m.add_choice(2, 0, -1.0, 1.0, &[(1, 1.0)]);
    m.add_choice(2, 1, -0.5, 1.0, &[(0, 0.5), (2, 0.5)]);
    m.add_choice(3, 0, -2.0, 1.0, &[(3, 1.0)]);
    m.add_choice(4, 0, -1.0, 1.0, &[(2, 1.0)]);
    // State 2: `a` gives -1 + 2 = 1; `b` gives V = -0.5 + 0.5 * 3 + 0.5 V, so V = 2.
    let exact = [3.0, 2.0, 2.0, f64::NEG_INFINITY, 1.0];
    for method in ALL {
        let sol = run(&m, method);
        assert_close(&sol.values, &exact, 1e-9, &method.to_string());
        assert_eq!(sol.policy, vec![NO_CHOICE, 0, 1, NO_CHOICE, 0], "{method}");
        if method == Method::IntervalIteration {
            assert_bounds(&sol, &exact);
        }
    }
    // Discounted, reward 1 per step with discount 0.9: V = 10.
    let mut d = ExplicitModel::new(2, 2, Objective::Maximize);
    d.add_choice(0, 0, 1.0, 0.9, &[(0, 1.0)]);
    d.add_choice(0, 1, 0.5, 0.9, &[(1, 1.0)]);
    d.add_choice(1, 0, 2.0, 0.9, &[(0, 1.0)]);
    // V0 = max(1 + 0.9 V0, 0.5 + 0.9 V1), V1 = 2 + 0.9 V0: alternating gives
    // V0 = 0.5 + 0.9 (2 + 0.9 V0) = 2.3 + 0.81 V0 = 12.105..., better than 10.
    let v0 = 2.3 / 0.19;
    let exact = [v0, 2.0 + 0.9 * v0];
    for method in ALL {
        let sol = run(&d, method);
        assert_close(&sol.values, &exact, 1e-9, &method.to_string());
        assert_eq!(sol.policy, vec![1, 0], "{method}");
    }
}

#[test]
fn positive_reward_loop_diverges_when_maximizing() {
    let mut m = ExplicitModel::new(2, 2, Objective::Maximize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, 1.0, 1.0, &[(1, 1.0)]);
    m.add_choice(1, 1, 0.0, 1.0, &[(0, 1.0)]);
    let opts = SolveOptions {
        max_iterations: 500,
        ..options(Method::ValueIteration)
    };
    let err = solve(&m, &opts).unwrap_err();
    assert!(err.to_string().contains("positive reward"), "{err}");
    // The linear program finds the certain self-loop while it builds its rows.
    let err = solve(&m, &options(Method::LinearProgram)).unwrap_err();
    assert!(matches!(err, SolveError::Diverged { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("choice `choice 0` at state 1 stays there with positive reward"),
        "{err}"
    );
}

#[test]
fn no_discount_no_target_is_an_error() {
    let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
    m.add_choice(0, 0, 1.0, 1.0, &[(1, 1.0)]);
    m.add_choice(1, 0, 1.0, 1.0, &[(0, 1.0)]);
    for method in ALL {
        let err = solve(&m, &options(method)).unwrap_err();
        assert_eq!(err, SolveError::NoDiscountNoTarget);
        assert!(
            err.to_string()
                .contains("no state is a target and no step is discounted: values diverge")
        );
    }
}

#[test]
fn mixed_discounts_without_target() {
    // State 0 leaks (discount 0.5, cost 1: value 2); state 1 moves to 0 undiscounted at cost
    // 3 (value 5); state 2 loops undiscounted forever (infeasible).
    let mut m = ExplicitModel::new(3, 1, Objective::Minimize);
    m.add_choice(0, 0, 1.0, 0.5, &[(0, 1.0)]);
    m.add_choice(1, 0, 3.0, 1.0, &[(0, 1.0)]);
    m.add_choice(2, 0, 1.0, 1.0, &[(2, 1.0)]);
    for method in ALL {
        let sol = run(&m, method);
        assert_close(
            &sol.values,
            &[2.0, 5.0, f64::INFINITY],
            1e-9,
            &method.to_string(),
        );
    }
}

/// A model whose kernel computes NaN at state 1.
struct NanModel;

impl Model for NanModel {
    fn num_states(&self) -> usize {
        2
    }
    fn num_choices(&self) -> usize {
        1
    }
    fn objective(&self) -> Objective {
        Objective::Minimize
    }
    fn terminal(&self, state: usize) -> Option<f64> {
        (state == 0).then_some(0.0)
    }
    fn successors(
        &self,
        state: usize,
        _choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        if state == 0 {
            return Ok(None);
        }
        out.push((0, 1.0));
        Ok(Some(Step {
            cost: 1.0,
            discount: 1.0,
        }))
    }
    fn update_block(
        &self,
        first: usize,
        _read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        _in_place: bool,
        _forward: bool,
    ) -> Result<f64, ModelError> {
        for (i, (v, p)) in values.iter_mut().zip(policy.iter_mut()).enumerate() {
            (*v, *p) = if first + i == 0 {
                (0.0, NO_CHOICE)
            } else {
                (f64::NAN, 0)
            };
        }
        Ok(f64::NAN)
    }
    fn state_name(&self, state: usize) -> String {
        format!("(z={state})")
    }
}

#[test]
fn nan_is_reported_with_the_state() {
    // The linear program builds its rows through `successors`, which computes no NaN here,
    // but proving its values' error bound takes one Bellman step through `update_block`,
    // which does: it reports the NaN like every other method.
    for method in ALL {
        let err = solve(&NanModel, &options(method)).unwrap_err();
        let SolveError::NotANumber { state, message } = &err else {
            panic!("{method}: {err}");
        };
        assert_eq!(*state, 1);
        assert!(message.contains("(z=1)"), "{message}");
    }
}

#[test]
fn invalid_probabilities_are_reported() {
    let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, 1.0, 1.0, &[(0, 0.7), (1, 0.2)]);
    m.set_state_name(1, "(x=4)");
    let err = solve(&m, &SolveOptions::default()).unwrap_err();
    assert!(matches!(err, SolveError::InvalidModel { state: 1, .. }));
    let msg = err.to_string();
    assert!(msg.contains("(x=4)") && msg.contains("sum to 0.9"), "{msg}");
    let mut m = ExplicitModel::new(2, 1, Objective::Minimize);
    m.set_target(0, 0.0);
    m.add_choice(1, 0, 1.0, 1.5, &[(0, 1.0)]);
    let err = solve(&m, &SolveOptions::default()).unwrap_err();
    assert!(err.to_string().contains("discount 1.5"), "{err}");
}

#[test]
fn iteration_limit_gives_not_converged_with_partial_result() {
    let grid = SlipGrid { n: 5 };
    for method in [Method::ValueIteration, Method::IntervalIteration] {
        let opts = SolveOptions {
            max_iterations: 3,
            ..options(method)
        };
        let err = solve(&grid, &opts).unwrap_err();
        let SolveError::NotConverged {
            iterations,
            residual,
            partial,
            ..
        } = &err
        else {
            panic!("{err}");
        };
        assert_eq!(*iterations, 3);
        assert!(*residual > 1e-12);
        assert!(!partial.converged);
        assert_eq!(partial.values.len(), 25);
        assert!(err.to_string().contains("did not converge"), "{err}");
    }
}

#[test]
fn progress_is_reported() {
    let count = Arc::new(AtomicU64::new(0));
    let seen = count.clone();
    let opts = SolveOptions {
        progress: Some(Arc::new(move |_p| {
            seen.fetch_add(1, Ordering::Relaxed);
        })),
        ..options(Method::ValueIteration)
    };
    let sol = solve(&SlipGrid { n: 4 }, &opts).unwrap();
    assert_eq!(count.load(Ordering::Relaxed), sol.iterations);
    assert!(format!("{opts:?}").contains("callback"));
}

#[test]
fn empty_model() {
    // No state at all: nothing is a target and nothing can move.
    let m = ExplicitModel::new(0, 1, Objective::Minimize);
    let err = solve(&m, &SolveOptions::default()).unwrap_err();
    assert_eq!(err, SolveError::NothingMoves);
}

/// A random MDP: `n` states, 3 choices, some targets, random successors and costs.
fn random_mdp(n: usize, seed: &[u32], discounted: bool, objective: Objective) -> ExplicitModel {
    let mut m = ExplicitModel::new(n, 3, objective);
    let mut r = seed.iter().copied().cycle();
    let mut next = move || r.next().unwrap_or(0);
    m.set_target(0, (next() % 5) as f64);
    for s in 1..n {
        if next() % 7 == 0 {
            m.set_target(s, (next() % 5) as f64);
            continue;
        }
        for c in 0..3u32 {
            if next() % 4 == 0 {
                continue;
            }
            let a = next() as usize % n;
            let b = next() as usize % n;
            let p = (1 + next() % 9) as f64 / 10.0;
            let cost = 0.1 + (next() % 20) as f64 / 10.0;
            let cost = if objective == Objective::Maximize {
                -cost
            } else {
                cost
            };
            let discount = if discounted {
                0.5 + (next() % 5) as f64 / 10.0
            } else {
                1.0
            };
            m.add_choice(s, c, cost, discount, &[(a, p), (b, 1.0 - p)]);
        }
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_models_agree(
        n in 2usize..25,
        seed in proptest::collection::vec(0u32..1000, 40),
        discounted in any::<bool>(),
        maximize in any::<bool>(),
    ) {
        let objective = if maximize { Objective::Maximize } else { Objective::Minimize };
        let m = random_mdp(n, &seed, discounted, objective);
        let pi = run(&m, Method::PolicyIteration);
        let vi = run(&m, Method::ValueIteration);
        let ii = run(&m, Method::IntervalIteration);
        let lp = run(&m, Method::LinearProgram);
        let opts = SolveOptions { exact_threshold: 0, block_size: 3, ..options(Method::PolicyIteration) };
        let pi_it = solve(&m, &opts).unwrap();
        assert_close(&vi.values, &pi.values, 1e-7, "vi");
        assert_close(&ii.values, &pi.values, 1e-7, "interval");
        assert_close(&lp.values, &pi.values, 1e-9, "linear program");
        assert_close(&pi_it.values, &pi.values, 1e-7, "pi iterative");
        assert_bounds(&ii, &pi.values);
        for s in 0..n {
            prop_assert_eq!(pi.values[s].is_infinite(), pi.policy[s] == NO_CHOICE && m.terminal(s).is_none());
        }
    }
}

/// A line of states 0..=60 with the target at 0: states 1..=20 can step left (cost 1) or right,
/// states 21..=59 only right, and 60 is a dead end. So 1..=20 have value k and 21..=60 are
/// infeasible — a cascade of 40 states that must leave, which the pre-pass removes in one
/// worklist pass (it used to take one round per state).
#[test]
fn a_cascade_of_states_that_must_leave_is_infeasible_and_the_rest_exact() {
    let (n, m) = (61, 20);
    let mut model = ExplicitModel::new(n, 2, Objective::Minimize);
    model.set_target(0, 0.0);
    for k in 1..n - 1 {
        model.add_choice(k, 0, 1.0, 1.0, &[(k + 1, 1.0)]);
        if k <= m {
            model.add_choice(k, 1, 1.0, 1.0, &[(k - 1, 1.0)]);
        }
    }
    for method in ALL {
        let sol = run(&model, method);
        assert_eq!(sol.infeasible_states, n - 1 - m, "{method}");
        for k in 0..n {
            let want = if k <= m { k as f64 } else { f64::INFINITY };
            assert!(
                sol.values[k] == want || (sol.values[k] - want).abs() < 1e-9,
                "{method}: V({k}) = {}",
                sol.values[k]
            );
        }
    }
}

#[test]
fn more_threads_than_the_cap_are_invalid_options() {
    let options = SolveOptions {
        threads: hybridc_runtime::MAX_THREADS + 1,
        ..SolveOptions::default()
    };
    match hybridc_runtime::solve(&walk(3), &options) {
        Err(SolveError::InvalidOptions(m)) => assert!(m.contains("1024"), "{m}"),
        other => panic!("expected invalid options, got {other:?}"),
    }
}

/// Discounted rewards beside undiscounted steps (maximizing): state 0 harvests 3 a step,
/// discounted by 0.9, or quits to the target at reward -1 (undiscounted); state 2 walks to 0
/// (discounted, reward 0) or quits. By hand: `V(0) = 3 / (1 - 0.9) = 30`, `V(2) = 0.9 * 30 =
/// 27`. Interval iteration's constant bound there is `max(0, 3 / (1 - 0.9)) = 30`; it once
/// refused the model for the positive (but discounted) reward.
#[test]
fn interval_iteration_bounds_discounted_rewards_beside_undiscounted_steps() {
    let mut m = ExplicitModel::new(3, 2, Objective::Maximize);
    m.set_target(1, 0.0);
    m.add_choice(0, 0, 3.0, 0.9, &[(0, 1.0)]);
    m.add_choice(0, 1, -1.0, 1.0, &[(1, 1.0)]);
    m.add_choice(2, 0, 0.0, 0.9, &[(0, 1.0)]);
    m.add_choice(2, 1, -1.0, 1.0, &[(1, 1.0)]);
    let exact = [30.0, 0.0, 27.0];
    for method in ALL {
        let sol = run(&m, method);
        assert_close(&sol.values, &exact, 1e-9, &format!("{method}"));
    }
    let sol = run(&m, Method::IntervalIteration);
    let (lower, upper) = (sol.lower.unwrap(), sol.upper.unwrap());
    for s in 0..3 {
        assert!(
            lower[s] <= exact[s] + 1e-9 && exact[s] <= upper[s] + 1e-9,
            "state {s}"
        );
    }
}

/// A walk on 0..20 to 19 that moves on with probability 0.2 and back with 0.8 (blocked at
/// 0): proper, but about 4^19 (3e11) steps from 0, so `I - P` is singular to double
/// precision and a dense solve is not to be trusted. Policy iteration says so instead of
/// returning what the LU gives (values of the wrong sign, -1.6e13 on a newcomer's model
/// whose values are about 54).
#[test]
fn policy_iteration_refuses_a_policy_too_slow_to_evaluate_densely() {
    let n = 20;
    let mut m = ExplicitModel::new(n, 1, Objective::Minimize);
    m.set_target(n - 1, 0.0);
    for s in 0..n - 1 {
        m.add_choice(s, 0, 1.0, 1.0, &[(s + 1, 0.2), (s.saturating_sub(1), 0.8)]);
    }
    let opts = SolveOptions {
        method: Method::PolicyIteration,
        ..SolveOptions::default()
    };
    match solve(&m, &opts) {
        Err(SolveError::Unsupported(message)) => {
            assert!(message.contains("too close to singular"), "{message}");
        }
        other => panic!("expected the refusal, got {other:?}"),
    }
}
