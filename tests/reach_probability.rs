//! Probabilities of reaching a target, as a newcomer writes them: every step free, the
//! target's reward 1 (or the failure's cost 1), and a free `wait` beside the moves. Interval
//! iteration bounds such a model by two constants, with no policy to evaluate
//! (`docs/language.md`, "Solvers"); before, it evaluated the expected step counts of the
//! first greedy policy, whose ties (every choice worth 1 on a grid where every walk reaches
//! the corner) made it crawl along a wall: no convergence in 100,000 sweeps at 300 x 300.
//! Values are pinned to the gambler's-ruin closed form, derived by hand below.

mod common;

use common::{chosen, compiled, lowered, solved, solved_to};
use hybridc_compiler::model::Use;
use hybridc_runtime::Method;

/// A walk on 0..10: `up` moves up with probability 0.6 (down otherwise), `down` the mirror,
/// `wait` stays for free. Reaching 10 is worth 1, 0 ends the walk with nothing. Timid play
/// in a favourable game is optimal: always `up`, and with `r = 0.4 / 0.6 = 2/3` the
/// gambler's-ruin probability of reaching 10 from `x` is `(1 - r^x) / (1 - r^10)`.
const REACH_UP: &str = "system reach_up
objective maximize reward
state x: int in 0..10
target x == 10 reward 1
target x == 0 reward 0
start x == 5
action wait { } reward 0
action up   { 0.6: x := x + 1 | 0.4: x := x - 1 } reward 0
action down { 0.4: x := x + 1 | 0.6: x := x - 1 } reward 0
";

/// The same walk with the failure priced instead: ruin costs 1, reaching 10 nothing,
/// minimized; staying for ever by `wait` reaches no target, so it is not a way out, and the
/// value is the ruin probability `1 - (1 - r^x) / (1 - r^10)` of always `up`.
const AVOID_RUIN: &str = "system avoid_ruin
state x: int in 0..10
target x == 10 cost 0
target x == 0 cost 1
start x == 5
action wait { } cost 0
action up   { 0.6: x := x + 1 | 0.4: x := x - 1 } cost 0
action down { 0.4: x := x + 1 | 0.6: x := x - 1 } cost 0
";

/// An N x N grid of slipping moves towards the far corner, reached from every state with
/// probability 1 whatever is chosen: every value is 1 and every choice ties (the build before
/// this test stopped after 100,000 sweeps of its first policy evaluation here).
const EVERY_WALK_ARRIVES: &str = "system every_walk_arrives
const N = 100
objective maximize reward
state x: int in 0..N-1
state y: int in 0..N-1
target x == N-1 && y == N-1 reward 1
start x == 0 && y == 0
action up    { 0.8: y := y + 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } reward 0
action right { 0.8: x := x + 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } reward 0
";

/// The probability that always `up` reaches 10 from `x`.
fn reaches(x: usize) -> f64 {
    let r: f64 = 0.4 / 0.6;
    (1.0 - r.powi(x as i32)) / (1.0 - r.powi(10))
}

#[test]
fn every_method_gives_the_gamblers_ruin_probabilities_with_a_free_wait() {
    for (source, maximize) in [(REACH_UP, true), (AVOID_RUIN, false)] {
        let m = compiled(&lowered(source, Use::Actions));
        let exact = |x: usize| {
            if maximize {
                reaches(x)
            } else {
                1.0 - reaches(x)
            }
        };
        let solutions = [
            ("value iteration", solved(&m)),
            (
                "interval iteration",
                solved_to(&m, Method::IntervalIteration, 1e-9),
            ),
            (
                "policy iteration",
                solved_to(&m, Method::PolicyIteration, 1e-9),
            ),
        ];
        for (name, sol) in &solutions {
            for x in 0..=10 {
                let error = (sol.values[x] - exact(x)).abs();
                assert!(
                    error <= 2e-6,
                    "{name}, maximize {maximize}: V({x}) = {}, not {}",
                    sol.values[x],
                    exact(x)
                );
            }
            for x in 1..10 {
                assert_eq!(
                    chosen(&m, sol, x),
                    "up",
                    "{name}, maximize {maximize}, x = {x}"
                );
            }
        }
        // Interval iteration's bounds hold the closed form, and its gap is what it reports.
        let ii = &solutions[1].1;
        let (lower, upper) = (ii.lower.as_ref().unwrap(), ii.upper.as_ref().unwrap());
        assert!(ii.error_bound.is_some_and(|gap| gap <= 1e-9));
        for x in 0..=10 {
            let v = exact(x);
            assert!(lower[x] <= v + 1e-15 && v <= upper[x] + 1e-15, "x = {x}");
        }
    }
}

#[test]
fn interval_iteration_bounds_a_grid_where_every_choice_ties_at_one() {
    let m = compiled(&lowered(EVERY_WALK_ARRIVES, Use::Actions));
    let sol = solved_to(&m, Method::IntervalIteration, 1e-6);
    assert!(sol.converged);
    assert!(sol.error_bound.is_some_and(|gap| gap <= 1e-6));
    let (lower, upper) = (sol.lower.unwrap(), sol.upper.unwrap());
    for s in 0..100 * 100 {
        assert!(
            (sol.values[s] - 1.0).abs() <= 1e-6,
            "state {s}: {}",
            sol.values[s]
        );
        // (Up to rounding: 0.8 + 0.1 + 0.1 is not exactly 1 in binary.)
        assert!(
            lower[s] <= 1.0 + 1e-12 && upper[s] >= 1.0 - 1e-12,
            "state {s}: {}",
            upper[s]
        );
    }
}

/// A 7 x 7 slip grid to the far corner with a failure row at y = 2 but for a gap at x = 0
/// (found by a new-user check). The gap is crossed with no risk by pressing `left` against
/// the wall, whose slips move only along it, so every value is 1. Every choice ties at 1
/// somewhere, and an improvement into such a tie (`down` at the corner, which mostly stays)
/// once made policy iteration report a loop that "diverges".
const GAP: &str = "system gap
objective maximize reward
state x: int in 0..6
state y: int in 0..6
target x == 6 && y == 6 reward 1
target y == 2 && x != 0 reward 0
start x == 0 && y == 0
action up    { 0.8: y := y + 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } reward 0
action down  { 0.8: y := y - 1 | 0.1: x := x - 1 | 0.1: x := x + 1 } reward 0
action left  { 0.8: x := x - 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } reward 0
action right { 0.8: x := x + 1 | 0.1: y := y - 1 | 0.1: y := y + 1 } reward 0
";

#[test]
fn policy_iteration_keeps_its_policies_proper_through_ties_with_free_loops() {
    let m = compiled(&lowered(GAP, Use::Actions));
    let sol = solved_to(&m, Method::PolicyIteration, 1e-6);
    for s in 0..49 {
        let (x, y) = (s / 7, s % 7);
        let failure = y == 2 && x != 0;
        let exact = if failure { 0.0 } else { 1.0 };
        assert!(
            (sol.values[s] - exact).abs() <= 1e-6,
            "({x}, {y}): {}",
            sol.values[s]
        );
    }
}
