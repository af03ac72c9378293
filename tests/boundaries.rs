//! Boundary modifiers of real state axes (`periodic`, `clamp`), each model small and inline,
//! against answers derived by hand: the closed forms of minimum-time problems, the discrete
//! values of their grids, and the symmetries a wrapped axis must keep. Values are solved by
//! the compiled kernels and, where the model is small, by the interpreter, which must agree.

mod common;

use common::{compiled, lowered, solved_to};
use hybridc_compiler::model::Use;
use hybridc_ir::interp::Interpreter;
use hybridc_ir::kernel::{Boundary, KernelIr};
use hybridc_ir::print::print_kernel;
use hybridc_runtime::{Method, Model, Solution};
use std::f64::consts::PI;

/// Heading-only dynamics `th' = u`, `u` in {-1, 0, 1}, unit cost, to within 0.1 of the
/// angle `TH` = pi - 4 h (a grid point 4 cells below the seam at ±pi, h = 2 pi / 72).
fn heading(modifier: &str) -> String {
    format!(
        "system heading\nconst PI = 3.141592653589793\nconst N = 72\n\
         const TH = PI - 4 * (2 * PI / N)\n\
         state th: real in [-PI, PI]{modifier}\ncontrol u in {{-1, 0, 1}}\n\
         flow {{ th' = u }}\ncost 1\ntarget abs(th - TH) <= 0.1\nsolve {{ grid th: N }}\n"
    )
}

/// The values by the compiled kernels to 1e-12, after checking that the interpreter finds
/// the same values and policy.
fn solve_both(ir: &KernelIr) -> Solution {
    let jit = compiled(ir);
    let interp = Interpreter::new(ir.clone());
    let a = solved_to(&jit, Method::ValueIteration, 1e-12);
    let b = solved_to(&interp, Method::ValueIteration, 1e-12);
    for s in 0..a.values.len() {
        let (x, y) = (a.values[s], b.values[s]);
        assert!(x == y || (x - y).abs() < 1e-12, "state {s}: {x} vs {y}");
    }
    assert_eq!(a.policy, b.policy);
    a
}

/// The successors of `(state, choice named name)` by the compiled kernels, merged by state
/// (`None`: the choice is not allowed there).
fn successors(ir: &KernelIr, state: usize, name: &str) -> Option<Vec<(usize, f64)>> {
    let jit = compiled(ir);
    let c = (0..jit.num_choices() as u32)
        .find(|&c| jit.choice_name(c) == name)
        .unwrap_or_else(|| panic!("no choice {name}"));
    let mut out = Vec::new();
    jit.successors(state, c, &mut out).expect("evaluates")?;
    let mut merged: Vec<(usize, f64)> = Vec::new();
    for (s, p) in out {
        match merged.iter_mut().find(|(t, _)| *t == s) {
            Some((_, q)) => *q += p,
            None => merged.push((s, p)),
        }
    }
    merged.retain(|(_, p)| *p > 1e-12);
    Some(merged)
}

/// The one state `(state, choice named name)` lands on (all but 1e-9 of the mass, the rest
/// being interpolation rounding), or `None` where the choice is not allowed.
fn landing(ir: &KernelIr, state: usize, name: &str) -> Option<usize> {
    let to = successors(ir, state, name)?;
    let &(s, p) = to
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a successor");
    assert!(p > 1.0 - 1e-9, "{name} from {state}: {to:?}");
    Some(s)
}

