//! Macro models of behaviors by dynamic programme over their runs
//! (`compiler/src/back/behavior/runs.rs`) against the enumeration of each start's run
//! (`behavior::enumerated_macro_step`, the definition kept as the oracle).
//!
//! The reference is the enumeration itself: it propagates each start's distribution step by
//! step and shares nothing between starts, so it is an independent computation of the same
//! quantities. The two sum in different orders and the enumeration drops runs once less than
//! 1e-15 of the start's mass is still running, so they are compared to 1e-12 relative, and
//! each end probability to 1e-12 relative plus 1e-14 absolute (an end reached only through
//! such dropped runs has a probability below 1e-15 on one side and none on the other).
//!
//! Models: the peg (the one example with behaviors), the `hold` models of tests/hold.rs and
//! tests/constructs.rs, the thermostat example with the laws of tests/simulate.rs, the slip
//! grid over behaviors (tests/models/slip_behaviors.hyb, at 12 x 12 and with a `when` guard),
//! and 60 seeded random grid models with stochastic actions, forbidden cells, targets and
//! varied conditions. Then the values of planning step by step against planning over macro
//! models.

mod common;

use common::{compiled, lowered};
use hybridc_compiler::behavior::{self, MacroStep, Runs, Stepper};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_ir::kernel::KernelIr;
use hybridc_runtime::Model;
use std::collections::BTreeMap;

/// `a` and `b` agree to 1e-12 relative (with an absolute floor of 1e-14 for near-zero values),
/// or are the same infinity (the expected steps of a run that never ends).
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs()) + 1e-14
}

fn assert_same(dp: &MacroStep, en: &MacroStep, what: &str) {
    assert!(
        close(dp.cost, en.cost),
        "{what}: cost {} vs {}",
        dp.cost,
        en.cost
    );
    assert!(
        close(dp.discount, en.discount),
        "{what}: discount {} vs {}",
        dp.discount,
        en.discount
    );
    assert!(
        close(dp.steps, en.steps),
        "{what}: steps {} vs {}",
        dp.steps,
        en.steps
    );
    let mut ends: BTreeMap<usize, (f64, f64)> = BTreeMap::new();
    for &(s, p) in &dp.ends {
        ends.entry(s).or_default().0 += p;
    }
    for &(s, p) in &en.ends {
        ends.entry(s).or_default().1 += p;
    }
    for (s, (a, b)) in ends {
        assert!(close(a, b), "{what}: end at state {s}: {a} vs {b}");
    }
    assert!(
        dp.ends.windows(2).all(|w| w[0].0 < w[1].0),
        "{what}: ends in increasing state order"
    );
}

/// Compares every behavior's macro step at every state, one programme per behavior as the
/// planning model builds them; returns how many (behavior, state) pairs can start.
fn compare_all(sim: &dyn Stepper, ir: &KernelIr, max_steps: u64, name: &str) -> usize {
    let mut started = 0;
    for b in 0..ir.behaviors.len() {
        let counters = behavior::reads_counters(ir, b);
        let mut runs = Runs::new(sim, ir, b, max_steps);
        for s in 0..sim.num_states() {
            let what = format!(
                "{name}: `{}` from {}",
                ir.behaviors[b].name,
                ir.layout.state_name(s as u64)
            );
            let en = behavior::enumerated_macro_step(sim, ir, b, s, max_steps);
            // Conditions with counters are always enumerated; the programme is still checked
            // on them where it applies, through `macro_step`, which must pick enumeration.
            let dp = if counters {
                behavior::macro_step(sim, ir, b, s, max_steps)
            } else {
                runs.macro_step(s)
            };
            match (dp, en) {
                (Ok(Some(dp)), Ok(Some(en))) => {
                    assert_same(&dp, &en, &what);
                    started += 1;
                }
                (Ok(None), Ok(None)) => {}
                // A run that provably never ends, undiscounted (a cycle no run leaves): the
                // programme finds the cycle and offers no choice; the enumeration can only
                // give up at the step limit.
                (Ok(None), Err(e)) if !counters && e.message.contains("has not ended") => {}
                (Err(_), Err(_)) if !counters => {
                    // Both refuse; the programme's error may name another start of the same
                    // never-ending run, so stop comparing this behavior.
                    break;
                }
                (dp, en) => panic!("{what}: programme {dp:?}, enumeration {en:?}"),
            }
        }
    }
    started
}

