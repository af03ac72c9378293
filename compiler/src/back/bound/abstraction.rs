//! The optimistic and pessimistic abstractions of a model over grid cells.
//!
//! Input: the checked model, its axes and the step length. Output: an [`Abstraction`]: for
//! each cell of each mode, the outcomes ([`Part`]) of the optimistic abstraction (its value is
//! the least of them) and the candidates of the pessimistic one (each a list of outcomes, of
//! which the worst counts; its value is the best candidate).
//!
//! Cells: on a constrained axis, grid point `x_i`'s cell is `[x_i - h/2, x_i + h/2]` clipped
//! to the interval; on a periodic axis it is `[x_i, x_i + h]`, so that cells tile the turn
//! without crossing the seam. A box that crosses the seam of a periodic axis is evaluated as
//! its wrapped pieces ([`Eval`]), so expressions are only ever evaluated inside the turn.
//!
//! Invariants: every optimistic outcome is at most the value of some trajectory from the cell
//! that starts as it says (so the least of them bounds `V` from below, given lower bounds of
//! the successors); every pessimistic candidate is a control level applied for one step, and
//! its outcomes include everything a point of the cell can be forced into (so the worst of
//! them bounds the cost of that controller from above, given upper bounds of the successors).

use super::Axis;
use super::enclose::{self, Boxes, Iv, Tri};
use crate::interval::{self, Interval};
use crate::model::{ControlDomain, Discount, Jump, Mode, Model, TExpr, Update};

/// Cells a box meets: an inclusive index range per axis (on a periodic axis the indices may
/// run past the ends and are taken modulo the points).
#[derive(Clone, Debug, PartialEq)]
pub struct Succ {
    /// The mode of the cells.
    pub mode: usize,
    /// `(first, last)` per axis.
    pub ranges: Vec<(i64, i64)>,
}

/// One outcome: `cost + gamma * (the least or the greatest bound over succ's cells)`, or
/// `cost` alone when it ends the run.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// The cost up to the successor.
    pub cost: f64,
    /// The discount of the successor's value.
    pub gamma: f64,
    /// The cells where the run goes on (`None`: it ends).
    pub succ: Option<Succ>,
}

/// The rules of one cell.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellRules {
    /// Optimistic outcomes (the least counts; none: infeasible).
    pub lower: Vec<Part>,
    /// Pessimistic candidates (each the worst of its outcomes; the best candidate counts;
    /// none: no controller certified).
    pub upper: Vec<Vec<Part>>,
}

/// Both abstractions of a model.
#[derive(Clone, Debug, PartialEq)]
pub struct Abstraction {
    /// The grid's axes.
    pub axes: Vec<Axis>,
    /// Cells per mode.
    pub cells: usize,
    /// The rules of every cell, mode by mode.
    pub rules: Vec<CellRules>,
    /// Whether each grid point itself is allowed (its mode's invariant holds and no
    /// forbidden set does): the value at a point that is not is `inf`.
    pub allowed_points: Vec<bool>,
    /// A bound on the cost of any run that stays in the box forever, where one exists: under
    /// `discount rate R > 0` with jumps and switches that cost nothing, the largest running
    /// cost over `R` plus the largest terminal cost.
    pub endless_run_bound: Option<f64>,
}

/// The model's expressions evaluated over boxes of the grid: wrapped at periodic seams.
pub struct Eval<'a> {
    axes: &'a [Axis],
}