#[test]
fn a_periodic_heading_reaches_its_target_across_the_wrap() {
    let ir = lowered(&heading(" periodic"), Use::All);
    let n = 72;
    let h = 2.0 * PI / n as f64;
    let r = ir.layout.axes[0].real.expect("a real axis");
    // The grid: 72 points -pi + i h, i = 0..71 (pi is -pi again, not a point of its own).
    assert_eq!((r.points, r.boundary), (72, Boundary::Periodic));
    assert!((r.step - h).abs() < 1e-15 && r.lo == -PI);
    assert!(
        (ir.dt.expect("a flow") - 2.0 * h).abs() < 1e-12,
        "two cells per step"
    );
    let sol = solve_both(&ir);
    let k0 = n - 4; // TH's grid index
    let th_star = PI - 4.0 * h;
    for i in 0..n {
        let v = sol.values[i];
        let th = -PI + h * i as f64;
        // Continuous closed form: the shortest angular distance less the tolerance, at unit
        // speed.
        let d = (th - th_star).abs();
        let closed = (d.min(2.0 * PI - d) - 0.1).max(0.0);
        // Discrete answer: the target holds at the points k <= 1 cells from TH (1.15 cells
        // is 0.1), each step moves two cells for dt = 2h, so from k cells (cyclic) it takes
        // ceil((k - 1) / 2) steps.
        let k = (i as i64 - k0 as i64).rem_euclid(n as i64);
        let k = k.min(n as i64 - k);
        let steps = ((k - 1).max(0) + 1) / 2;
        assert!(
            (v - 2.0 * h * steps as f64).abs() < 1e-9,
            "V(th={th}) = {v}, want {steps} steps"
        );
        // First order: never below the closed form, at most one step (dt = 2h at unit
        // speed) above it.
        assert!(
            v >= closed - 1e-9 && v < closed + 2.0 * h + 1e-9,
            "{v} vs {closed}"
        );
    }
    // Symmetric about TH across the wrap: V(TH + j h) = V(TH - j h) for every j.
    for j in 0..n {
        let (a, b) = ((k0 + j) % n, (k0 + n - j) % n);
        assert!((sol.values[a] - sol.values[b]).abs() < 1e-9, "j = {j}");
    }
    // The point -pi reaches TH backwards through the seam: 4 cells, 2 steps.
    assert!((sol.values[0] - 4.0 * h).abs() < 1e-9);
}

#[test]
fn without_the_modifier_the_heading_does_not_wrap() {
    // The same model on a constrained axis (73 points, pi included): from -pi the only way
    // is the long one, about 2 pi - 4 h - 0.1 = 5.83 (against 4 h = 0.35 when periodic).
    let ir = lowered(&heading(""), Use::All);
    let sol = solve_both(&ir);
    assert!(
        sol.values[0] > 5.7 && sol.values[0].is_finite(),
        "{}",
        sol.values[0]
    );
    // At -pi the step backwards leaves the interval: not allowed.
    assert_eq!(successors(&ir, 0, "u=-1"), None);
}

#[test]
fn a_periodic_step_interpolates_between_the_last_point_and_the_first() {
    // A step of a cell and a half (dt = 0.75 with 4 points on [0, 2), h = 0.5): from point 3
    // (1.5) forwards it ends at 2.25, wrapped to 0.25, halfway between points 0 and 1; from
    // point 0 backwards at -0.75, wrapped to 1.25, halfway between points 2 and 3.
    let src = "system ring\nstate a: real in [0, 2] periodic\ncontrol u in {-1, 1}\n\
               flow { a' = u }\ncost 1\ntarget a >= 0.9 && a <= 1.1\n\
               solve { grid a: 4; dt 0.75; scheme euler }\n";
    let ir = lowered(src, Use::All);
    insta::with_settings!({ description => src }, {
        insta::assert_snapshot!("ring_kernel", print_kernel(&ir));
    });
    let half = |a: usize, b: usize| Some(vec![(a, 0.5), (b, 0.5)]);
    assert_eq!(successors(&ir, 3, "u=1"), half(0, 1));
    assert_eq!(successors(&ir, 0, "u=-1"), half(2, 3));
    // Every point of the ring reaches the target (point 2, a = 1): no `inf`.
    let sol = solve_both(&ir);
    assert!(sol.values.iter().all(|v| v.is_finite()), "{:?}", sol.values);
}

#[test]
fn a_periodic_reset_wraps() {
    // `turn` adds pi to the heading: from point i it lands on point (i + 36) mod 72, on the
    // grid (within rounding).
    let src = format!(
        "{}switch turn -> main {{ th := th + PI }} cost 0.5\n",
        heading(" periodic")
    );
    let ir = lowered(&src, Use::All);
    for i in [0usize, 1, 35, 36, 40, 71] {
        assert_eq!(
            landing(&ir, i, "switch:turn"),
            Some((i + 36) % 72),
            "from {i}"
        );
    }
    // The point TH + pi (index 32) is 36 cells, 18 steps, from TH; the turn costs 0.5.
    let sol = solve_both(&ir);
    assert!((sol.values[32] - 0.5).abs() < 1e-9, "{}", sol.values[32]);
}

