//! Interval arithmetic over boxes of the state space, for static checks (Zeno cycles).
//!
//! Input: typed expressions and a box (one interval per state variable). Output: an interval
//! containing every value the expression can take on the box, and boxes narrowed by guards.
//! Invariant: results are sound over-approximations; what cannot be bounded is the whole line.

use crate::ast::{BinOp, UnOp};
use crate::model::{Boundary, Domain, Func, Model, TExpr, TExprKind, Update};
use hybridc_ir::expr::{Memo, Sub, ValueSpace};

/// An interval of reals whose ends may be open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Low end (may be -inf).
    pub lo: f64,
    /// High end (may be +inf).
    pub hi: f64,
    /// Whether `lo` itself is excluded.
    pub lo_open: bool,
    /// Whether `hi` itself is excluded.
    pub hi_open: bool,
}

impl Interval {
    /// The closed interval `[lo, hi]`.
    pub fn closed(lo: f64, hi: f64) -> Interval {
        Interval {
            lo,
            hi,
            lo_open: false,
            hi_open: false,
        }
    }

    /// The whole line.
    pub fn all() -> Interval {
        Interval::closed(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// True when no number is inside.
    pub fn is_empty(&self) -> bool {
        self.lo > self.hi
            || (self.lo == self.hi && (self.lo_open || self.hi_open))
            || self.lo.is_nan()
            || self.hi.is_nan()
    }

    /// The intersection.
    pub fn meet(self, o: Interval) -> Interval {
        let (lo, lo_open) = if self.lo > o.lo || (self.lo == o.lo && self.lo_open) {
            (self.lo, self.lo_open)
        } else {
            (o.lo, o.lo_open)
        };
        let (hi, hi_open) = if self.hi < o.hi || (self.hi == o.hi && self.hi_open) {
            (self.hi, self.hi_open)
        } else {
            (o.hi, o.hi_open)
        };
        Interval {
            lo,
            hi,
            lo_open,
            hi_open,
        }
    }

    /// The smallest interval containing both.
    pub fn join(self, o: Interval) -> Interval {
        if self.is_empty() {
            return o;
        }
        if o.is_empty() {
            return self;
        }
        let (lo, lo_open) = if self.lo < o.lo || (self.lo == o.lo && !self.lo_open) {
            (self.lo, self.lo_open)
        } else {
            (o.lo, o.lo_open)
        };
        let (hi, hi_open) = if self.hi > o.hi || (self.hi == o.hi && !self.hi_open) {
            (self.hi, self.hi_open)
        } else {
            (o.hi, o.hi_open)
        };
        Interval {
            lo,
            hi,
            lo_open,
            hi_open,
        }
    }

    fn neg(self) -> Interval {
        Interval {
            lo: -self.hi,
            hi: -self.lo,
            lo_open: self.hi_open,
            hi_open: self.lo_open,
        }
    }

    /// The interval of sums.
    pub fn plus(self, o: Interval) -> Interval {
        Interval {
            lo: self.lo + o.lo,
            hi: self.hi + o.hi,
            lo_open: self.lo_open || o.lo_open,
            hi_open: self.hi_open || o.hi_open,
        }
        .sane()
    }

    /// The interval times the constant `k`.
    pub fn scale(self, k: f64) -> Interval {
        if k == 0.0 {
            return Interval::closed(0.0, 0.0);
        }
        let s = Interval {
            lo: self.lo * k,
            hi: self.hi * k,
            lo_open: self.lo_open,
            hi_open: self.hi_open,
        };
        if k > 0.0 {
            s.sane()
        } else {
            Interval {
                lo: s.hi,
                hi: s.lo,
                lo_open: s.hi_open,
                hi_open: s.lo_open,
            }
            .sane()
        }
    }

    fn mul(self, o: Interval) -> Interval {
        if self.lo == self.hi && !self.is_empty() {
            return o.scale(self.lo);
        }
        if o.lo == o.hi && !o.is_empty() {
            return self.scale(o.lo);
        }
        let c = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Interval::closed(lo, hi).sane()
    }

    fn sane(self) -> Interval {
        if self.lo.is_nan() || self.hi.is_nan() {
            Interval::all()
        } else {
            self
        }
    }
}

/// The box of a model's whole state space.
pub fn domain_box(model: &Model) -> Vec<Interval> {
    model
        .states
        .iter()
        .map(|s| match s.domain {
            Domain::Real { lo, hi, .. } => Interval::closed(lo, hi),
            Domain::Int { lo, hi } => Interval::closed(lo as f64, hi as f64),
        })
        .collect()
}

/// Bounds an expression over a box.
pub fn eval(e: &TExpr, b: &[Interval]) -> Interval {
    eval_in(e, b, &mut Memo::new())
}

/// [`eval`] of a node, each shared node bounded once.
fn eval_in(e: &TExpr, b: &[Interval], memo: &mut Memo<Interval>) -> Interval {
    let mut eval = |x: &Sub<ValueSpace>, b: &[Interval]| memo.get(x, |m, x| eval_in(x, b, m));
    match &e.kind {
        TExprKind::Int(v) => Interval::closed(*v as f64, *v as f64),
        TExprKind::Real(v) => Interval::closed(*v, *v),
        TExprKind::State(i) => b[*i],
        TExprKind::ToReal(a) => eval(a, b),
        TExprKind::Unary(UnOp::Neg, a) => eval(a, b).neg(),
        TExprKind::Binary(BinOp::Add, x, y) => eval(x, b).plus(eval(y, b)),
        TExprKind::Binary(BinOp::Sub, x, y) => eval(x, b).plus(eval(y, b).neg()),
        TExprKind::Binary(BinOp::Mul, x, y) => eval(x, b).mul(eval(y, b)),
        TExprKind::Binary(BinOp::Div, x, y) => {
            let d = eval(y, b);
            if d.lo == d.hi && d.lo != 0.0 {
                eval(x, b).scale(1.0 / d.lo)
            } else {
                Interval::all()
            }
        }
        TExprKind::Binary(BinOp::Pow, x, y) if matches!(y.kind, TExprKind::Real(n) if n == 2.0) => {
            let v = eval(x, b);
            let m = v.lo.abs().max(v.hi.abs());
            let lo = if v.lo <= 0.0 && v.hi >= 0.0 {
                0.0
            } else {
                v.lo.abs().min(v.hi.abs())
            };
            Interval::closed(lo * lo, m * m)
        }
        TExprKind::If(_, x, y) => eval(x, b).join(eval(y, b)),
        TExprKind::Call(Func::Abs, a) => {
            let v = eval(&a[0], b);
            let m = v.lo.abs().max(v.hi.abs());
            let lo = if v.lo <= 0.0 && v.hi >= 0.0 {
                0.0
            } else {
                v.lo.abs().min(v.hi.abs())
            };
            Interval::closed(lo, m)
        }
        TExprKind::Call(Func::Min, a) | TExprKind::Call(Func::Max, a) => {
            let (x, y) = (eval(&a[0], b), eval(&a[1], b));
            if matches!(e.kind, TExprKind::Call(Func::Min, _)) {
                Interval::closed(x.lo.min(y.lo), x.hi.min(y.hi))
            } else {
                Interval::closed(x.lo.max(y.lo), x.hi.max(y.hi))
            }
        }
        TExprKind::Call(Func::Clamp, a) => {
            // clamp(x, l, h) = min(max(x, l), h).
            let (x, l, h) = (eval(&a[0], b), eval(&a[1], b), eval(&a[2], b));
            let m = Interval::closed(x.lo.max(l.lo), x.hi.max(l.hi));
            Interval::closed(m.lo.min(h.lo), m.hi.min(h.hi))
        }
        TExprKind::Call(Func::Floor, a) => {
            let v = eval(&a[0], b);
            Interval::closed(v.lo.floor(), v.hi.floor())
        }
        TExprKind::Call(Func::Ceil, a) | TExprKind::Call(Func::Round, a) => {
            let v = eval(&a[0], b);
            Interval::closed(v.lo.floor(), v.hi.ceil())
        }
        TExprKind::Call(Func::Sqrt, a) => {
            let v = eval(&a[0], b);
            Interval::closed(v.lo.max(0.0).sqrt(), v.hi.max(0.0).sqrt())
        }
        TExprKind::Call(Func::Exp, a) => {
            let v = eval(&a[0], b);
            Interval::closed(v.lo.exp(), v.hi.exp())
        }
        TExprKind::Call(Func::Sign, _)
        | TExprKind::Call(Func::Sin, _)
        | TExprKind::Call(Func::Cos, _)
        | TExprKind::Call(Func::Tanh, _) => Interval::closed(-1.0, 1.0),
        _ => Interval::all(),
    }
}

/// Narrows a box by a guard: the conjunctions of `variable OP constant` comparisons are used;
/// any other condition leaves the box as it is (a sound over-approximation).
pub fn narrow(guard: &TExpr, b: &[Interval]) -> Vec<Interval> {
    let mut out = b.to_vec();
    narrow_into(guard, &mut out, &mut Memo::new());
    out
}

/// Narrows `b` by guard `g`; a shared conjunct narrows once (again would change nothing).
fn narrow_into(g: &TExpr, b: &mut [Interval], seen: &mut Memo<()>) {
    match &g.kind {
        TExprKind::Bool(false) => {
            for x in b.iter_mut() {
                *x = Interval {
                    lo: 1.0,
                    hi: 0.0,
                    lo_open: false,
                    hi_open: false,
                };
            }
        }
        TExprKind::Binary(BinOp::And, x, y) => {
            seen.get(x, |seen, x| narrow_into(x, b, seen));
            seen.get(y, |seen, y| narrow_into(y, b, seen));
        }
        TExprKind::Binary(op, x, y) => {
            let var = |e: &TExpr| match &e.kind {
                TExprKind::State(i) => Some(*i),
                TExprKind::ToReal(a) => match a.kind {
                    TExprKind::State(i) => Some(i),
                    _ => None,
                },
                _ => None,
            };
            let (v, c, op) = match (var(x), y.constant(), var(y), x.constant()) {
                (Some(v), Some(c), _, _) => (v, c.as_f64(), *op),
                (_, _, Some(v), Some(c)) => (v, c.as_f64(), flip(*op)),
                _ => return,
            };
            let inf = f64::INFINITY;
            let k = match op {
                BinOp::Lt => Interval {
                    lo: -inf,
                    hi: c,
                    lo_open: false,
                    hi_open: true,
                },
                BinOp::Le => Interval::closed(-inf, c),
                BinOp::Gt => Interval {
                    lo: c,
                    hi: inf,
                    lo_open: true,
                    hi_open: false,
                },
                BinOp::Ge => Interval::closed(c, inf),
                BinOp::Eq => Interval::closed(c, c),
                _ => return,
            };
            b[v] = b[v].meet(k);
        }
        _ => {}
    }
}

fn flip(op: BinOp) -> BinOp {
    match op {
        BinOp::Lt => BinOp::Gt,
        BinOp::Le => BinOp::Ge,
        BinOp::Gt => BinOp::Lt,
        BinOp::Ge => BinOp::Le,
        o => o,
    }
}

/// The box `b` after each real variable's boundary (`clamp`: the interval clamped onto the
/// axis; `periodic`: the interval shifted by the whole turns that bring it inside, widened by
/// a billionth of the period against rounding, when it lies within one turn, else the whole
/// axis), so that a reset's box on such an axis is never cut to nothing by the state box it
/// is met with.
pub fn bounded(model: &Model, mut b: Vec<Interval>) -> Vec<Interval> {
    for (x, s) in b.iter_mut().zip(&model.states) {
        let Domain::Real {
            lo, hi, boundary, ..
        } = s.domain
        else {
            continue;
        };
        if x.is_empty() {
            continue;
        }
        *x = match boundary {
            Boundary::Constrained => *x,
            Boundary::Clamp => Interval::closed(x.lo.clamp(lo, hi), x.hi.clamp(lo, hi)),
            Boundary::Periodic => wrapped(*x, lo, hi),
        };
    }
    b
}

/// The interval `x` wrapped onto `[lo, hi)`: shifted by whole periods when it lies within
/// one turn `[lo + k L, hi + k L)` with a billionth of the period to spare at both ends,
/// else (or when it is not finite) the whole axis.
fn wrapped(x: Interval, lo: f64, hi: f64) -> Interval {
    if lo <= x.lo && x.hi < hi {
        return x;
    }
    let period = hi - lo;
    let turns = ((x.lo - lo) / period).floor();
    let (a, b) = (x.lo - turns * period, x.hi - turns * period);
    let eps = period * 1e-9;
    if turns.is_finite() && a - eps >= lo && b + eps < hi {
        Interval::closed(a - eps, b + eps)
    } else {
        Interval::closed(lo, hi)
    }
}

/// The box after resets (all read the box before them).
pub fn reset(resets: &[(usize, Update)], b: &[Interval]) -> Vec<Interval> {
    let mut out = b.to_vec();
    for (v, u) in resets {
        out[*v] = match u {
            Update::Expr(e) => eval(e, b),
            Update::Any(x, y) => {
                let (x, y) = (eval(x, b), eval(y, b));
                Interval::closed(x.lo.min(y.lo), x.hi.max(y.hi))
            }
            Update::OneOf(vs) => vs.iter().fold(
                Interval {
                    lo: 1.0,
                    hi: 0.0,
                    lo_open: false,
                    hi_open: false,
                },
                |acc, e| acc.join(eval(e, b)),
            ),
        };
    }
    out
}

/// True when some box component is empty.
pub fn box_empty(b: &[Interval]) -> bool {
    b.iter().any(Interval::is_empty)
}
