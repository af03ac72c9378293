//! Outward-rounded interval evaluation of the checked model's expressions over a box of
//! states and a box of controls, and the enclosure of a flow step.
//!
//! Input: value-space expressions ([`TExpr`]), one closed interval per state variable and per
//! control. Output: an interval containing every value the expression takes on the boxes
//! ([`eval`]), or for a condition whether it holds everywhere, nowhere or maybe ([`truth`]);
//! a box containing every trajectory of a flow over a time step ([`tube`]).
//!
//! Invariants: every result is a sound over-approximation. Each arithmetic result is widened
//! by one ulp at each end (IEEE operations are correctly rounded, so this covers their
//! rounding), and each library function (`exp`, `ln`, `sin`, ...) by two ulps (the accuracy of
//! the platform's libm). What cannot be bounded is the whole line, and a condition over it is
//! `Maybe`.

use crate::ast::{BinOp, UnOp};
use crate::model::{Func, TExpr, TExprKind};
use hybridc_ir::expr::{Memo, Sub, ValueSpace};

/// A closed interval of reals; `lo > hi` is empty. Ends may be infinite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iv {
    /// Low end.
    pub lo: f64,
    /// High end.
    pub hi: f64,
}

/// Whether a condition holds on every point of a box, on none, or on some.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tri {
    /// Holds everywhere.
    Yes,
    /// Holds nowhere.
    No,
    /// Holds somewhere, or cannot be decided.
    Maybe,
}

impl Tri {
    /// True unless the condition holds nowhere.
    pub fn may(self) -> bool {
        self != Tri::No
    }

    fn not(self) -> Tri {
        match self {
            Tri::Yes => Tri::No,
            Tri::No => Tri::Yes,
            Tri::Maybe => Tri::Maybe,
        }
    }

    fn and(self, o: Tri) -> Tri {
        match (self, o) {
            (Tri::No, _) | (_, Tri::No) => Tri::No,
            (Tri::Yes, Tri::Yes) => Tri::Yes,
            _ => Tri::Maybe,
        }
    }

    fn or(self, o: Tri) -> Tri {
        self.not().and(o.not()).not()
    }
}

impl Iv {
    /// `[lo, hi]`.
    pub fn new(lo: f64, hi: f64) -> Iv {
        Iv { lo, hi }
    }

    /// The single point `v`.
    pub fn point(v: f64) -> Iv {
        Iv { lo: v, hi: v }
    }