#[test]
fn a_unicycle_with_a_periodic_heading_has_no_infinite_state() {
    // x' = cos th, y' = sin th, th' = u (u in {-4, 0, 4}) on a clamped box, to the disk of
    // radius r = sqrt(0.05) around the origin (a radius through no grid point, so that the
    // mirror below maps the target onto itself whatever the rounding). Every state reaches
    // it: no `inf`. The true minimum time T lies between |p| - r (unit speed) and
    // |p| - r + pi/4 + 0.5 (turn toward the target at rate 4, at most pi/4, moving at most
    // the diameter 0.5 of the turning circle, then go straight); the grid adds a
    // first-order error of a few cells (0.1).
    let src = "system car\nconst PI = 3.141592653589793\n\
               state x: real in [-1, 1] clamp\nstate y: real in [-1, 1] clamp\n\
               state th: real in [-PI, PI] periodic\ncontrol u in {-4, 0, 4}\n\
               flow { x' = cos(th); y' = sin(th); th' = u }\ncost 1\n\
               target x * x + y * y <= 0.05\n\
               solve { grid x: 31; grid y: 31; grid th: 32 }\n";
    let ir = lowered(src, Use::All);
    let jit = compiled(&ir);
    let sol = solved_to(&jit, Method::ValueIteration, 1e-10);
    let (nx, nth) = (31usize, 32usize);
    let at = |ix: usize, iy: usize, it: usize| (ix * nx + iy) * nth + it;
    for ix in 0..nx {
        for iy in 0..nx {
            let (x, y) = (-1.0 + ix as f64 / 15.0, -1.0 + iy as f64 / 15.0);
            let lower = (x.hypot(y) - 0.05f64.sqrt()).max(0.0);
            for it in 0..nth {
                let v = sol.values[at(ix, iy, it)];
                assert!(v.is_finite(), "V({x}, {y}, {it}) = {v}");
                assert!(v >= lower - 0.1, "V({x}, {y}, {it}) = {v} below {lower}");
                assert!(v <= lower + PI / 4.0 + 0.5 + 0.1, "V({x}, {y}, {it}) = {v}");
                // The mirror y -> -y, th -> -th maps the model to itself; on the wrapped
                // grid -th_i is th_{(32 - i) mod 32}, and point 0 (-pi) is its own mirror.
                let w = sol.values[at(ix, nx - 1 - iy, (nth - it) % nth)];
                assert!(
                    (v - w).abs() < 1e-6 * v.max(1.0),
                    "mirror of ({x}, {y}, {it})"
                );
            }
        }
    }
}

#[test]
fn the_simulation_wraps_the_heading_too() {
    // From th = -3 the shortest way to TH = pi - 4h is backwards through the seam:
    // (-3 + pi) + 4 h = 0.491, less the tolerance 0.1: 0.391 at unit speed.
    let src = heading(" periodic");
    let model = common::checked(&src);
    let ir = lowered(&src, Use::All);
    let jit = compiled(&ir);
    let sol = solved_to(&jit, Method::ValueIteration, 1e-12);
    let t = hybridc_compiler::simulate::simulate(
        &model,
        &ir,
        &sol.values,
        0,
        vec![-3.0],
        100,
        None,
        20,
    )
    .expect("simulates");
    let h = 2.0 * PI / 72.0;
    let want = (-3.0 + PI) + 4.0 * h - 0.1;
    assert_eq!(t.rows.last().map(|r| r.event.as_str()), Some("target"));
    assert!((t.total - want).abs() < 0.02, "{} vs {want}", t.total);
    // The state stays in [-pi, pi) and passes the seam (from about -pi to about pi).
    assert!(t.rows.iter().all(|r| (-PI..PI).contains(&r.x[0])));
    assert!(t.rows.iter().any(|r| r.x[0] > 2.5));
}