impl Eval<'_> {
    /// The pieces of `b` inside the turn of each periodic axis (one piece when it crosses
    /// no seam; the whole turn when it spans one).
    fn pieces(&self, b: &[Iv]) -> Vec<Vec<Iv>> {
        let mut out = vec![b.to_vec()];
        for (i, a) in self.axes.iter().enumerate() {
            if !a.periodic {
                continue;
            }
            let period = a.hi - a.lo;
            let mut next = Vec::new();
            for p in out {
                let x = p[i];
                if x.width().is_nan() || x.width() >= period {
                    let mut q = p.clone();
                    q[i] = Iv::new(a.lo, a.hi);
                    next.push(q);
                    continue;
                }
                let turns = ((x.lo - a.lo) / period).floor();
                let (lo, hi) = (x.lo - turns * period, x.hi - turns * period);
                if hi <= a.hi {
                    let mut q = p.clone();
                    q[i] = Iv::new(lo, hi);
                    next.push(q);
                } else {
                    let (mut q, mut r) = (p.clone(), p);
                    q[i] = Iv::new(lo, a.hi);
                    r[i] = Iv::new(a.lo, hi - period);
                    next.push(q);
                    next.push(r);
                }
            }
            out = next;
        }
        out
    }

    /// Bounds `e` over the box and the controls.
    pub fn num(&self, e: &TExpr, b: &[Iv], controls: &[Iv]) -> Iv {
        self.pieces(b)
            .iter()
            .map(|p| {
                enclose::eval(
                    e,
                    Boxes {
                        states: p,
                        controls,
                    },
                )
            })
            .reduce(Iv::join)
            .unwrap_or(Iv::all())
    }

    /// Whether `e` holds over the box (and the controls).
    pub fn truth(&self, e: &TExpr, b: &[Iv], controls: &[Iv]) -> Tri {
        let all = self.pieces(b).into_iter().map(|p| {
            enclose::truth(
                e,
                Boxes {
                    states: &p,
                    controls,
                },
            )
        });
        all.reduce(|x, y| if x == y { x } else { Tri::Maybe })
            .unwrap_or(Tri::Maybe)
    }

    /// The derivative of each variable in `mode` over the box (`0` where it has no flow).
    fn rates(&self, mode: &Mode, b: &[Iv], controls: &[Iv]) -> Vec<Iv> {
        let mut r = vec![Iv::point(0.0); b.len()];
        for (v, f) in &mode.flow {
            r[*v] = self.num(f, b, controls);
        }
        r
    }
}

/// Every control's hull: its interval, or the least and greatest of its set.
fn control_hull(model: &Model) -> Vec<Iv> {
    model
        .controls
        .iter()
        .map(|c| match &c.domain {
            ControlDomain::Real { lo, hi, .. } => Iv::new(*lo, *hi),
            ControlDomain::Set(vs) => vs
                .iter()
                .map(|v| Iv::point(*v))
                .reduce(Iv::join)
                .unwrap_or(Iv::point(0.0)),
        })
        .collect()
}

/// Every combination of control levels (one empty combination without controls).
fn control_levels(model: &Model) -> Vec<Vec<Iv>> {
    let mut out = vec![Vec::new()];
    for c in &model.controls {
        let values = c.domain.values();
        out = out
            .into_iter()
            .flat_map(|p: Vec<Iv>| {
                values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(Iv::point(*v));
                    q
                })
            })
            .collect();
    }
    out
}

/// The whole box of the state space.
fn domain(axes: &[Axis]) -> Vec<Iv> {
    axes.iter().map(|a| Iv::new(a.lo, a.hi)).collect()
}

/// The largest `|f_i|` over the box, every control and every mode, per axis.
pub fn speeds(model: &Model, axes: &[Axis]) -> Vec<f64> {
    let ev = Eval { axes };
    let (b, u) = (domain(axes), control_hull(model));
    let mut s = vec![0.0f64; axes.len()];
    for mode in &model.modes {
        for (v, f) in &mode.flow {
            let r = ev.num(f, &b, &u);
            s[*v] = s[*v].max(r.lo.abs()).max(r.hi.abs());
        }
    }
    s
}