    /// The whole line.
    pub fn all() -> Iv {
        Iv::new(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// The width `hi - lo`.
    pub fn width(self) -> f64 {
        self.hi - self.lo
    }

    /// True when `o` lies inside `self`.
    pub fn contains(self, o: Iv) -> bool {
        self.lo <= o.lo && o.hi <= self.hi
    }

    /// The smallest interval holding both.
    pub fn join(self, o: Iv) -> Iv {
        Iv::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// Widened outward by `ulps` ulps at each end (NaN becomes the whole line).
    fn out(self, ulps: u32) -> Iv {
        if self.lo.is_nan() || self.hi.is_nan() {
            return Iv::all();
        }
        let (mut lo, mut hi) = (self.lo, self.hi);
        for _ in 0..ulps {
            lo = lo.next_down();
            hi = hi.next_up();
        }
        Iv::new(lo, hi)
    }

    /// The interval of sums, each end rounded outward only where the sum was not exact
    /// (Knuth's two-sum gives the rounding error's sign).
    pub fn plus(self, o: Iv) -> Iv {
        Iv::new(down(sum(self.lo, o.lo)), up(sum(self.hi, o.hi)))
    }

    fn neg(self) -> Iv {
        Iv::new(-self.hi, -self.lo)
    }

    /// The interval of products.
    pub fn times(self, o: Iv) -> Iv {
        let pairs = [
            (self.lo, o.lo),
            (self.lo, o.hi),
            (self.hi, o.lo),
            (self.hi, o.hi),
        ];
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (a, b) in pairs {
            let (p, e) = product(a, b);
            lo = lo.min(down((p, e)));
            hi = hi.max(up((p, e)));
        }
        Iv::new(lo, hi)
    }

    fn div(self, o: Iv) -> Iv {
        if o.lo <= 0.0 && o.hi >= 0.0 {
            return Iv::all();
        }
        let r = Iv::new(1.0 / o.hi, 1.0 / o.lo).out(1);
        self.times(r)
    }

    fn abs(self) -> Iv {
        if self.lo >= 0.0 {
            self
        } else if self.hi <= 0.0 {
            self.neg()
        } else {
            Iv::new(0.0, self.hi.max(-self.lo))
        }
    }

    /// A monotone non-decreasing function applied at the ends.
    fn rising(self, f: fn(f64) -> f64) -> Iv {
        Iv::new(f(self.lo), f(self.hi)).out(2)
    }

    fn sin(self) -> Iv {
        // sin reaches 1 at pi/2 + 2k pi and -1 at -pi/2 + 2k pi.
        if self.width().is_nan() || self.width() >= 2.0 * std::f64::consts::PI {
            return Iv::new(-1.0, 1.0);
        }
        let (a, b) = (self.lo.sin(), self.hi.sin());
        let mut r = Iv::new(a.min(b), a.max(b));
        let has = |c: f64| {
            let k = ((self.lo - c) / (2.0 * std::f64::consts::PI)).ceil();
            c + k * 2.0 * std::f64::consts::PI <= self.hi
        };
        if has(std::f64::consts::FRAC_PI_2) {
            r.hi = 1.0;
        }
        if has(-std::f64::consts::FRAC_PI_2) {
            r.lo = -1.0;
        }
        let r = r.out(2);
        Iv::new(r.lo.max(-1.0), r.hi.min(1.0))
    }

    fn cos(self) -> Iv {
        self.plus(Iv::point(std::f64::consts::FRAC_PI_2)).sin()
    }

    fn compare(self, op: BinOp, o: Iv) -> Tri {
        let (always, never) = match op {
            BinOp::Lt => (self.hi < o.lo, self.lo >= o.hi),
            BinOp::Le => (self.hi <= o.lo, self.lo > o.hi),
            BinOp::Gt => (self.lo > o.hi, self.hi <= o.lo),
            BinOp::Ge => (self.lo >= o.hi, self.hi < o.lo),
            BinOp::Eq => (
                self.lo == self.hi && o.lo == o.hi && self.lo == o.lo,
                self.hi < o.lo || o.hi < self.lo,
            ),
            BinOp::Ne => (
                self.hi < o.lo || o.hi < self.lo,
                self.lo == self.hi && o.lo == o.hi && self.lo == o.lo,
            ),
            _ => (false, false),
        };
        match (always, never) {
            (true, _) => Tri::Yes,
            (_, true) => Tri::No,
            _ => Tri::Maybe,
        }
    }
}

/// `a + b` rounded, and the sign of the rounding error (`true - rounded`; Knuth's two-sum;
/// 0 for an exact or an infinite sum).
fn sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    if !s.is_finite() {
        return (s, 0.0);
    }
    let bb = s - a;
    let err = (a - (s - bb)) + (b - bb);
    (s, err)
}

/// `a * b` rounded, and the rounding error (`true - rounded`, by a fused multiply-add; 0
/// for an exact or a non-finite product). `0 * inf` counts as 0, as a bound of a product
/// with a zero end.
fn product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    if p.is_nan() {
        return (0.0, 0.0);
    }
    if !p.is_finite() {
        return (p, 0.0);
    }
    (p, a.mul_add(b, -p))
}

/// The rounded value moved down one ulp where the true value is below it.
fn down((v, err): (f64, f64)) -> f64 {
    if err < 0.0 || (err == 0.0 && v != 0.0 && v.abs() < f64::MIN_POSITIVE) {
        v.next_down()
    } else {
        v
    }
}

/// The rounded value moved up one ulp where the true value is above it.
fn up((v, err): (f64, f64)) -> f64 {
    if err > 0.0 || (err == 0.0 && v != 0.0 && v.abs() < f64::MIN_POSITIVE) {
        v.next_up()
    } else {
        v
    }
}

/// The boxes an expression is evaluated over: one interval per state variable and control.
#[derive(Clone, Copy, Debug)]
pub struct Boxes<'a> {
    /// The state variables' intervals.
    pub states: &'a [Iv],
    /// The controls' intervals.
    pub controls: &'a [Iv],
}

/// Bounds a numeric expression over the boxes.
pub fn eval(e: &TExpr, b: Boxes<'_>) -> Iv {
    Walk::new(b).num(e)
}

/// Whether a condition holds over the boxes.
pub fn truth(e: &TExpr, b: Boxes<'_>) -> Tri {
    Walk::new(b).truth(e)
}