fn compare_compiled_and_interpreted(source: &str, name: &str) -> usize {
    let ir = lowered(source, Use::All);
    let jit = compiled(&ir);
    let interp = Interpreter::new(ir.clone());
    let a = compare_all(&jit, &ir, 10_000, &format!("{name} (compiled)"));
    let b = compare_all(&interp, &ir, 10_000, &format!("{name} (interpreted)"));
    assert_eq!(a, b, "{name}: the same starts compiled and interpreted");
    a
}

fn slip_behaviors(n: usize) -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/models/slip_behaviors.hyb"
    );
    let source = std::fs::read_to_string(path).expect("the model");
    source.replace("const N = 50", &format!("const N = {n}"))
}

#[test]
fn the_programme_equals_the_enumeration_on_the_peg_and_the_slip_grid() {
    // The peg: four deterministic behaviors, 15 states minus the forbidden ones.
    let peg = compare_compiled_and_interpreted(&common::example("peg_in_hole"), "peg");
    assert!(peg > 20, "{peg} starts");
    // The slip grid: rows and columns of running states are cycles (a slip sideways and
    // back), solved by sweeps; ends spread over the walls.
    let slip = compare_compiled_and_interpreted(&slip_behaviors(12), "slip 12");
    assert_eq!(
        slip,
        2 * (12 * 12 - 1),
        "both behaviors start everywhere but the target"
    );
    let guarded = slip_behaviors(9).replace(
        "behavior run   = repeat right until blocked",
        "behavior run when x + y < 9 = repeat right until blocked || x == 6",
    );
    compare_compiled_and_interpreted(&guarded, "slip 9 guarded");
}

