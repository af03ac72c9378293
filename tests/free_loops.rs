//! Loops of steps that cost nothing, as a newcomer writes them (a free `idle`, a free coin
//! flip between two rooms, a free `pass` in a game): their choices tie exactly with choices
//! that leave, and the policy reported must still reach a target (`docs/language.md`, "Where
//! value iteration starts"); interval iteration must still converge, its bound on the side
//! that the loops hold still being deflated ("Solvers"). Values are pinned to closed forms
//! derived by hand below; the policy is checked by following it through the model's own
//! successors.

mod common;

use common::{chosen, compiled, lowered, solved, solved_exactly, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::{self as runtime, Method, Model, NO_CHOICE, Solution, SolveOptions};

/// A queue with a free `idle` (nothing happens) and a free `drop` that halves a long queue
/// half of the time. By hand: `fast` is best below 10, `V(q) = V(q - 1) + (q + 2) / 0.6`
/// from `V(0) = 0` (5, 11.67, 20, 30, 41.67 at q = 1..5), and from 10 on `drop` reaches
/// `floor(q / 2)` for free, so `V(q) = V(floor(q / 2))`: `V(40) = V(20) = V(10) = V(5)` =
/// 125 / 3.
const FREE_IDLE: &str = "system free_idle
const C = 40
state q: int in 0..C
target q == 0
start q == C
action serve { 0.3: q := q - 1 | 0.5: | 0.2: q := q + 1 } cost q
action fast  { 0.6: q := q - 1 | 0.4: } cost q + 2
action idle  { } cost 0
action drop when q >= 10 { 0.5: q := floor(q / 2) | 0.5: } cost 0
";

/// Two rooms joined by a free coin flip, declared first so that it wins exact ties, and a
/// corridor of paid steps to the exit. By hand: `V(x) = 10 - x` for x >= 1, and room 0 flips
/// to room 1 for free, `V(0) = V(1) = 9`; at room 1 the flip ties with the step on.
const FREE_FLIP: &str = "system free_flip
state x: int in 0..10
target x == 10
start x == 0
action flip when x <= 1 { 0.5: x := 1 - x | 0.5: } cost 0
action step { x := x + 1 } cost 1
";

/// The gambler of Dubins and Savage with a free `pass`: stake 1 (`timid`) or as much as
/// is needed or held (`bold`), winning with probability 0.45, until ruin or 20. In a
/// subfair game bold play is optimal: `V(10) = 0.45`, `V(5) = 0.45 V(10) = 0.2025`,
/// `V(15) = 0.45 + 0.55 V(10) = 0.6975`.
const GAMBLER: &str = "system gambler
const N = 20
const Q = 0.45
objective maximize reward
state x: int in 0..N
target x == N reward 1
target x == 0 reward 0
start x == 10
action pass { } reward 0
action timid { Q: x := x + 1 | 1 - Q: x := x - 1 } reward 0
action bold { Q: x := x + min(x, N - x) | 1 - Q: x := x - min(x, N - x) } reward 0
";

/// A fair coin walk to 4 with a free `wait` declared first: every state reaches 4 with
/// probability 1, so every value is 1 and `wait` ties with `go` everywhere. The values climb
/// to 1 by ever smaller steps, which the divergence check once took for a loop that improves
/// for ever under the tied `wait`.
const FREE_WAIT: &str = "system free_wait
objective maximize reward
state x: int in 0..4
target x == 4 reward 1
action wait { } reward 0
action go { 0.5: x := x + 1 | 0.5: x := x - 1 } reward 0
";

/// An N x N slip grid with a free `idle` everywhere and a free drift up and down the two side
/// walls. By hand: the drift along the wall x = N - 1 reaches the corner for free, so the
/// value is the expected cost of crossing to that wall by `right` (on with probability 0.8,
/// sideways otherwise, which costs nothing extra): `V(x, y) = 1.25 (N - 1 - x)`.
const DRIFT_GRID: &str = "system drift_grid
const N = 20
state x: int in 0..N-1
state y: int in 0..N-1
target x == N-1 && y == N-1
start x == 0 && y == 0
action idle { } cost 0
action drift when x == 0 || x == N-1 { 0.5: y := y + 1 | 0.5: y := y - 1 } cost 0
action up    { 0.8: y := y + 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 1
action down  { 0.8: y := y - 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } cost 1
action left  { 0.8: x := x - 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 1
action right { 0.8: x := x + 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } cost 1
";

/// The states from which following `sol`'s policy reaches a target with positive
/// probability (a backward closure over the chosen choices' successors).
fn reaching(m: &dyn Model, sol: &Solution) -> Vec<bool> {
    let n = m.num_states();
    let mut reach: Vec<bool> = (0..n).map(|s| sol.policy[s] == NO_CHOICE).collect();
    let mut buf = Vec::new();
    loop {
        let mut grew = false;
        for s in 0..n {
            if reach[s] {
                continue;
            }
            let step = m
                .successors(s, sol.policy[s], &mut buf)
                .expect("a valid state");
            if step.is_some() && buf.iter().any(|&(t, p)| p > 0.0 && reach[t]) {
                reach[s] = true;
                grew = true;
            }
        }
        if !grew {
            return reach;
        }
    }
}

#[test]
fn a_free_idle_is_never_the_policy_and_the_values_are_the_closed_form() {
    let m = compiled(&lowered(FREE_IDLE, Use::Actions));
    let vi = solved(&m);
    let exact = [0.0, 5.0, 35.0 / 3.0, 20.0, 30.0, 125.0 / 3.0];
    for (q, v) in exact.iter().enumerate() {
        assert!(
            (vi.values[q] - v).abs() <= 1e-6 * v.max(1.0),
            "V({q}) = {}",
            vi.values[q]
        );
    }
    for q in [10, 20, 40] {
        assert!((vi.values[q] - 125.0 / 3.0).abs() <= 1e-6 * 42.0, "V({q})");
    }
    for q in 1..=40 {
        assert_ne!(chosen(&m, &vi, q), "idle", "the free idle at q = {q}");
    }
    assert!(
        reaching(&m, &vi).iter().all(|&r| r),
        "every state reaches the target"
    );
    // Policy iteration (exact evaluation) keeps proper policies by construction: the same.
    let pi = solved_exactly(&m, Method::PolicyIteration);
    for q in 0..=40 {
        assert!((pi.values[q] - vi.values[q]).abs() <= 1e-6 * pi.values[q].max(1.0));
    }
}

#[test]
fn a_free_coin_flip_between_two_rooms_is_left_for_the_exit() {
    let m = compiled(&lowered(FREE_FLIP, Use::Actions));
    let vi = solved(&m);
    assert!(
        (vi.values[0] - 9.0).abs() <= 1e-5,
        "V(0) = {}",
        vi.values[0]
    );
    for x in 1..=10 {
        let v = 10.0 - x as f64;
        assert!((vi.values[x] - v).abs() <= 1e-6 * v.max(1.0), "V({x})");
    }
    assert_eq!(chosen(&m, &vi, 1), "step", "room 1 must take the step on");
    assert!(
        reaching(&m, &vi).iter().all(|&r| r),
        "every state reaches the exit"
    );
}

#[test]
fn interval_iteration_converges_through_free_loops_to_the_closed_forms() {
    let cases: [(&str, &[(usize, f64)]); 3] = [
        (FREE_IDLE, &[(1, 5.0), (5, 125.0 / 3.0), (40, 125.0 / 3.0)]),
        (FREE_FLIP, &[(0, 9.0), (1, 9.0), (5, 5.0)]),
        (GAMBLER, &[(5, 0.2025), (10, 0.45), (15, 0.6975)]),
    ];
    for (source, exact) in cases {
        let m = compiled(&lowered(source, Use::Actions));
        let sol = solved_to(&m, Method::IntervalIteration, 1e-6);
        let gap = sol.error_bound.expect("a certified gap");
        assert!(gap <= 1e-6, "gap {gap}");
        for &(s, v) in exact {
            let error = (sol.values[s] - v).abs() / v.max(1.0);
            assert!(
                error <= 1e-6,
                "{}: state {s} is {}, not {v}",
                source.lines().next().unwrap(),
                sol.values[s]
            );
        }
        assert!(
            reaching(&m, &sol).iter().all(|&r| r),
            "the policy reaches a target"
        );
        // The bounds enclose the closed forms.
        let (lower, upper) = (sol.lower.unwrap(), sol.upper.unwrap());
        for &(s, v) in exact {
            assert!(
                lower[s] <= v + 1e-12 && v <= upper[s] + 1e-12,
                "state {s}: {v} outside"
            );
        }
    }
}

#[test]
fn bold_play_is_the_gamblers_policy_and_pass_is_never_taken() {
    let m = compiled(&lowered(GAMBLER, Use::Actions));
    let vi = solved(&m);
    assert!((vi.values[10] - 0.45).abs() <= 1e-6);
    for x in 1..20 {
        assert_ne!(chosen(&m, &vi, x), "pass", "the free pass at x = {x}");
    }
    assert!(
        reaching(&m, &vi).iter().all(|&r| r),
        "every state ends the game"
    );
}

#[test]
fn a_free_wait_tied_with_a_fair_coin_is_solved_not_reported_as_diverging() {
    let m = compiled(&lowered(FREE_WAIT, Use::Actions));
    let vi = solved(&m);
    for x in 0..4 {
        assert!(
            (vi.values[x] - 1.0).abs() <= 1e-6,
            "V({x}) = {}",
            vi.values[x]
        );
        assert_eq!(chosen(&m, &vi, x), "go", "at x = {x}");
    }
}

#[test]
fn every_method_solves_the_drift_grid_to_its_closed_form() {
    let m = compiled(&lowered(DRIFT_GRID, Use::Actions));
    let n = 20;
    let exact = |s: usize| {
        let (x, y) = (s / n, s % n);
        if x == n - 1 && y == n - 1 {
            0.0
        } else {
            1.25 * (n - 1 - x) as f64
        }
    };
    // Policy iteration with every evaluation iterative (as above 2000 states), whose warm
    // start from 0 once stayed at 0 under the free idle and handed the evaluation a policy
    // that crawled: 22,344 sweeps then (at N = 100 no convergence in 100,000), 4,794 now.
    let iterative = SolveOptions {
        method: Method::PolicyIteration,
        exact_threshold: 0,
        max_iterations: 10_000,
        ..SolveOptions::default()
    };
    let solutions = [
        ("value iteration", solved(&m)),
        (
            "policy iteration",
            runtime::solve(&m, &iterative).expect("solves"),
        ),
        (
            "interval iteration",
            solved_to(&m, Method::IntervalIteration, 1e-6),
        ),
    ];
    for (name, sol) in &solutions {
        for s in 0..n * n {
            let error = (sol.values[s] - exact(s)).abs() / exact(s).max(1.0);
            assert!(
                error <= 1e-6,
                "{name}: state {s} is {}, not {}",
                sol.values[s],
                exact(s)
            );
        }
    }
    assert!(
        reaching(&m, &solutions[0].1).iter().all(|&r| r),
        "the policy reaches the corner"
    );
}

/// A fair walk on 0..3 to 0 with a free `idle` (a newcomer's model, found by a new-user
/// check): value iteration's constant start (the number of states times the largest cost, 3)
/// is below the solution, and the free loop held it there (values 0, 3, 4, 4). By hand, with
/// the move up from 3 blocked: `V(1) = 6`, `V(2) = 10`, `V(3) = 12`.
const IDLE_BELOW: &str = "system idle_below
state x: int in 0..3
target x == 0
start x == 3
action left { 0.5: x := x - 1 | 0.5: x := x + 1 } cost 1
action idle { } cost 0
";

/// A crawl to 99 that moves on with probability 0.02, each step `reward -1`, beside a free
/// `wait`: `V(x) = -50 (99 - x)`, -4950 at 0, far below the constant start -100.
const CRAWL_BESIDE_WAIT: &str = "system crawl_beside_wait
objective maximize reward
state x: int in 0..99
target x == 99
start x == 0
action crawl { 0.02: x := x + 1 | 0.98: } reward -1
action wait { } reward 0
";

/// A newcomer's model: the same crawl at cost 1 beside a free `wait`, and a `gamble` from 10
/// on that moves 5 on with probability 0.3 and back to 0 otherwise. By hand the gamble never
/// pays (at x >= 10 it costs `1 + 15 (94 - x) + 3465 > 50 (99 - x)`), so `V(x) = 50 (99 - x)`.
/// The constant start (100) is below the solution and `wait` holds it there, so the
/// attractor fills in: gambles at 14, 19, ..., a policy that reaches 99 only after some 1e11
/// steps, whose dense evaluation cannot be trusted. The old build stopped there with an
/// error; policy iteration now goes on from that policy's (pessimistic) values.
const GAMBLE_BESIDE_WAIT: &str = "system slow_wait
const N = 100
state x: int in 0..N-1
target x == N-1
start x == 0
action crawl { 0.02: x := x + 1 | 0.98: } cost 1
action gamble when x >= 10 { 0.3: x := x + 5 | 0.7: x := 0 } cost 1
action wait { } cost 0
";

#[test]
fn a_free_loop_holding_a_start_below_the_solution_hands_over_to_policy_iteration() {
    let cases: [(&str, Vec<f64>); 3] = [
        (IDLE_BELOW, vec![0.0, 6.0, 10.0, 12.0]),
        (
            CRAWL_BESIDE_WAIT,
            (0..100).map(|x| -50.0 * (99 - x) as f64).collect(),
        ),
        (
            GAMBLE_BESIDE_WAIT,
            (0..100).map(|x| 50.0 * (99 - x) as f64).collect(),
        ),
    ];
    for (source, exact) in cases {
        let m = compiled(&lowered(source, Use::Actions));
        let sol = solved(&m);
        assert_eq!(sol.method, Method::PolicyIteration, "handed over");
        assert!(sol.error_bound.is_some_and(|e| e <= 1e-6));
        for (s, v) in exact.iter().enumerate() {
            let error = (sol.values[s] - v).abs() / v.abs().max(1.0);
            assert!(error <= 1e-6, "state {s}: {} not {v}", sol.values[s]);
        }
        assert!(
            reaching(&m, &sol).iter().all(|&r| r),
            "the policy reaches the target"
        );
    }
}