/// One evaluation over fixed boxes, each shared node of the expression's DAG bounded once
/// (as a number and as a condition apart).
struct Walk<'a> {
    b: Boxes<'a>,
    nums: Memo<Iv>,
    tris: Memo<Tri>,
}

impl<'a> Walk<'a> {
    fn new(b: Boxes<'a>) -> Self {
        Walk {
            b,
            nums: Memo::new(),
            tris: Memo::new(),
        }
    }

    /// [`eval`] of an operand.
    fn sub(&mut self, a: &Sub<ValueSpace>) -> Iv {
        if let Some(v) = self.nums.lookup(a) {
            return v;
        }
        let v = self.num(a);
        self.nums.store(a, &v);
        v
    }

    /// [`truth`] of an operand.
    fn sub_truth(&mut self, a: &Sub<ValueSpace>) -> Tri {
        if let Some(v) = self.tris.lookup(a) {
            return v;
        }
        let v = self.truth(a);
        self.tris.store(a, &v);
        v
    }

    fn num(&mut self, e: &TExpr) -> Iv {
        match &e.kind {
            TExprKind::Int(v) => Iv::point(*v as f64),
            TExprKind::Real(v) => Iv::point(*v),
            TExprKind::State(i) => self.b.states[*i],
            TExprKind::Control(i) => self.b.controls[*i],
            TExprKind::ToReal(a) => self.sub(a),
            TExprKind::Unary(UnOp::Neg, a) => self.sub(a).neg(),
            TExprKind::Binary(op, x, y) => self.binary(*op, x, y),
            TExprKind::If(c, x, y) => match self.sub_truth(c) {
                Tri::Yes => self.sub(x),
                Tri::No => self.sub(y),
                Tri::Maybe => self.sub(x).join(self.sub(y)),
            },
            TExprKind::Call(f, args) => {
                let vals: Vec<Iv> = args.iter().map(|a| self.sub(a)).collect();
                call(*f, &vals)
            }
            _ => Iv::all(),
        }
    }

    fn binary(&mut self, op: BinOp, x: &Sub<ValueSpace>, y: &Sub<ValueSpace>) -> Iv {
        let int = x.ty == crate::model::Type::Int;
        match op {
            BinOp::Add => self.sub(x).plus(self.sub(y)),
            BinOp::Sub => self.sub(x).plus(self.sub(y).neg()),
            BinOp::Mul => self.sub(x).times(self.sub(y)),
            // Integer division truncates: not bounded here (no model's flow needs it).
            BinOp::Div if int => Iv::all(),
            BinOp::Div => self.sub(x).div(self.sub(y)),
            BinOp::Pow => {
                let base = self.sub(x);
                self.power(base, y)
            }
            _ => Iv::all(),
        }
    }

    /// `x ^ y`: a monotone rule for a small non-negative integer exponent (odd powers rise
    /// with `x`, even ones with `|x|`), else `exp(y ln x)` for a positive base.
    fn power(&mut self, x: Iv, y: &Sub<ValueSpace>) -> Iv {
        if let Some(n) = y.constant().map(|c| c.as_f64())
            && n.fract() == 0.0
            && (0.0..=16.0).contains(&n)
        {
            let n = n as i32;
            let base = if n % 2 == 0 { x.abs() } else { x };
            // `powi` multiplies n times: n ulps of rounding at most, and one more to spare.
            return Iv::new(base.lo.powi(n), base.hi.powi(n)).out(n as u32 + 1);
        }
        if x.lo > 0.0 {
            let l = x.rising(f64::ln);
            return self.sub(y).times(l).rising(f64::exp);
        }
        Iv::all()
    }

