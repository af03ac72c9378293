//! The known answers of the reference problems, derived independently of hybridc: closed forms
//! (and, for the bouncing ball, a geometric series summed to machine precision). Each function
//! classifies a grid state of its problem as a value to compare, a state that must be finite,
//! one that must be `inf`, or one near a boundary where nothing is asserted. The derivations
//! are in the models' header comments under `tests/reference/` and in `docs/accuracy.md`;
//! `tests/reference/check.py` recomputes the values at the points pinned in `CHECKS` (below)
//! by other means (ODE integration, event-driven simulation, scipy's Riccati solver).

use std::f64::consts::{FRAC_PI_2, PI};

/// What the continuous problem says about one grid state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Truth {
    /// The value, compared with the computed one.
    Value(f64),
    /// Solvable (the value must be finite) but not compared: inside the target, or where the
    /// closed form does not apply (an optimal path that a state box cuts).
    Solvable,
    /// No admissible trajectory: the value must be `inf`.
    Unsolvable,
    /// Within a margin of the boundary of the viable set: nothing is asserted.
    Unknown,
}

/// Unconstrained minimum time of the double integrator x' = v, v' = u, |u| <= 1 to the origin,
/// and the largest speed along its optimal (bang-bang, one switch) path.
pub fn double_integrator_time(x: f64, v: f64) -> (f64, f64) {
    let s = x + v * v.abs() / 2.0;
    // Above the switching curve brake first (u = -1), below accelerate first (u = +1); the
    // speed at the switch is the square root of the same argument.
    let (t, arg) = if s > 0.0 {
        let a = x + v * v / 2.0;
        (v + 2.0 * a.sqrt(), a)
    } else {
        let a = v * v / 2.0 - x;
        (-v + 2.0 * a.max(0.0).sqrt(), a.max(0.0))
    };
    (t, v.abs().max(arg.sqrt()))
}

/// Problem 1: minimum time to {T0 <= 1} on the box [-2, 2]^2.
pub fn double_integrator(_mode: &str, p: &[f64]) -> Truth {
    let (x, v) = (p[0], p[1]);
    // Distance (in x) to the edge of the viable set: the braking distance v^2/2 must fit in
    // the box ahead.
    let slack = (2.0 - x - v.max(0.0).powi(2) / 2.0).min(x + 2.0 - v.min(0.0).powi(2) / 2.0);
    classify(slack, 0.25, 0.25, || {
        let (t, _) = double_integrator_time(x, v);
        t - 1.0
    })
}

/// Sorts a state by its slack to the viable set's edge: `inf` beyond `-out`, a value (or
/// inside the target, solvable) beyond `inside`, nothing asserted between.
fn classify(slack: f64, out: f64, inside: f64, value: impl Fn() -> f64) -> Truth {
    if slack < -out {
        Truth::Unsolvable
    } else if slack <= inside {
        Truth::Unknown
    } else {
        let t = value();
        if t > 0.0 {
            Truth::Value(t)
        } else {
            Truth::Solvable
        }
    }
}