/// The `hold` models of tests/hold.rs: interpolated feedback laws (cycles through
/// self-loops where a step moves less than a cell), jumps, `time` and `steps` conditions.
#[test]
fn the_programme_equals_the_enumeration_on_hold_behaviors() {
    let line = include_str!("hold.rs");
    for (tag, name) in [
        ("const LINE: &str = \"", "line"),
        ("const RING: &str = \"", "ring"),
    ] {
        let start = line.find(tag).expect("model in hold.rs") + tag.len();
        let len = line[start..].find("\";\n").expect("end of model");
        let source = line[start..start + len].replace("\\\"", "\"");
        let started = compare_compiled_and_interpreted(&source, name);
        assert!(started > 0, "{name}");
        // The same model with conditions that read no counter: every one by the programme.
        let plain = source
            .replace("until time >= 0.4", "until x >= 1.4 || blocked")
            .replace("until jumped || time >= 1", "until jumped || v <= 0.5");
        compare_compiled_and_interpreted(&plain, &format!("{name} without counters"));
    }
    // A law slower than a cell per step: each step stays with probability 1/2 (a cycle).
    let slow = "system slow
state x: real in [0, 2]
control u: real in [0, 1]
flow { x' = u }
cost 1 + x
target x >= 1.9
behavior creep = hold u = 0.25 until x >= 1.5
solve { grid x: 21; control u: 3; dt 0.2; use behaviors }
";
    assert!(compare_compiled_and_interpreted(slow, "slow") > 10);
}

/// The behavior models of tests/constructs.rs (a discounted `repeat`, a `hold` moving one cell
/// a step) and the thermostat example with the two laws of tests/simulate.rs, once as there
/// (conditions on `time`: enumerated) and once with conditions on the temperature only (by
/// the programme, through interpolated steps that spread over cells).
#[test]
fn the_programme_equals_the_enumeration_on_the_constructs_and_the_thermostat() {
    let walk = "system walk\nstate x: int in 0..5\ntarget x == 5\ndiscount 0.9\n\
                action right { x := x + 1 } cost 1\nbehavior run = repeat right until x == 3\n";
    assert_eq!(compare_compiled_and_interpreted(walk, "walk"), 5);
    let glide = "system glide\nstate x: real in [0, 1]\ncontrol u: real in [0, 1]\n\
                 target x >= 1\nflow { x' = u }\ncost 1\n\
                 behavior go = hold u = 1 until x >= 0.5\n\
                 solve { grid x: 11; control u: 2; dt 0.1; scheme euler; use behaviors }\n";
    assert_eq!(compare_compiled_and_interpreted(glide, "glide"), 10);
    let laws = [
        "behavior warm = hold P = clamp(0.5 * (20 - T), 0, 1) in on until T >= 19.5 || time >= 30\n\
         behavior coast = hold P = 0 until time >= 2\nsolve {",
        "behavior warm = hold P = clamp(0.5 * (20 - T), 0, 1) in on until T >= 19.5\n\
         behavior coast = hold P = 0 until T <= 18 || jumped\nsolve {",
    ];
    for (i, law) in laws.iter().enumerate() {
        let source = common::example("thermostat").replace("solve {", law);
        let ir = lowered(&source, Use::All);
        let jit = compiled(&ir);
        let started = compare_all(&jit, &ir, 10_000, &format!("thermostat {i}"));
        assert!(started > 100, "thermostat {i}: {started}");
    }
}

/// A small deterministic generator (64-bit LCG, Knuth's constants) so the cases are fixed.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % n
    }
}

/// A random grid model: `w x h` cells, three actions of one to three branches (tenths),
/// forbidden cells, a target or none, discounted or not, and two behaviors over random
/// actions with random conditions.
fn random_model(rng: &mut Lcg) -> String {
    let (w, h) = (2 + rng.next(5), 2 + rng.next(5));
    let mut s = format!(
        "system r\nstate x: int in 0..{}\nstate y: int in 0..{}\n",
        w - 1,
        h - 1
    );
    if rng.next(2) == 0 {
        s += "discount 0.9\n";
    }
    if rng.next(3) > 0 {
        s += &format!("target x == {} && y == {}\n", rng.next(w), rng.next(h));
    }
    if rng.next(2) == 0 {
        s += &format!("forbid x == {} && y == {}\n", rng.next(w), rng.next(h));
    }
    let moves = [
        "x := x + 1",
        "x := x - 1",
        "y := y + 1",
        "y := y - 1",
        "x := x + 1; y := y + 1",
    ];
    for a in 0..3 {
        let k = 1 + rng.next(3);
        let mut left = 10;
        let mut branches: Vec<String> = Vec::new();
        for i in 0..k {
            let p = if i + 1 == k {
                left
            } else {
                1 + rng.next(left - (k - i - 1))
            };
            left -= p;
            if p > 0 {
                branches
                    .push(format!("0.{p}: {}", moves[rng.next(5) as usize]).replace("0.10:", "1:"));
            }
        }
        if branches.len() == 1 {
            branches[0] = moves[rng.next(5) as usize].to_string();
        }
        s += &format!(
            "action a{a} {{ {} }} cost {}\n",
            branches.join(" | "),
            1 + rng.next(3)
        );
    }
    let conditions = [
        "blocked".to_string(),
        format!("blocked || x == {}", rng.next(w)),
        format!("y >= {} || blocked", rng.next(h)),
        format!("x + y >= {} && !blocked || x == 0", rng.next(w + h)),
    ];
    for b in 0..2 {
        let guard = if rng.next(3) == 0 {
            format!(" when x != {}", rng.next(w))
        } else {
            String::new()
        };
        s += &format!(
            "behavior b{b}{guard} = repeat a{} until {}\n",
            rng.next(3),
            conditions[rng.next(4) as usize]
        );
    }
    s
}