    fn truth(&mut self, e: &TExpr) -> Tri {
        match &e.kind {
            TExprKind::Bool(true) => Tri::Yes,
            TExprKind::Bool(false) => Tri::No,
            TExprKind::Unary(UnOp::Not, a) => self.sub_truth(a).not(),
            TExprKind::Binary(BinOp::And, x, y) => self.sub_truth(x).and(self.sub_truth(y)),
            TExprKind::Binary(BinOp::Or, x, y) => self.sub_truth(x).or(self.sub_truth(y)),
            TExprKind::Binary(op, x, y) if op.is_comparison() => {
                if x.ty == crate::model::Type::Bool {
                    let (p, q) = (self.sub_truth(x), self.sub_truth(y));
                    let eq = match (p, q) {
                        (Tri::Maybe, _) | (_, Tri::Maybe) => Tri::Maybe,
                        (p, q) if p == q => Tri::Yes,
                        _ => Tri::No,
                    };
                    return if *op == BinOp::Ne { eq.not() } else { eq };
                }
                self.sub(x).compare(*op, self.sub(y))
            }
            TExprKind::If(c, x, y) => match self.sub_truth(c) {
                Tri::Yes => self.sub_truth(x),
                Tri::No => self.sub_truth(y),
                Tri::Maybe => match (self.sub_truth(x), self.sub_truth(y)) {
                    (p, q) if p == q => p,
                    _ => Tri::Maybe,
                },
            },
            _ => Tri::Maybe,
        }
    }
}

/// The language's `sign`: -1, 0 or 1 (Rust's `signum` gives 1 at +0).
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// A built-in function over its operands' bounds.
fn call(f: Func, args: &[Iv]) -> Iv {
    let a = |i: usize| args[i];
    match f {
        Func::Abs => a(0).abs(),
        Func::Min => {
            let (x, y) = (a(0), a(1));
            Iv::new(x.lo.min(y.lo), x.hi.min(y.hi))
        }
        Func::Max => {
            let (x, y) = (a(0), a(1));
            Iv::new(x.lo.max(y.lo), x.hi.max(y.hi))
        }
        Func::Clamp => {
            let (x, l, h) = (a(0), a(1), a(2));
            let m = Iv::new(x.lo.max(l.lo), x.hi.max(l.hi));
            Iv::new(m.lo.min(h.lo), m.hi.min(h.hi))
        }
        Func::Sqrt => {
            let x = a(0);
            Iv::new(x.lo.max(0.0).sqrt(), x.hi.max(0.0).sqrt()).out(1)
        }
        Func::Exp => a(0).rising(f64::exp),
        Func::Ln => {
            let x = a(0);
            if x.lo > 0.0 {
                x.rising(f64::ln)
            } else {
                Iv::all()
            }
        }
        Func::Tanh => a(0).rising(f64::tanh),
        Func::Sin => a(0).sin(),
        Func::Cos => a(0).cos(),
        Func::Floor => a(0).rising(f64::floor),
        Func::Ceil => a(0).rising(f64::ceil),
        Func::Round => a(0).rising(f64::round),
        Func::Sign => a(0).rising(sign),
        Func::Atan2 => Iv::new(-std::f64::consts::PI, std::f64::consts::PI).out(2),
        Func::Tan => {
            let x = a(0);
            let h = std::f64::consts::FRAC_PI_2;
            if x.lo > -h && x.hi < h {
                x.rising(f64::tan)
            } else {
                Iv::all()
            }
        }
    }
}

/// A box that holds every solution of `x' = f(x, u)` from a point of `start` over `[0, dt]`
/// for every measurable control in the control box, found by the Picard-Lindelof test: a
/// box `B` with `start + [0, dt] f(B)` inside `B` holds them all (for a locally Lipschitz
/// `f`). `rate(B)` bounds the derivative of each variable over `B` (and the controls).
/// `None` when no such box was found in a few widenings (the step is too long for the
/// flow's growth there).
pub fn tube(rate: &dyn Fn(&[Iv]) -> Vec<Iv>, start: &[Iv], dt: f64) -> Option<Vec<Iv>> {
    let span = Iv::new(0.0, dt);
    let step = |b: &[Iv]| -> Vec<Iv> {
        start
            .iter()
            .zip(rate(b))
            .map(|(x, r)| x.plus(span.times(r)))
            .collect()
    };
    let mut guess = step(start);
    for round in 0..12 {
        // Inflate the guess by a growing share of its width.
        let grow = 0.1 * f64::from(round + 1);
        let inflated: Vec<Iv> = guess
            .iter()
            .zip(start)
            .map(|(g, s)| {
                let w = g.width().max(s.width()).max(1e-12);
                Iv::new(g.lo - grow * w, g.hi + grow * w)
            })
            .collect();
        let next = step(&inflated);
        if next
            .iter()
            .any(|x| x.lo.is_nan() || x.hi.is_nan() || !x.width().is_finite())
        {
            return None;
        }
        if next.iter().zip(&inflated).all(|(n, i)| i.contains(*n)) {
            return Some(next);
        }
        guess = next;
    }
    None
}