/// Refuses a model with a cost term that may be negative (the abstractions start the lower
/// bound at 0 and discount the successors of events inside a step at `exp(-rate dt)`).
pub fn nonnegative_costs(model: &Model) -> Result<(), String> {
    let axes = super::axes(model);
    let ev = Eval { axes: &axes };
    let (b, u) = (domain(&axes), control_hull(model));
    let check = |what: String, e: &TExpr| -> Result<(), String> {
        let r = ev.num(e, &b, &u);
        // Outward rounding takes an exact 0 to -5e-324: a negative part below the smallest
        // normal number changes no bound.
        if r.lo >= -f64::MIN_POSITIVE {
            Ok(())
        } else {
            Err(format!(
                "`bound` needs non-negative costs; {what} may be {} on the box",
                r.lo
            ))
        }
    };
    for mode in &model.modes {
        if let Some(c) = &mode.running {
            check(format!("the running cost of mode `{}`", mode.name), c)?;
        }
        for j in mode.jumps.iter().chain(&mode.switches) {
            if let Some(c) = &j.cost {
                check(
                    format!("the cost of `{}` in mode `{}`", j.name, mode.name),
                    c,
                )?;
            }
        }
    }
    for t in &model.targets {
        if let Some(c) = &t.terminal {
            check("a target's terminal cost".into(), c)?;
        }
    }
    Ok(())
}

/// What a step from one cell is built from.
struct Builder<'a> {
    model: &'a Model,
    axes: &'a [Axis],
    ev: Eval<'a>,
    step: Step,
    /// The discount rate (0: none).
    rate: f64,
    hull: Vec<Iv>,
    levels: Vec<Vec<Iv>>,
}

/// How long a step is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// The same length everywhere.
    Fixed(f64),
    /// Long enough, in each cell and for each control, that the fastest variable crosses
    /// this many cells (at most `cap`).
    Cells {
        /// Cells crossed per step.
        cells: f64,
        /// The longest step.
        cap: f64,
    },
}

/// Enclosures per step.
const SUBSTEPS: usize = 4;

/// The pessimistic abstraction's step lengths, as multiples of the step: a controller may
/// also hold a level for a shorter or a longer time (near a small target only a step of
/// about one cell can be certified to end inside it).
const UPPER_SCALES: [f64; 5] = [0.125, 0.25, 0.5, 1.0, 2.0];

/// One step enclosed: its timing, the box of every trajectory over it, and of its ends.
struct Enclosed {
    t: Timing,
    tube: Vec<Iv>,
    end: Vec<Iv>,
}

/// A step's length, the discount of its end and the weight of its running cost
/// (`int_0^dt exp(-rate t) dt`).
#[derive(Clone, Copy, Debug)]
struct Timing {
    dt: f64,
    gamma: f64,
    weight: f64,
}

/// Builds both abstractions.
pub fn build(model: &Model, axes: &[Axis], step: Step) -> Abstraction {
    let rate = match model.discount {
        Discount::Rate(r) if r > 0.0 => r,
        _ => 0.0,
    };
    let b = Builder {
        model,
        axes,
        ev: Eval { axes },
        step,
        rate,
        hull: control_hull(model),
        levels: control_levels(model),
    };
    let cells: usize = axes.iter().map(|a| a.points).product();
    let mut rules = Vec::with_capacity(cells * model.modes.len());
    let mut allowed_points = Vec::with_capacity(cells * model.modes.len());
    for m in 0..model.modes.len() {
        for c in 0..cells {
            rules.push(b.cell(m, &b.cell_box(c)));
            let point: Vec<Iv> = b.point(c).into_iter().map(Iv::point).collect();
            allowed_points.push(b.allowed(m, &point) != Tri::No);
        }
    }
    Abstraction {
        axes: axes.to_vec(),
        cells,
        rules,
        allowed_points,
        endless_run_bound: endless_run_bound(model, axes, rate),
    }
}