#[test]
fn the_programme_equals_the_enumeration_on_random_models() {
    let mut rng = Lcg(14);
    let mut started = 0;
    for case in 0..60 {
        let source = random_model(&mut rng);
        let ir = lowered(&source, Use::All);
        let interp = Interpreter::new(ir.clone());
        started += compare_all(&interp, &ir, 10_000, &format!("case {case}:\n{source}"));
    }
    assert!(started > 300, "{started} starts compared");
}

/// Plans `source` both ways — every behavior by its macro models (no budget) and every one it
/// can step by step (budget 0) — and asserts the values at the kernel's states agree: the
/// step-by-step model has the semi-MDP's fixed point (both solved to 1e-12 by value
/// iteration, compared to 1e-8 relative). Returns the running states the second one added.
fn stepwise_agrees(source: &str, name: &str) -> usize {
    let ir = lowered(source, Use::All);
    let jit = compiled(&ir);
    let n = jit.num_states();
    let macros = behavior::planning_model_with(&jit, &ir, 10_000, usize::MAX).expect("plans");
    let steps = behavior::planning_model_with(&jit, &ir, 10_000, 0).expect("plans");
    assert_eq!(macros.num_states(), n, "{name}");
    let a = common::solved_exactly(&macros, hybridc_runtime::Method::ValueIteration);
    let b = common::solved_exactly(&steps, hybridc_runtime::Method::ValueIteration);
    for s in 0..n {
        let (x, y) = (a.values[s], b.values[s]);
        assert!(
            x == y || (x - y).abs() <= 1e-8 * x.abs().max(1.0),
            "{name}: V{} = {x} by macro models, {y} step by step",
            ir.layout.state_name(s as u64)
        );
    }
    steps.num_states() - n
}

#[test]
fn planning_step_by_step_gives_the_values_of_the_macro_models() {
    assert!(stepwise_agrees(&common::example("peg_in_hole"), "peg") > 0);
    assert!(stepwise_agrees(&slip_behaviors(12), "slip 12") > 100);
    let undiscounted = slip_behaviors(10).replace("discount 0.99", "");
    assert!(stepwise_agrees(&undiscounted, "slip 10 undiscounted") > 50);
    let mut rng = Lcg(7);
    for case in 0..30 {
        let source = random_model(&mut rng);
        let ir = lowered(&source, Use::All);
        let interp = Interpreter::new(ir.clone());
        // Behaviors still running at the step limit are an error for macro models, and a
        // model with neither a target nor a discount has nothing to solve; skip those.
        let Ok(plan) = behavior::planning_model_with(&interp, &ir, 10_000, usize::MAX) else {
            continue;
        };
        let nothing = hybridc_runtime::solve(&plan, &hybridc_runtime::SolveOptions::default());
        if matches!(
            nothing,
            Err(hybridc_runtime::SolveError::NoDiscountNoTarget)
        ) {
            continue;
        }
        stepwise_agrees(&source, &format!("case {case}:\n{source}"));
    }
}

/// The default budget: macro models where they are small (the peg, whose runs end in one
/// place), step by step where each start's ends spread over a wall (the slip grid at 50 x 50).
#[test]
fn the_default_budget_picks_macro_models_for_the_peg_and_steps_for_the_wide_slip_grid() {
    for (source, stepwise) in [
        (common::example("peg_in_hole"), false),
        (slip_behaviors(50), true),
    ] {
        let ir = lowered(&source, Use::Behaviors);
        let jit = compiled(&ir);
        let m = behavior::planning_model(&jit, &ir, 10_000).expect("plans");
        assert_eq!(
            m.num_states() > jit.num_states(),
            stepwise,
            "{}",
            ir.layout.modes[0]
        );
    }
}