/// The box at the step's end, `start + dt f(tube)`: it holds `x(dt)` for every solution
/// that `tube` holds (`rate` as for [`tube`]).
pub fn step_end(rate: &dyn Fn(&[Iv]) -> Vec<Iv>, start: &[Iv], tube: &[Iv], dt: f64) -> Vec<Iv> {
    start
        .iter()
        .zip(rate(tube))
        .map(|(x, r)| x.plus(Iv::point(dt).times(r)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A value used twice at each of 200 levels (`e_{k+1} = e_k + e_k`, as 200 doubling
    /// `let`s make it, a tree of 2^200 leaves) is bounded once per level: over x in [1, 2]
    /// the bound is [2^200, 2^201] (every sum of equal powers of two is exact), and a
    /// condition used twice per level (`c_{k+1} = c_k && c_k`) is decided once per level.
    #[test]
    fn shared_values_are_bounded_once() {
        use std::sync::Arc;
        let mut e = Arc::new(TExpr::new(TExprKind::State(0), crate::model::Type::Real));
        let mut c = Arc::new(TExpr::new(
            TExprKind::binary(
                BinOp::Gt,
                e.clone(),
                TExpr::new(TExprKind::Real(0.5), crate::model::Type::Real),
            ),
            crate::model::Type::Bool,
        ));
        for _ in 0..200 {
            e = Arc::new(TExpr::new(
                TExprKind::binary(BinOp::Add, e.clone(), e.clone()),
                crate::model::Type::Real,
            ));
            c = Arc::new(TExpr::new(
                TExprKind::binary(BinOp::And, c.clone(), c.clone()),
                crate::model::Type::Bool,
            ));
        }
        let states = [Iv::new(1.0, 2.0)];
        let b = Boxes {
            states: &states,
            controls: &[],
        };
        let got = eval(&e, b);
        let (lo, hi) = (2f64.powi(200), 2f64.powi(201));
        assert!(
            got.lo <= lo && got.lo >= lo.next_down().next_down(),
            "{got:?}"
        );
        assert!(got.hi >= hi && got.hi <= hi.next_up().next_up(), "{got:?}");
        assert_eq!(truth(&c, b), Tri::Yes);
    }

    #[test]
    fn sine_and_cosine_bound_their_extremes() {
        let s = Iv::new(0.0, 2.0).sin();
        assert!(s.hi >= 1.0 && s.lo <= 0.0 && s.lo > -1e-12);
        let c = Iv::new(-0.5, 0.5).cos();
        assert!(c.hi >= 1.0 && (c.lo - 0.5f64.cos()).abs() < 1e-12);
        assert_eq!(Iv::new(0.0, 7.0).sin(), Iv::new(-1.0, 1.0));
    }

    #[test]
    fn comparisons_are_three_valued() {
        let x = Iv::new(0.0, 1.0);
        assert_eq!(x.compare(BinOp::Le, Iv::point(1.0)), Tri::Yes);
        assert_eq!(x.compare(BinOp::Lt, Iv::point(1.0)), Tri::Maybe);
        assert_eq!(x.compare(BinOp::Gt, Iv::point(1.0)), Tri::No);
    }

    #[test]
    fn products_round_outward() {
        // 0.1 * 3 is not exact in binary: the end on the side of the true product moves one
        // ulp out, the other stays at the rounded product.
        let p = Iv::point(0.1).times(Iv::point(3.0));
        let rounded = 0.1f64 * 3.0;
        let err = 0.1f64.mul_add(3.0, -rounded);
        assert!(err != 0.0 && p.lo < p.hi);
        assert!(p.lo <= rounded && rounded <= p.hi);
        if err > 0.0 {
            assert_eq!((p.lo, p.hi), (rounded, rounded.next_up()));
        } else {
            assert_eq!((p.lo, p.hi), (rounded.next_down(), rounded));
        }
        // Exact results are not widened: 2 + 0 stays 2, 0 * inf is 0 for a bound.
        assert_eq!(Iv::point(2.0).plus(Iv::point(0.0)), Iv::point(2.0));
        assert_eq!(Iv::new(0.0, 0.0).times(Iv::all()), Iv::point(0.0));
        let s = Iv::point(0.1).plus(Iv::point(0.2));
        assert!(s.lo <= 0.3 && s.hi >= 0.3 && s.lo < s.hi);
    }
}