/// `v' = u` on `[0, 2]` with 21 points (h = 0.1, dt = 0.2: two cells), unit cost, to
/// `target` (a condition).
fn speed(modifier: &str, target: &str) -> String {
    format!(
        "system speed\nstate v: real in [0, 2]{modifier}\ncontrol u in {{-1, 0, 1}}\n\
         flow {{ v' = u }}\ncost 1\ntarget {target}\nsolve {{ grid v: 21 }}\n"
    )
}

#[test]
fn a_clamped_speed_saturates_instead_of_leaving() {
    let ir = lowered(&speed(" clamp", "v >= 2"), Use::All);
    assert_eq!(ir.layout.axes[0].real.map(|r| r.step), Some(0.1));
    let sol = solve_both(&ir);
    for i in 0..21usize {
        // Closed form 2 - v; on the grid, steps of two cells with the last one clamped
        // onto 2: ceil((20 - i) / 2) steps of 0.2.
        let v = sol.values[i];
        let steps = (20 - i).div_ceil(2);
        assert!((v - 0.2 * steps as f64).abs() < 1e-9, "V({i}) = {v}");
        let closed = 2.0 - 0.1 * i as f64;
        assert!(v >= closed - 1e-9 && v < closed + 0.2 + 1e-9);
    }
    // From v = 1.9 the step up ends at 2.1, clamped onto 2; from 0 the step down stays at 0.
    assert_eq!(successors(&ir, 19, "u=1"), Some(vec![(20, 1.0)]));
    assert_eq!(successors(&ir, 0, "u=-1"), Some(vec![(0, 1.0)]));
    // Without the modifier the step up from 1.9 leaves the box: through the target `v >= 2`
    // it ends there (at its end clamped onto the box, 2), and where the target is elsewhere
    // it is not allowed.
    let constrained = lowered(&speed("", "v >= 2"), Use::All);
    assert_eq!(successors(&constrained, 19, "u=1"), Some(vec![(20, 1.0)]));
    let elsewhere = lowered(&speed("", "v <= 0"), Use::All);
    assert_eq!(successors(&elsewhere, 19, "u=1"), None);
}

#[test]
fn at_the_clamped_top_full_speed_stays_put() {
    // Down to v <= 0 instead: V = v (closed form; on the grid ceil(i / 2) steps of 0.2), and
    // at v = 2 the step up stays at v = 2.
    let src = speed(" clamp", "v <= 0");
    let ir = lowered(&src, Use::All);
    insta::with_settings!({ description => src.as_str() }, {
        insta::assert_snapshot!("speed_clamp_kernel", print_kernel(&ir));
    });
    assert_eq!(successors(&ir, 20, "u=1"), Some(vec![(20, 1.0)]));
    let sol = solve_both(&ir);
    for i in 0..21usize {
        let want = 0.2 * i.div_ceil(2) as f64;
        assert!(
            (sol.values[i] - want).abs() < 1e-9,
            "V({i}) = {}",
            sol.values[i]
        );
    }
}

#[test]
fn the_f64_boundaries_wrap_and_clamp() {
    let (lo, hi) = (-PI, PI);
    assert_eq!(Boundary::Periodic.apply(0.5, lo, hi), 0.5);
    assert_eq!(Boundary::Periodic.apply(hi, lo, hi), lo);
    assert!((Boundary::Periodic.apply(PI + 0.25, lo, hi) - (-PI + 0.25)).abs() < 1e-12);
    assert!((Boundary::Periodic.apply(-PI - 0.25, lo, hi) - (PI - 0.25)).abs() < 1e-12);
    // 7 pi is pi, the same point as -pi: rounding gives one or the other.
    let w = Boundary::Periodic.apply(7.0 * PI, lo, hi);
    assert!((w + PI).abs() < 1e-9 || (w - PI).abs() < 1e-9, "{w}");
    assert!((lo..hi).contains(&w));
    assert_eq!(Boundary::Clamp.apply(2.5, 0.0, 2.0), 2.0);
    assert_eq!(Boundary::Clamp.apply(-1.0, 0.0, 2.0), 0.0);
    assert!(Boundary::Clamp.apply(f64::NAN, 0.0, 2.0).is_nan());
    assert_eq!(Boundary::Constrained.apply(5.0, 0.0, 2.0), 5.0);
}