/// See [`Abstraction::endless_run_bound`]: `int e^(-R t) c dt <= max c / R` along any run,
/// instant jumps add nothing, and the run may end once at a target.
fn endless_run_bound(model: &Model, axes: &[Axis], rate: f64) -> Option<f64> {
    if rate <= 0.0 {
        return None;
    }
    let ev = Eval { axes };
    let (b, u) = (domain(axes), control_hull(model));
    let mut running = 0.0f64;
    for mode in &model.modes {
        if let Some(c) = &mode.running {
            running = running.max(ev.num(c, &b, &u).hi);
        }
        for j in mode.jumps.iter().chain(&mode.switches) {
            if let Some(c) = &j.cost
                && ev.num(c, &b, &u).hi > 0.0
            {
                return None;
            }
        }
    }
    let terminal = model
        .targets
        .iter()
        .filter_map(|t| t.terminal.as_ref())
        .map(|c| ev.num(c, &b, &u).hi)
        .fold(0.0f64, f64::max);
    let m = running / rate + terminal;
    m.is_finite().then_some(m)
}

impl Builder<'_> {
    /// The step from box `b` of `mode` under the controls `u`, scaled by `1 / 2^halvings`.
    fn timing(&self, mode: &Mode, b: &[Iv], u: &[Iv], halvings: i32) -> Timing {
        let dt = match self.step {
            Step::Fixed(dt) => dt,
            Step::Cells { cells, cap } => {
                let r = self.ev.rates(mode, b, u);
                let per_cell = self
                    .axes
                    .iter()
                    .zip(&r)
                    .map(|(a, r)| a.step / r.lo.abs().max(r.hi.abs()))
                    .fold(f64::INFINITY, f64::min);
                (cells * per_cell).min(cap)
            }
        } * 0.5f64.powi(halvings);
        let (gamma, weight) = if self.rate > 0.0 {
            (
                (-self.rate * dt).exp(),
                -(-self.rate * dt).exp_m1() / self.rate,
            )
        } else {
            (1.0, dt)
        };
        Timing { dt, gamma, weight }
    }

    /// A step from `b` under the controls `u`, its length scaled by `scale`: its timing,
    /// the box of every trajectory over it and the box of its end points. The step is made
    /// of [`SUBSTEPS`] enclosures one after the other (each from the end box of the one
    /// before), which keeps the end box close to the true reachable set; it is halved until
    /// every enclosure is found (at most four times).
    fn enclosed(&self, mode: &Mode, b: &[Iv], u: &[Iv], scale: f64) -> Option<Enclosed> {
        let rate = |x: &[Iv]| self.ev.rates(mode, x, u);
        (0..5).find_map(|k| {
            let mut t = self.timing(mode, b, u, k);
            t = self.rescaled(t, scale);
            let h = t.dt / SUBSTEPS as f64;
            let mut end = b.to_vec();
            let mut tube = b.to_vec();
            for _ in 0..SUBSTEPS {
                let sub = enclose::tube(&rate, &end, h)?;
                end = enclose::step_end(&rate, &end, &sub, h);
                tube = tube.iter().zip(&sub).map(|(a, s)| a.join(*s)).collect();
            }
            Some(Enclosed { t, tube, end })
        })
    }

    /// A timing with its step scaled.
    fn rescaled(&self, t: Timing, scale: f64) -> Timing {
        if scale == 1.0 {
            return t;
        }
        let dt = t.dt * scale;
        let (gamma, weight) = if self.rate > 0.0 {
            (
                (-self.rate * dt).exp(),
                -(-self.rate * dt).exp_m1() / self.rate,
            )
        } else {
            (1.0, dt)
        };
        Timing { dt, gamma, weight }
    }

    /// The grid point of cell `c`.
    fn point(&self, mut c: usize) -> Vec<f64> {
        let mut p = vec![0.0; self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            p[i] = a.point(c % a.points);
            c /= a.points;
        }
        p
    }

    /// The box of cell `c` (row-major index).
    fn cell_box(&self, mut c: usize) -> Vec<Iv> {
        let mut b = vec![Iv::point(0.0); self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            let k = c % a.points;
            c /= a.points;
            let x = a.point(k);
            b[i] = if a.periodic {
                Iv::new(x, x + a.step)
            } else {
                Iv::new((x - a.step / 2.0).max(a.lo), (x + a.step / 2.0).min(a.hi))
            };
        }
        b
    }

    /// The cells a box meets in `mode`; `clip`: the parts outside a constrained axis are
    /// dropped (`None` when nothing is left), else a box leaving it gives `None`.
    fn succ(&self, mode: usize, b: &[Iv], clip: bool) -> Option<Succ> {
        const EPS: f64 = 1e-9;
        let mut ranges = Vec::with_capacity(b.len());
        for (a, x) in self.axes.iter().zip(b) {
            if x.lo.is_nan() || x.hi.is_nan() {
                return None;
            }
            let n = a.points as i64;
            if a.periodic {
                if !x.width().is_finite() {
                    return None;
                }
                let i0 = ((x.lo - a.lo) / a.step - 1.0 - EPS).ceil() as i64;
                let i1 = ((x.hi - a.lo) / a.step + EPS).floor() as i64;
                ranges.push(if i1 - i0 + 1 >= n {
                    (0, n - 1)
                } else {
                    (i0, i1)
                });
                continue;
            }
            let (lo, hi) = if clip {
                (x.lo.max(a.lo), x.hi.min(a.hi))
            } else if x.lo < a.lo || x.hi > a.hi {
                return None;
            } else {
                (x.lo, x.hi)
            };
            if lo > hi {
                return None;
            }
            let i0 = ((lo - a.lo) / a.step - 0.5 - EPS).ceil().max(0.0) as i64;
            let i1 = ((hi - a.lo) / a.step + 0.5 + EPS)
                .floor()
                .min((n - 1) as f64) as i64;
            ranges.push((i0, i1));
        }
        Some(Succ { mode, ranges })
    }

    /// Whether a box is certainly allowed (invariant and forbidden sets) in `mode`, and
    /// whether it may be.
    fn allowed(&self, mode: usize, b: &[Iv]) -> Tri {
        let mut t = Tri::Yes;
        let join = |t: Tri, u: Tri| match (t, u) {
            (Tri::No, _) | (_, Tri::No) => Tri::No,
            (Tri::Yes, Tri::Yes) => Tri::Yes,
            _ => Tri::Maybe,
        };
        if let Some(inv) = &self.model.modes[mode].invariant {
            t = join(t, self.ev.truth(inv, b, &self.hull));
        }
        for f in &self.model.forbids {
            let not = match self.ev.truth(f, b, &self.hull) {
                Tri::Yes => Tri::No,
                Tri::No => Tri::Yes,
                Tri::Maybe => Tri::Maybe,
            };
            t = join(t, not);
        }
        t
    }

    /// Whether every trajectory in `tube` keeps to the box, the invariant and the forbidden
    /// sets until it jumps: each part of the tube outside the box (per constrained axis),
    /// or where the invariant may fail (narrowed by its negation where that is a box), or
    /// where a forbidden set may hold, lies where some jump's guard certainly holds, so that
    /// a trajectory jumps, at the latest, on the way in.
    fn kept_until_jump(&self, m: usize, mode: &Mode, tube: &[Iv]) -> bool {
        let jumped = |piece: &[Iv]| {
            mode.jumps.iter().any(|j| match &j.guard {
                Some(g) => self.ev.truth(g, piece, &self.hull) == Tri::Yes,
                None => true,
            })
        };
        for (i, a) in self.axes.iter().enumerate() {
            if a.periodic {
                continue;
            }
            if tube[i].lo < a.lo {
                let mut piece = tube.to_vec();
                piece[i] = Iv::new(tube[i].lo, a.lo);
                if !jumped(&piece) {
                    return false;
                }
            }
            if tube[i].hi > a.hi {
                let mut piece = tube.to_vec();
                piece[i] = Iv::new(a.hi, tube[i].hi);
                if !jumped(&piece) {
                    return false;
                }
            }
        }
        let inside = self.clip_to_box(tube);
        if let Some(inv) = &self.model.modes[m].invariant
            && self.ev.truth(inv, &inside, &self.hull) != Tri::Yes
        {
            let failing = narrow_not(inv, &inside);
            if !jumped(&failing) {
                return false;
            }
        }
        self.model.forbids.iter().all(|f| {
            self.ev.truth(f, &inside, &self.hull) == Tri::No || jumped(&narrow(f, &inside))
        })
    }

    /// The box clipped to the constrained axes' intervals.
    fn clip_to_box(&self, b: &[Iv]) -> Vec<Iv> {
        self.axes
            .iter()
            .zip(b)
            .map(|(a, x)| {
                if a.periodic {
                    *x
                } else {
                    Iv::new(x.lo.max(a.lo), x.hi.min(a.hi))
                }
            })
            .collect()
    }

    /// Whether some target holds on the box, and the terminal cost's bounds where one may.
    fn target(&self, b: &[Iv]) -> (Tri, Iv) {
        let mut t = Tri::No;
        let mut term: Option<Iv> = None;
        for tg in &self.model.targets {
            let h = self.ev.truth(&tg.guard, b, &self.hull);
            if h == Tri::No {
                continue;
            }
            let inside = narrow(&tg.guard, b);
            let c = match &tg.terminal {
                Some(e) => self.ev.num(e, &inside, &self.hull),
                None => Iv::point(0.0),
            };
            term = Some(term.map_or(c, |x| x.join(c)));
            t = match (t, h) {
                (Tri::Yes, _) | (_, Tri::Yes) => Tri::Yes,
                _ => Tri::Maybe,
            };
        }
        (t, term.unwrap_or(Iv::point(0.0)))
    }

    /// A jump or switch taken from the part of `b` where its guard holds: the cells of its
    /// reset and its cost's bounds (`None` when its guard cannot hold on `b`).
    fn transition(&self, j: &Jump, b: &[Iv], clip: bool) -> Option<(Tri, Option<Succ>, Iv)> {
        let held = match &j.guard {
            Some(g) => self.ev.truth(g, b, &self.hull),
            None => Tri::Yes,
        };
        if held == Tri::No {
            return None;
        }
        let from = match &j.guard {
            Some(g) => narrow(g, b),
            None => b.to_vec(),
        };
        let to = reset(&self.ev, &j.resets, &from, &self.hull);
        let cost = match &j.cost {
            Some(c) => self.ev.num(c, &from, &self.hull),
            None => Iv::point(0.0),
        };
        let succ = self.succ(j.target, &to, clip).filter(|s| {
            // A pessimistic successor must land where the target mode allows it.
            clip || self.allowed(s.mode, &to) == Tri::Yes
        });
        Some((held, succ, cost))
    }

    /// The rules of cell `b` of mode `m`.
    fn cell(&self, m: usize, b: &[Iv]) -> CellRules {
        let mut rules = CellRules::default();
        if self.allowed(m, b) == Tri::No {
            return rules;
        }
        // The bounds are over the cell's allowed points (their value is what successors
        // read; a point outside the invariant has value inf and is reported as such): the
        // runs start from the cell narrowed by the invariant.
        let narrowed = match &self.model.modes[m].invariant {
            Some(inv) => narrow(inv, b),
            None => b.to_vec(),
        };
        let b = narrowed.as_slice();
        let (target, term) = self.target(b);
        if target.may() {
            rules.lower.push(Part {
                cost: term.lo,
                gamma: 1.0,
                succ: None,
            });
        }
        if target == Tri::Yes {
            rules.upper.push(vec![Part {
                cost: term.hi,
                gamma: 1.0,
                succ: None,
            }]);
            return rules;
        }
        let mode = &self.model.modes[m];
        // Outcomes a point of the cell may be forced into, in every pessimistic candidate.
        let mut forced: Vec<Part> = Vec::new();
        if target.may() {
            forced.push(Part {
                cost: term.hi,
                gamma: 1.0,
                succ: None,
            });
        }
        let mut must_jump = false;
        for j in &mode.jumps {
            let Some((held, lo_succ, lo_cost)) = self.transition(j, b, true) else {
                continue;
            };
            if let Some(s) = lo_succ {
                rules.lower.push(part(lo_cost.lo, 1.0, s));
            }
            forced.push(match self.transition(j, b, false) {
                Some((_, Some(s), up_cost)) => part(up_cost.hi, 1.0, s),
                _ => infinite(),
            });
            must_jump |= held == Tri::Yes;
        }
        for s in &mode.switches {
            if let Some((held, lo_succ, lo_cost)) = self.transition(s, b, true) {
                if let Some(x) = lo_succ {
                    rules.lower.push(part(lo_cost.lo, 1.0, x));
                }
                if let (Tri::Yes, Some((_, Some(x), up_cost))) =
                    (held, self.transition(s, b, false))
                {
                    let mut cand = forced.clone();
                    cand.push(part(up_cost.hi, 1.0, x));
                    rules.upper.push(cand);
                }
            }
        }
        if must_jump {
            rules.upper.push(forced);
            return rules;
        }
        if !mode.flow.is_empty() {
            self.flow_lower(m, mode, b, &mut rules.lower);
            for u in &self.levels {
                for scale in UPPER_SCALES {
                    if let Some(mut cand) = self.flow_upper(m, mode, b, u, scale) {
                        cand.extend(forced.iter().cloned());
                        rules.upper.push(cand);
                    }
                }
            }
        }
        rules
    }

    /// The optimistic outcomes of a flow step: every control of the hull, the best end
    /// cell, the least running cost; events the tube may meet end or redirect it at once.
    fn flow_lower(&self, m: usize, mode: &Mode, b: &[Iv], out: &mut Vec<Part>) {
        let Some(Enclosed { t, tube, end }) = self.enclosed(mode, b, &self.hull, 1.0) else {
            // No enclosure: nothing is known of the step but that costs are not negative.
            out.push(Part {
                cost: 0.0,
                gamma: 1.0,
                succ: None,
            });
            return;
        };
        let (target, term) = self.target(&tube);
        if target.may() {
            out.push(Part {
                cost: t.gamma * term.lo,
                gamma: 1.0,
                succ: None,
            });
        }
        for j in mode.jumps.iter().chain(&mode.switches) {
            if let Some((_, Some(s), c)) = self.transition(j, &tube, true) {
                out.push(part(t.gamma * c.lo, t.gamma, s));
            }
        }
        let cost = match &mode.running {
            Some(c) => self.ev.num(c, &tube, &self.hull).lo.max(0.0),
            None => 0.0,
        };
        if let Some(s) = self.succ(m, &end, true) {
            out.push(part(t.weight * cost, t.gamma, s));
        }
    }

    /// The pessimistic candidate of control levels `u` held for one step: `None` when the
    /// tube may leave the box or the allowed set, or has no enclosure.
    fn flow_upper(
        &self,
        m: usize,
        mode: &Mode,
        b: &[Iv],
        u: &[Iv],
        scale: f64,
    ) -> Option<Vec<Part>> {
        let Enclosed { t, tube, end } = self.enclosed(mode, b, u, scale)?;
        if !self.kept_until_jump(m, mode, &tube) {
            return None;
        }
        // A run that does not jump ends inside the box and the invariant (`None`: every
        // run jumps on the way, as `kept_until_jump` showed).
        let end = self.clip_to_box(&end);
        let end = match &mode.invariant {
            Some(inv) => narrow_within(inv, &end),
            None => Some(end).filter(|e| e.iter().all(|x| x.lo <= x.hi)),
        };
        let cost = match &mode.running {
            Some(c) => self.ev.num(c, &tube, u).hi,
            None => 0.0,
        };
        let step_cost = t.weight * cost;
        let mut cand = Vec::new();
        // Events inside the step: the run may end at a target, or jump (discounted by at
        // most 1, the costs being non-negative).
        let (target, term) = self.target(&tube);
        if target.may() {
            cand.push(Part {
                cost: step_cost + term.hi,
                gamma: 1.0,
                succ: None,
            });
        }
        for j in &mode.jumps {
            if let Some((_, s, c)) = self.transition(j, &tube, false) {
                cand.push(match s {
                    Some(s) => part(step_cost + c.hi, 1.0, s),
                    None => infinite(),
                });
            }
        }
        if let Some(end) = end {
            let s = self.succ(m, &end, false)?;
            cand.push(part(step_cost, t.gamma, s));
        }
        Some(cand)
    }
}