/// Zermelo's minimum time from p to the disk of radius r in the current w e_x, unit speed:
/// the positive root of (1 - w^2) T^2 + 2 (r - w p_x) T + r^2 - |p|^2 = 0.
pub fn zermelo_time(px: f64, py: f64, w: f64, r: f64) -> f64 {
    let a = 1.0 - w * w;
    let b = 2.0 * (r - w * px);
    let c = r * r - px * px - py * py;
    (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
}

/// Problem 2: the river crossing, W = 0.5, R = 0.1, on [-1, 1]^2 (every state can reach the
/// disk: the boat is faster than the current).
pub fn zermelo(_mode: &str, p: &[f64]) -> Truth {
    if p[0].hypot(p[1]) <= 0.1 {
        Truth::Solvable
    } else {
        Truth::Value(zermelo_time(p[0], p[1], 0.5, 0.1))
    }
}

/// The stabilizing solution [p11, p12, p22] of A'P + PA - lambda P - P B B' P + Q = 0 for the
/// double integrator (A = [[0, 1], [0, 0]], B = [0, 1]', Q = I, R = 1). The entries 11, 12
/// and 22 of the equation read -lambda p11 - p12^2 + 1 = 0, p11 - lambda p12 - p12 p22 = 0 and
/// 2 p12 - lambda p22 - p22^2 + 1 = 0: the first and third give p11 and p22 (> 0) from p12,
/// and the second is then one equation in p12, decreasing from 1/lambda at 0 to below 0 at
/// 1, solved by bisection.
pub fn lq_riccati(lambda: f64) -> [f64; 3] {
    let p22_of = |p12: f64| (-lambda + (lambda * lambda + 4.0 * (2.0 * p12 + 1.0)).sqrt()) / 2.0;
    let p11_of = |p12: f64| (1.0 - p12 * p12) / lambda;
    let f = |p12: f64| p11_of(p12) - lambda * p12 - p12 * p22_of(p12);
    let (mut lo, mut hi) = (0.0, 1.0);
    assert!(f(lo) > 0.0 && f(hi) < 0.0, "bracket");
    for _ in 0..200 {
        let mid = (lo + hi) / 2.0;
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p12 = (lo + hi) / 2.0;
    [p11_of(p12), p12, p22_of(p12)]
}

/// The residuals of the discounted Riccati equation at [p11, p12, p22] (entries 11, 12, 22).
pub fn lq_residual(p: [f64; 3], lambda: f64) -> [f64; 3] {
    let [p11, p12, p22] = p;
    // A'P + PA = [[0, p11], [p11, 2 p12]]; P B B' P = [[p12^2, p12 p22], [p12 p22, p22^2]].
    [
        -lambda * p11 - p12 * p12 + 1.0,
        p11 - lambda * p12 - p12 * p22,
        2.0 * p12 - lambda * p22 - p22 * p22 + 1.0,
    ]
}

/// Problem 3: the discounted LQ regulator (lambda = 1) on [-2, 2]^2, compared on
/// |x|, |v| <= 1, whose optimal trajectories stay in |x|, |v| <= 1.45 with |u| <= 1.37
/// (`check.py`); elsewhere finite where the box is viable under |u| <= 4.
pub fn lq(_mode: &str, p: &[f64]) -> Truth {
    let (x, v) = (p[0], p[1]);
    if x.abs() <= 1.0 + 1e-9 && v.abs() <= 1.0 + 1e-9 {
        let [p11, p12, p22] = lq_riccati(1.0);
        return Truth::Value(p11 * x * x + 2.0 * p12 * x * v + p22 * v * v);
    }
    let slack = (2.0 - x - v.max(0.0).powi(2) / 8.0).min(x + 2.0 - v.min(0.0).powi(2) / 8.0);
    match classify(slack, 0.25, 0.25, || 1.0) {
        Truth::Value(_) => Truth::Solvable,
        t => t,
    }
}

/// The minimum time to rest at the wall x = L under the speed limit v <= VM (|u| <= 1).
pub fn wall_time(x: f64, v: f64, l: f64, vm: f64) -> f64 {
    let d = l - x;
    let w = (d + v * v / 2.0).sqrt();
    if w <= vm {
        2.0 * w - v
    } else {
        (vm - v) + vm + (d - vm * vm + v * v / 2.0) / vm
    }
}

/// Problem 4: the car at the wall, L = 4, VM = 1.5, target {Tc <= 1}.
pub fn wall(_mode: &str, p: &[f64]) -> Truth {
    let (x, v) = (p[0], p[1]);
    // Slack in x: the braking distance v^2/2 must fit before the wall.
    let slack = 4.0 - x - v * v / 2.0;
    classify(slack, 0.2, 0.2, || wall_time(x, v, 4.0, 1.5) - 1.0)
}

/// int_0^tau exp(-k t) dt.
fn e(k: f64, tau: f64) -> f64 {
    (1.0 - (-k * tau).exp()) / k
}

/// Problem 5: the thermostat with hysteresis (lambda = 0.5); mode `off` on [0.5, 2], `on` on
/// [0, 1.5]. On a leg x(t) = c + a exp(-t) (off: c = 0, a = x0; on: c = 2, a = x0 - 2) the
/// discounted (x - 1)^2 is (c - 1)^2 E(l) + 2 (c - 1) a E(l + 1) + a^2 E(l + 2), E(k) the
/// discounted length of the leg at rate k; each leg lasts ln(a / (threshold - c)).
pub fn hysteresis_value(mode: &str, x: f64) -> f64 {
    let l = 0.5;
    let leg = |c: f64, a: f64, tau: f64, energy: f64| {
        (c - 1.0).powi(2) * e(l, tau)
            + 2.0 * (c - 1.0) * a * e(l + 1.0, tau)
            + a * a * e(l + 2.0, tau)
            + energy * e(l, tau)
    };
    let off_leg = |x0: f64| {
        let tau = (x0 / 0.5).ln();
        (leg(0.0, x0, tau, 0.0), (-l * tau).exp())
    };
    let on_leg = |x0: f64| {
        let tau = ((2.0 - x0) / 0.5).ln();
        (leg(2.0, x0 - 2.0, tau, 1.0), (-l * tau).exp())
    };
    // The cycle: A = V_on(0.5) = I_on + q B, B = V_off(1.5) = I_off + q A.
    let (i_on, q) = on_leg(0.5);
    let (i_off, q2) = off_leg(1.5);
    let a = (i_on + q * i_off) / (1.0 - q * q2);
    let b = i_off + q2 * a;
    match mode {
        "off" => {
            let (i, d) = off_leg(x);
            i + d * a
        }
        _ => {
            let (i, d) = on_leg(x);
            i + d * b
        }
    }
}

/// Problem 5, classified: every state of both modes has a value.
pub fn hysteresis(mode: &str, p: &[f64]) -> Truth {
    Truth::Value(hysteresis_value(mode, p[0]))
}

/// int_0^tau exp(-l t) (h0 + v0 t - g t^2 / 2) dt.
fn flight(h0: f64, v0: f64, g: f64, l: f64, tau: f64) -> f64 {
    let d = (-l * tau).exp();
    let m0 = (1.0 - d) / l;
    let m1 = (1.0 - d * (1.0 + l * tau)) / (l * l);
    let m2 = (2.0 - d * (l * l * tau * tau + 2.0 * l * tau + 2.0)) / (l * l * l);
    h0 * m0 + v0 * m1 - g / 2.0 * m2
}

/// The discounted height integral of the ball from (h, v) with restitution `c`: the first
/// flight to the floor, then flights launched at c^k times the impact speed, each lasting
/// 2 c^k w / g, discounted by the time before it (a sum of geometric sequences, summed until
/// the terms fall below 1e-18).
pub fn ball_value(h: f64, v: f64, g: f64, c: f64, l: f64) -> f64 {
    let w = (v * v + 2.0 * g * h).sqrt();
    let t1 = (v + w) / g;
    let mut total = flight(h, v, g, l, t1);
    let (mut t, mut speed) = (t1, c * w);
    while speed > 1e-15 {
        let tau = 2.0 * speed / g;
        total += (-l * t).exp() * flight(0.0, speed, g, l, tau);
        t += tau;
        speed *= c;
    }
    total
}

/// Problem 6: the ball, G = 9.81, E = 0.8, lambda = 0.5 on [0, 2.5] x [-7, 7]: the energy
/// v^2/2 + G h must stay at most 24.5 (= 7^2 / 2, just below G H = 24.525).
pub fn ball(_mode: &str, p: &[f64]) -> Truth {
    let (h, v) = (p[0], p[1]);
    let energy = v * v / 2.0 + 9.81 * h;
    let slack = 24.5 - energy;
    // The margins are in energy units (a cell of v at 7 m/s is ~2.5 of them at 41 points).
    classify(slack, 3.0, 3.0, || ball_value(h, v, 9.81, 0.8, 0.5))
}

/// The unconstrained minimum time of the attitude slew (th periodic on [-PI, PI)) to th = 0
/// at rest, over the lifts th + 2 PI k, k in -2..2, and the largest |w| along its path.
pub fn attitude_time(th: f64, w: f64) -> (f64, f64) {
    (-2..=2)
        .map(|k| double_integrator_time(th + 2.0 * PI * f64::from(k), w))
        .fold(
            (f64::INFINITY, 0.0),
            |best, t| if t.0 < best.0 { t } else { best },
        )
}

/// Problem 7: the attitude slew, target {T <= 1}, |w| <= 3: every state can brake, so every
/// state is solvable; the closed form holds where the optimal path keeps |w| <= 3 (compared
/// with a margin of 0.25).
pub fn attitude(_mode: &str, p: &[f64]) -> Truth {
    let (t, top) = attitude_time(p[0], p[1]);
    if t <= 1.0 || top > 2.75 {
        Truth::Solvable
    } else {
        Truth::Value(t - 1.0)
    }
}

/// Problem 8: the gears, C = 0.3: V_fast = (2/3) ln(1 + x), V_slow = min(ln(1 + x),
/// C + (2/3) ln(1 + x)), 0 in the target x <= 0.
pub fn gears_value(mode: &str, x: f64) -> f64 {
    let d = x.max(0.0).ln_1p();
    match mode {
        "fast" => 2.0 / 3.0 * d,
        _ => d.min(0.3 + 2.0 / 3.0 * d),
    }
}

/// Problem 8, classified.
pub fn gears(mode: &str, p: &[f64]) -> Truth {
    if p[0] <= 0.0 {
        Truth::Solvable
    } else {
        Truth::Value(gears_value(mode, p[0]))
    }
}

/// The closed form of `problem` at a point, whatever the classification (for `CHECKS`).
pub fn closed_form(problem: &str, mode: &str, p: [f64; 2]) -> f64 {
    let [a, b] = p;
    match problem {
        "double_integrator" => double_integrator_time(a, b).0 - 1.0,
        "zermelo" => zermelo_time(a, b, 0.5, 0.1),
        "lq" => {
            let [p11, p12, p22] = lq_riccati(1.0);
            p11 * a * a + 2.0 * p12 * a * b + p22 * b * b
        }
        "wall" => wall_time(a, b, 4.0, 1.5) - 1.0,
        "hysteresis" => hysteresis_value(mode, a),
        "ball" => ball_value(a, b, 9.81, 0.8, 0.5),
        "attitude" => attitude_time(a, b).0 - 1.0,
        "gears" => gears_value(mode, a),
        _ => panic!("no problem {problem}"),
    }
}

/// Values at named points recomputed by `tests/reference/check.py` by other means (its output
/// is pinned in `tests/reference/check.out`, -pi/2 written as `-FRAC_PI_2`): (problem,
/// mode, point, value).
pub const CHECKS: &[(&str, &str, [f64; 2], f64)] = &[
    ("double_integrator", "main", [1.0, 0.0], 1.0),
    ("double_integrator", "main", [-1.5, 1.0], 0.8284271247461898),
    ("double_integrator", "main", [0.5, -1.2], 1.1380831519646852),
    ("double_integrator", "main", [1.8, 0.5], 2.2748873851023217),
    ("double_integrator", "main", [-0.4, -1.6], 3.192296279363145),
    ("zermelo", "main", [-0.8, 0.4], 0.5571706500457212),
    ("zermelo", "main", [0.9, -0.9], 2.004341679289441),
    ("zermelo", "main", [0.0, 0.7], 0.677701670706429),
    ("zermelo", "main", [-1.0, -1.0], 1.0147543451754935),
    ("zermelo", "main", [0.5, 0.1], 0.8110100926607787),
    ("lq", "main", [1.0, 0.0], 0.8218464135182602),
    ("lq", "main", [0.5, -0.5], 0.2312011248635917),
    ("lq", "main", [-1.0, 1.0], 0.9248044994543668),
    ("lq", "main", [0.25, 0.75], 0.7424029847621314),
    ("wall", "main", [0.0, 0.0], 3.166666666666666),
    ("wall", "main", [1.0, 1.5], 1.7499999999999991),
    ("wall", "main", [2.0, 0.5], 1.41547594742265),
    ("wall", "main", [3.0, 0.2], 0.8199009876724155),
    ("wall", "main", [0.5, 1.0], 2.166666666666666),
    ("hysteresis", "on", [1.0, 0.0], 1.2778071371781017),
    ("hysteresis", "off", [1.0, 0.0], 1.0709580815144284),
    ("hysteresis", "off", [2.0, 0.0], 0.9363678218732655),
    ("hysteresis", "on", [0.0, 0.0], 1.668418629442232),
    ("hysteresis", "on", [1.45, 0.0], 0.9755689691724333),
    ("ball", "main", [1.25, 0.0], 0.819802218151535),
    ("ball", "main", [2.0, 0.0], 1.5041152752527815),
    ("ball", "main", [0.5, 3.0], 0.7232183576096153),
    ("ball", "main", [1.0, -2.0], 0.6200569948115717),
    ("ball", "main", [0.0, 5.0], 1.0214272931573645),
    ("attitude", "main", [-FRAC_PI_2, 0.0], 1.5066282746310002),
    ("attitude", "main", [3.0, 0.0], 2.4641016151377544),
    ("attitude", "main", [-3.0, 1.5], 1.5620192023179804),
    ("attitude", "main", [2.0, -2.0], 1.0),
    ("attitude", "main", [0.5, 1.5], 2.756685384224392),
    ("gears", "slow", [2.125, 0.0], 1.0596228554589076),
    ("gears", "slow", [0.5, 0.0], 0.4054651081081649),
    ("gears", "fast", [1.0, 0.0], 0.4620981203732956),
    ("gears", "slow", [1.5, 0.0], 0.9108604879161009),
    ("gears", "fast", [2.5, 0.0], 0.8351753123302451),
];