#[test]
fn a_zeno_cycle_through_a_wrap_is_found() {
    // From th in (3, pi), `go` lands in (4, pi + 1), wrapped to (-2.28, -2.14): `back` holds
    // there and lands near 3.1 again, at no cost. On a constrained axis the first reset
    // leaves the interval, so the cycle cannot repeat.
    let src = |modifier: &str| {
        format!(
            "system z\nconst PI = 3.141592653589793\nstate th: real in [-PI, PI]{modifier}\n\
             discount 0.9\nmode a {{\n  switch go when th > 3 -> b {{ th := th + 1 }}\n}}\n\
             mode b {{\n  switch back when th < -2 -> a {{ th := th - 1 + 2 * PI }}\n}}\n"
        )
    };
    // (The model has no cost at all, W0006, beside the point here.)
    let codes = |s: &str| -> Vec<String> {
        common::front(s)
            .diagnostics
            .iter()
            .map(|d| d.code.to_string())
            .filter(|c| c != "W0006")
            .collect()
    };
    assert_eq!(codes(&src(" periodic")), ["H0034"]);
    assert!(codes(&src("")).is_empty());
}

#[test]
fn values_csv_lists_the_points_of_a_periodic_axis() {
    // 72 points from -pi up to pi - h; pi itself is -pi and is not listed again.
    let dir = tempfile::tempdir().expect("a temporary directory");
    let file = dir.path().join("heading.hyb");
    std::fs::write(&file, heading(" periodic")).expect("writes");
    let out = dir.path().join("out");
    let o = common::hybridc(&[
        "run",
        file.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    common::assert_success(&o, "run");
    let csv = std::fs::read_to_string(out.join("values.csv")).expect("values.csv");
    let th: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(1)
                .and_then(|x| x.parse().ok())
                .expect("th")
        })
        .collect();
    let h = 2.0 * PI / 72.0;
    assert_eq!(th.len(), 72);
    // The points as the grid's decimals: 12 significant digits of the axis's magnitude.
    assert!((th[0] + PI).abs() < 5e-12, "{}", th[0]);
    assert!((th[71] - (PI - h)).abs() < 5e-12, "{}", th[71]);
    assert!(!csv.contains("inf"), "{csv}");
}

#[test]
fn jump_guards_read_the_wrapped_end_and_resets_wrap() {
    // th' = 1 on 72 points (h = 5 degrees, dt = 2h). `seam` holds where th < -3: from the
    // last point pi - h the step ends at pi + h, which is -pi + h = -3.05, so the jump
    // happens (unwrapped, 3.23 would not hold) and lands on th = 0 (index 36). `flip` holds
    // on [2.5, 2.6]: from index 63 (135 degrees) the step ends at 145 degrees, 2.531 (index
    // 65), and the reset adds pi: 325 degrees, wrapped to -35 degrees, index 29. Neither cycle is Zeno: after `flip` the landing
    // -0.61 is outside [2.5, 2.6] (the check wraps the reset's interval, it does not give
    // up on it).
    let src = "system seam\nconst PI = 3.141592653589793\n\
               state th: real in [-PI, PI] periodic\ndiscount 0.9\nflow { th' = 1 }\ncost 1\n\
               jump seam when th < -3 -> main { th := 0 }\n\
               jump flip when th >= 2.5 && th <= 2.6 -> main { th := th + PI }\n\
               solve { grid th: 72 }\n";
    let ir = lowered(src, Use::All);
    assert_eq!(landing(&ir, 71, "flow:jump:seam"), Some(36));
    assert_eq!(landing(&ir, 71, "flow"), None);
    assert_eq!(landing(&ir, 63, "flow:jump:flip"), Some(29));
    assert_eq!(landing(&ir, 63, "flow"), None);
    assert_eq!(landing(&ir, 10, "flow"), Some(12));
    // No Zeno error (a leap warning, W0004, about the narrow `flip` guard is right, and so
    // is W0007 about `discount 0.9` per flow step of a dt the grid chooses).
    let codes: Vec<String> = common::front(src)
        .diagnostics
        .iter()
        .map(|d| d.code.to_string())
        .collect();
    assert_eq!(codes, ["W0004", "W0007"]);
}