fn part(cost: f64, gamma: f64, succ: Succ) -> Part {
    Part {
        cost,
        gamma,
        succ: Some(succ),
    }
}

/// An outcome that cannot be bounded: infinite cost.
fn infinite() -> Part {
    Part {
        cost: f64::INFINITY,
        gamma: 1.0,
        succ: None,
    }
}

/// The box narrowed by a guard's `variable OP constant` conjuncts ([`interval::narrow`]).
fn narrow(guard: &TExpr, b: &[Iv]) -> Vec<Iv> {
    let wide: Vec<Interval> = b.iter().map(|x| Interval::closed(x.lo, x.hi)).collect();
    interval::narrow(guard, &wide)
        .iter()
        .zip(b)
        .map(|(n, x)| {
            if n.is_empty() {
                *x
            } else {
                Iv::new(n.lo, n.hi)
            }
        })
        .collect()
}

/// The box narrowed by a condition's `variable OP constant` conjuncts, `None` when nothing
/// of it is left.
fn narrow_within(cond: &TExpr, b: &[Iv]) -> Option<Vec<Iv>> {
    let wide: Vec<Interval> = b.iter().map(|x| Interval::closed(x.lo, x.hi)).collect();
    let n = interval::narrow(cond, &wide);
    if n.iter().any(Interval::is_empty) || b.iter().any(|x| x.lo > x.hi) {
        return None;
    }
    Some(n.iter().map(|x| Iv::new(x.lo, x.hi)).collect())
}

/// The part of the box where a condition may fail: narrowed by the negation of a single
/// `variable OP constant` comparison, else the whole box (a sound over-approximation).
fn narrow_not(cond: &TExpr, b: &[Iv]) -> Vec<Iv> {
    use crate::ast::BinOp;
    use crate::model::TExprKind;
    let negated = match &cond.kind {
        TExprKind::Binary(op, x, y) => {
            let flipped = match op {
                BinOp::Lt => BinOp::Ge,
                BinOp::Le => BinOp::Ge,
                BinOp::Gt => BinOp::Le,
                BinOp::Ge => BinOp::Le,
                _ => return b.to_vec(),
            };
            // The closure of the negation (`x < c` fails on `x >= c`; `x <= c` on `x > c`,
            // whose closure is `x >= c`).
            TExpr::new(TExprKind::Binary(flipped, x.clone(), y.clone()), cond.ty)
        }
        _ => return b.to_vec(),
    };
    narrow(&negated, b)
}

/// The box after resets (each reads the box before them).
fn reset(ev: &Eval<'_>, resets: &[(usize, Update)], b: &[Iv], controls: &[Iv]) -> Vec<Iv> {
    let mut out = b.to_vec();
    for (v, u) in resets {
        out[*v] = match u {
            Update::Expr(e) => ev.num(e, b, controls),
            Update::Any(x, y) => ev.num(x, b, controls).join(ev.num(y, b, controls)),
            Update::OneOf(vs) => vs
                .iter()
                .map(|e| ev.num(e, b, controls))
                .reduce(Iv::join)
                .unwrap_or(Iv::all()),
        };
    }
    out
}
