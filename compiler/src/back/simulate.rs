//! Simulation of the computed policy through the true continuous dynamics.
//!
//! Input: the checked model, the kernel IR (layout, time step, whether it plans with the
//! primitive choices and with behaviors) and the solved values on the grid (with behaviors,
//! the planning model's). Output: a [`Trajectory`]: one row per event (start, decision step,
//! behavior step, jump, switch, target, stuck, end) with time, mode, state, controls and the
//! discounted cost so far.
//! Invariants and method: at each decision (every `dt` of the discretization) the choice is
//! the Bellman minimization at the current off-grid point — every control level's flow step
//! (the solver's integrator and `dt`, followed by the jumps whose guards hold at its end) and
//! every allowed switch destination, valued with the multilinear interpolation of the solved
//! values; the chosen control is then applied to the continuous dynamics with fine RK4 steps,
//! and a jump guard that becomes true inside a fine step is located by bisection before its
//! reset is applied (the flows, integrators and jump location are [`crate::dynamics`]'s).
//! Where the plan has `hold` behaviors, each that may start competes at a decision by its
//! roll-out value (`simulate/laws.rs`); a chosen one runs its law (the control set at each
//! step's start and held over the step, jumps the first declared) through the same fine
//! steps until its condition holds, then the simulation chooses again. Under `use behaviors`
//! no control level or switch is offered.
//! Costs are integrated by the trapezoid rule and discounted continuously. The state is
//! kept on `clamp` and `periodic` axes as the kernels keep it (every step's end and reset
//! through [`dynamics::bounded`]); a periodic axis interpolates between its last point and
//! point 0.

mod laws;

use crate::ast::Sense;
use crate::dynamics::{self, control_levels, first_jump, inside, num, reset, truth};
use crate::model::{Discount, Domain, Model, Update};
use hybridc_ir::kernel::{Boundary, KernelIr};

/// One row of the trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time.
    pub t: f64,
    /// Mode index.
    pub mode: usize,
    /// State values.
    pub x: Vec<f64>,
    /// Control values in force.
    pub u: Vec<f64>,
    /// What happened (`start`, `step`, `jump:NAME`, `switch:NAME`, `target`, `stuck`, `end`).
    pub event: String,
    /// Discounted cost accumulated so far (terminal term included at a target).
    pub cost: f64,
}

/// The result of a simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The rows, in time order.
    pub rows: Vec<Row>,
    /// The total discounted cost.
    pub total: f64,
    /// The interpolated value function at the start, for comparison.
    pub value_at_start: f64,
}

/// The model, the layout and the solved values the decisions are made with.
struct Sim<'a> {
    model: &'a Model,
    ir: &'a KernelIr,
    values: &'a [f64],
    /// 1 under minimize, -1 under maximize: `sign * q` is minimized.
    sign: f64,
}

impl Sim<'_> {
    /// The interpolated solved value at a point, over its feasible corners renormalized as
    /// the kernels read an interpolated step (`None` outside the grid or where no corner with
    /// a positive weight is feasible).
    fn value(&self, mode: usize, x: &[f64]) -> Option<f64> {
        let l = &self.ir.layout;
        let mut corners: Vec<(u64, f64)> = vec![(mode as u64 * l.per_mode, 1.0)];
        for (i, a) in l.axes.iter().enumerate() {
            let mut next = Vec::with_capacity(corners.len() * 2);
            match a.real {
                Some(r) => {
                    let g = (x[i] - r.lo) / r.step;
                    // On a periodic axis the cell after the last point ends at point 0.
                    let periodic = r.boundary == Boundary::Periodic;
                    let cells = if periodic { r.points } else { r.points - 1 };
                    if !(g >= -1e-9 && g <= cells as f64 + 1e-9) {
                        return None;
                    }
                    let i0 = (g.floor().max(0.0) as u64).min(cells - 1);
                    let i1 = if periodic {
                        (i0 + 1) % r.points
                    } else {
                        i0 + 1
                    };
                    let w = (g - i0 as f64).clamp(0.0, 1.0);
                    for (s, p) in &corners {
                        next.push((s + i0 * a.stride, p * (1.0 - w)));
                        next.push((s + i1 * a.stride, p * w));
                    }
                }
                None => {
                    let off = x[i].round() as i64 - a.lo;
                    if off < 0 || off as u64 >= a.count {
                        return None;
                    }
                    for (s, p) in &corners {
                        next.push((s + off as u64 * a.stride, *p));
                    }
                }
            }
            corners = next;
        }
        // As the kernels read an interpolated step: the feasible corners, renormalized.
        let v = hybridc_runtime::renormalized_mean(
            corners
                .into_iter()
                .map(|(s, p)| (p, self.values[s as usize])),
            f64::INFINITY,
        );
        v.is_finite().then_some(v)
    }

    /// The terminal term of the first target whose guard holds at `x`, if any. As for start
    /// sets, a comparison that reads a real variable holds within a billionth of its cell: a
    /// trajectory that ends at 5.4999999999999885 has reached `x >= 5.5`.
    fn is_target(&self, x: &[f64]) -> Result<Option<f64>, String> {
        let reals: Vec<_> = self.ir.layout.axes.iter().map(|a| a.real).collect();
        for t in &self.model.targets {
            let guard = hybridc_ir::kernel::within_cells(&t.guard, &reals);
            if truth(self.model, &guard, x, &[])? {
                return Ok(Some(match &t.terminal {
                    Some(e) => num(self.model, e, x, &[])?,
                    None => 0.0,
                }));
            }
        }
        Ok(None)
    }
}

/// The best switch at a point: its Q-value, destination mode, landing point, name and cost.
struct SwitchPick {
    q: f64,
    target: usize,
    landing: Vec<f64>,
    name: String,
    cost: f64,
}

/// A simulation under way: the settings, the current time, mode, point and controls, the
/// discounted cost so far and the rows so far.
struct Run<'a> {
    sim: Sim<'a>,
    /// The decision interval.
    dt: f64,
    /// The discretization's time step (of the planning step of each decision).
    dt_plan: f64,
    /// The continuous discount rate.
    lambda: f64,
    /// The control levels (see [`control_levels`]).
    levels: Vec<Vec<f64>>,
    t: f64,
    m: usize,
    x: Vec<f64>,
    u: Vec<f64>,
    total: f64,
    rows: Vec<Row>,
    /// The interpolated value function at the start.
    value_at_start: f64,
    /// The `hold` behaviors the planner chose among.
    laws: Vec<laws::Law<'a>>,
    /// Most steps of one behavior (the solve setting `max_steps`).
    max_steps: u64,
    /// Jumps taken so far (a behavior's step has `jumped` when it grew).
    jumps: u64,
    /// Under a behavior's law: a jump is the first declared whose guard holds, as in
    /// planning (a fixed law makes no choice).
    first_jump_only: bool,
}

/// What a decision chose.
enum Decision {
    /// The best control level, to be the controls for one decision interval.
    Flow(Vec<f64>),
    /// A behavior, by its index among [`Run::laws`], runs until it ends.
    Behavior(usize),
    /// Nothing is left to do.
    Stuck,
}

#[allow(clippy::too_many_arguments)]
/// Simulates from `(mode, x)` for at most `decisions` decisions of length `dt` (the
/// discretization's step unless given; each step of a behavior is one), integrating with
/// `fine` RK4 steps per decision.
pub fn simulate(
    model: &Model,
    ir: &KernelIr,
    values: &[f64],
    mode: usize,
    x: Vec<f64>,
    decisions: u64,
    dt: Option<f64>,
    fine: u32,
) -> Result<Trajectory, String> {
    let mut run = Run::start(model, ir, values, mode, x, dt)?;
    let mut left = decisions;
    loop {
        if let Some(term) = run.sim.is_target(&run.x)? {
            run.total += run.disc(run.t) * term;
            run.push("target".into());
            return Ok(run.finish());
        }
        if left == 0 {
            run.push("end".into());
            return Ok(run.finish());
        }
        match run.decide()? {
            Decision::Flow(level) => {
                run.apply(level);
                run.integrate(fine)?;
                run.push("step".into());
                left -= 1;
            }
            Decision::Behavior(b) if run.hold(b, fine, &mut left)? > 0 => {}
            Decision::Behavior(_) | Decision::Stuck => {
                run.push("stuck".into());
                return Ok(run.finish());
            }
        }
    }
}

impl<'a> Run<'a> {
    /// A run at `(mode, x)` at time 0, its first row (`start`) recorded, the controls at the
    /// first level.
    fn start(
        model: &'a Model,
        ir: &'a KernelIr,
        values: &'a [f64],
        mode: usize,
        x: Vec<f64>,
        dt: Option<f64>,
    ) -> Result<Run<'a>, String> {
        let sim = Sim {
            model,
            ir,
            values,
            sign: if model.sense == Sense::Maximize {
                -1.0
            } else {
                1.0
            },
        };
        let dt_plan = ir
            .dt
            .ok_or("the model has no flow: there is nothing to simulate in continuous time")?;
        let dt = dt.unwrap_or(dt_plan);
        let lambda = match model.discount {
            Discount::Rate(l) => l,
            Discount::Factor(f) => -f.ln() / dt_plan,
            Discount::None => 0.0,
        };
        let levels = control_levels(model);
        // A start on a periodic axis's `hi` is its `lo`.
        let x = dynamics::bounded(model, x);
        // No feasible corner inside the box: the value there is the infeasible one.
        let value_at_start = sim.value(mode, &x).unwrap_or(sim.sign * f64::INFINITY);
        let u = levels.first().cloned().unwrap_or_default();
        let rows = vec![Row {
            t: 0.0,
            mode,
            x: x.clone(),
            u: u.clone(),
            event: "start".into(),
            cost: 0.0,
        }];
        Ok(Run {
            laws: laws::hold_laws(model, ir),
            max_steps: model.solve.max_steps,
            jumps: 0,
            first_jump_only: false,
            sim,
            dt,
            dt_plan,
            lambda,
            levels,
            t: 0.0,
            m: mode,
            x,
            u,
            total: 0.0,
            rows,
            value_at_start,
        })
    }

    /// The discount factor at time `t`.
    fn disc(&self, t: f64) -> f64 {
        (-self.lambda * t).exp()
    }

    /// Takes the controls `u` for the next step. A row shows the controls of the step that
    /// ended there, and the start row those of the first step (not a placeholder level).
    fn apply(&mut self, u: Vec<f64>) {
        if self.rows.len() == 1 {
            self.rows[0].u.clone_from(&u);
        }
        self.u = u;
    }

    /// Records a row of the current time, mode, point, controls and cost.
    fn push(&mut self, event: String) {
        self.rows.push(Row {
            t: self.t,
            mode: self.m,
            x: self.x.clone(),
            u: self.u.clone(),
            event,
            cost: self.total,
        });
    }

    /// The trajectory so far.
    fn finish(self) -> Trajectory {
        Trajectory {
            rows: self.rows,
            total: self.total,
            value_at_start: self.value_at_start,
        }
    }

    /// A decision: instant switches first, each taken (at most 8 in a row) when it beats
    /// every flow level and behavior, then the best of those. `Stuck` when nothing is left to
    /// do (no flow level, behavior or better switch).
    fn decide(&mut self) -> Result<Decision, String> {
        let mut switched = 0;
        loop {
            let stay = self.best_stay()?;
            let sign = self.sim.sign;
            match (self.best_switch()?, stay) {
                (Some(sw), fb)
                    if fb.as_ref().is_none_or(|(fq, _)| sign * sw.q < sign * fq)
                        && switched < 8 =>
                {
                    self.total += self.disc(self.t) * sw.cost;
                    self.m = sw.target;
                    self.x = sw.landing;
                    switched += 1;
                    self.push(format!("switch:{}", sw.name));
                }
                (_, Some((_, d))) => return Ok(d),
                (_, None) => return Ok(Decision::Stuck),
            }
        }
    }

    /// The best choice that stays in the mode: a flow level or a behavior, by its Q-value;
    /// ties go to the flow level.
    fn best_stay(&self) -> Result<Option<(f64, Decision)>, String> {
        let (m, dt, lambda) = (self.m, self.dt_plan, self.lambda);
        let flow = best_flow(&self.sim, m, &self.x, &self.levels, dt, lambda)?;
        let mut best = flow.map(|(q, level)| (q, None, level));
        for (i, law) in self.laws.iter().enumerate() {
            let Some(q) = law.q(&self.sim, m, &self.x, &self.u, dt, lambda, self.max_steps)? else {
                continue;
            };
            if best
                .as_ref()
                .is_none_or(|(b, _, _)| self.sim.sign * q < self.sim.sign * b)
            {
                best = Some((q, Some(i), Vec::new()));
            }
        }
        Ok(best.map(|(q, behavior, level)| match behavior {
            Some(i) => (q, Decision::Behavior(i)),
            None => (q, Decision::Flow(level)),
        }))
    }

    /// Runs behavior `b` from the current point: each step sets its control by the law at
    /// the step's start and holds it over one decision interval of the true dynamics (jumps
    /// the first declared, as in planning), a row `behavior:NAME` after each, until its
    /// condition holds, it has no step, a target is reached, `max_steps` steps are taken or
    /// `left` decisions are spent. Returns the steps taken.
    fn hold(&mut self, b: usize, fine: u32, left: &mut u64) -> Result<u64, String> {
        let mut steps = 0;
        while *left > 0 && steps < self.max_steps {
            let law = &self.laws[b];
            let time = steps as f64 * self.dt;
            let Some(u) = law.controls(self.sim.model, self.m, &self.x, &self.u, time)? else {
                break;
            };
            if plan_step(&self.sim, self.m, &self.x, &u, self.dt_plan)?.is_none() {
                break;
            }
            self.apply(u);
            let jumps = self.jumps;
            self.first_jump_only = true;
            let done = self.integrate(fine);
            self.first_jump_only = false;
            done?;
            steps += 1;
            *left -= 1;
            let name = self.laws[b].name;
            self.push(format!("behavior:{name}"));
            if self.sim.is_target(&self.x)?.is_some() {
                break;
            }
            let terms = laws::Terms {
                jumped: self.jumps > jumps,
                steps,
                time: steps as f64 * self.dt,
                mode: self.m,
            };
            if self.laws[b].ends(self.sim.model, &self.x, &terms)? {
                break;
            }
        }
        Ok(steps)
    }

    /// The best allowed switch at the current point, by its cost plus the interpolated value
    /// where it lands (landings outside the grid or the destination's invariant left out).
    fn best_switch(&self) -> Result<Option<SwitchPick>, String> {
        let (model, sim, x) = (self.sim.model, &self.sim, &self.x);
        let mut best: Option<SwitchPick> = None;
        if !sim.ir.primitives {
            return Ok(None);
        }
        for sw in &model.modes[self.m].switches {
            if let Some(g) = &sw.guard
                && !truth(model, g, x, &[])?
            {
                continue;
            }
            for landing in switch_landings(sim, sw, x)? {
                if !inside(model, sw.target, &landing)? {
                    continue;
                }
                let c = sw
                    .cost
                    .as_ref()
                    .map_or(Ok(0.0), |c| num(model, c, x, &[]))?;
                let Some(v) = sim.value(sw.target, &landing) else {
                    continue;
                };
                let q = c + v;
                if best.as_ref().is_none_or(|b| sim.sign * q < sim.sign * b.q) {
                    best = Some(SwitchPick {
                        q,
                        target: sw.target,
                        landing,
                        name: sw.name.clone(),
                        cost: c,
                    });
                }
            }
        }
        Ok(best)
    }

    /// The chosen controls on the true dynamics for one decision interval: `fine` fine steps
    /// (at least one), stopping early at a target.
    fn integrate(&mut self, fine: u32) -> Result<(), String> {
        let h = self.dt / f64::from(fine.max(1));
        for _ in 0..fine.max(1) {
            self.fine_step(h)?;
            if self.sim.is_target(&self.x)?.is_some() {
                break;
            }
        }
        Ok(())
    }

    /// One fine step of length `h` (shorter when a jump guard is met inside it, the jump then
    /// taken), its running cost integrated by the trapezoid rule.
    fn fine_step(&mut self, h: f64) -> Result<(), String> {
        let model = self.sim.model;
        let g0 = self.running(&self.x)?;
        let (next, tau, jump) = dynamics::fine_step(model, self.m, &self.x, &self.u, h)?;
        let g1 = self.running(&next)?;
        self.total += 0.5 * tau * (self.disc(self.t) * g0 + self.disc(self.t + tau) * g1);
        self.t += tau;
        self.x = next;
        if let Some(first) = jump {
            let j = if self.first_jump_only {
                first
            } else {
                self.best_jump()?
            };
            self.take_jump(j)?;
        }
        Ok(())
    }

    /// Of the jumps whose guards hold at the current point, the one the Bellman update takes:
    /// the least (under maximize, the greatest) jump cost plus discounted interpolated value
    /// at the landing point; ties and points where no landing has a value go to the first
    /// declared.
    fn best_jump(&self) -> Result<usize, String> {
        let model = self.sim.model;
        let mut best: Option<(usize, f64)> = None;
        let mut first = None;
        for (i, j) in model.modes[self.m].jumps.iter().enumerate() {
            let Some(g) = &j.guard else { continue };
            if !truth(model, g, &self.x, &[])? {
                continue;
            }
            first.get_or_insert(i);
            let cost = j
                .cost
                .as_ref()
                .map_or(Ok(0.0), |c| num(model, c, &self.x, &[]))?;
            let landing = reset(model, &j.resets, &self.x)?;
            let Some(v) = self.sim.value(j.target, &landing) else {
                continue;
            };
            let q = self.sim.sign * (cost + v);
            if best.is_none_or(|(_, b)| q < b) {
                best = Some((i, q));
            }
        }
        best.map(|(i, _)| i)
            .or(first)
            .ok_or_else(|| "no jump guard holds where the step was cut".to_string())
    }

    /// The current mode's running cost at `x` under the current controls (0 without one).
    fn running(&self, x: &[f64]) -> Result<f64, String> {
        let model = self.sim.model;
        model.modes[self.m]
            .running
            .as_ref()
            .map_or(Ok(0.0), |r| num(model, r, x, &self.u))
    }

    /// Takes jump `j` of the current mode at the current point: its cost, its resets, its
    /// destination, and a row.
    fn take_jump(&mut self, j: usize) -> Result<(), String> {
        let model = self.sim.model;
        let jmp = &model.modes[self.m].jumps[j];
        let c = jmp
            .cost
            .as_ref()
            .map_or(Ok(0.0), |c| num(model, c, &self.x, &[]))?;
        self.total += self.disc(self.t) * c;
        self.x = reset(model, &jmp.resets, &self.x)?;
        self.m = jmp.target;
        self.jumps += 1;
        self.push(format!("jump:{}", jmp.name));
        Ok(())
    }
}

/// The points a switch may land on from `x`: every combination of its resets' options
/// (an `any in [a, b]` reset gives the grid points or the integers in the interval).
fn switch_landings(
    sim: &Sim<'_>,
    sw: &crate::model::Jump,
    x: &[f64],
) -> Result<Vec<Vec<f64>>, String> {
    let mut out = vec![x.to_vec()];
    for (v, u) in &sw.resets {
        let options: Vec<f64> = match u {
            Update::Expr(e) => vec![num(sim.model, e, x, &[])?],
            Update::OneOf(es) => es
                .iter()
                .map(|e| num(sim.model, e, x, &[]))
                .collect::<Result<_, _>>()?,
            Update::Any(a, b) => {
                let (a, b) = (num(sim.model, a, x, &[])?, num(sim.model, b, x, &[])?);
                match sim.ir.layout.axes[*v].real {
                    Some(r) => (0..r.points)
                        .map(|k| r.lo + r.step * k as f64)
                        .filter(|c| *c >= a - 1e-9 && *c <= b + 1e-9)
                        .collect(),
                    None => ((a.ceil() as i64)..=(b.floor() as i64))
                        .map(|k| k as f64)
                        .collect(),
                }
            }
        };
        out = out
            .into_iter()
            .flat_map(|p| {
                options.iter().map(move |o| {
                    let mut q = p.clone();
                    q[*v] = *o;
                    q
                })
            })
            .collect();
    }
    // A reset value leaving a `clamp` or `periodic` axis comes back onto it, as in the kernels.
    Ok(out
        .into_iter()
        .map(|p| dynamics::bounded(sim.model, p))
        .collect())
}

/// Where one planning step from `(m, x)` under the controls `u` ends: the flow step (the
/// solver's integrator and `dt`) and then the jumps whose guards hold at its end, the first
/// declared (at most 4 in a row), with the running cost at the start and the jumps' costs.
struct PlanStep {
    mode: usize,
    point: Vec<f64>,
    running: f64,
    jump_cost: f64,
    jumped: bool,
}

/// The planning step from `(m, x)` under `u`, `None` where it ends outside the state box or
/// the destination's invariant.
fn plan_step(
    sim: &Sim<'_>,
    m: usize,
    x: &[f64],
    u: &[f64],
    dt: f64,
) -> Result<Option<PlanStep>, String> {
    let model = sim.model;
    let end = dynamics::step(model, model.solve.scheme, m, x, u, dt)?;
    let running = model.modes[m]
        .running
        .as_ref()
        .map_or(Ok(0.0), |r| num(model, r, x, u))?;
    let (mut to, mut point, mut jump_cost) = (m, end, 0.0);
    let mut jumped = false;
    for _ in 0..4 {
        let Some(j) = first_jump(model, to, &point)? else {
            break;
        };
        let jmp = &model.modes[to].jumps[j];
        jump_cost += jmp
            .cost
            .as_ref()
            .map_or(Ok(0.0), |c| num(model, c, &point, &[]))?;
        point = reset(model, &jmp.resets, &point)?;
        to = jmp.target;
        jumped = true;
    }
    if !inside(model, to, &point)? {
        // As in the kernels: a step that leaves the box where a target holds is allowed, at
        // the share of the step's cost taken to there, and lands at its end clamped onto
        // the box (where the kernels valued it).
        if jumped {
            return Ok(None);
        }
        return Ok(
            exit_through_target(sim, m, x, &point)?.map(|share| PlanStep {
                mode: m,
                point: clamped(sim.model, &point),
                running: running * share,
                jump_cost: 0.0,
                jumped: false,
            }),
        );
    }
    Ok(Some(PlanStep {
        mode: to,
        point,
        running,
        jump_cost,
        jumped,
    }))
}

/// The share of the straight step from `x0` to `x1` taken before it first crosses the bound
/// of a constrained real axis, if a target (and the mode's invariant) holds at that crossing;
/// `None` otherwise (docs/language.md, "How this version discretizes flows").
fn exit_through_target(
    sim: &Sim<'_>,
    m: usize,
    x0: &[f64],
    x1: &[f64],
) -> Result<Option<f64>, String> {
    let mut share = 1.0f64;
    for ((s, a), b) in sim.model.states.iter().zip(x0).zip(x1) {
        if let Domain::Real {
            lo,
            hi,
            boundary: Boundary::Constrained,
            ..
        } = s.domain
        {
            if *b > hi {
                share = share.min((hi - a) / (b - a));
            } else if *b < lo {
                share = share.min((lo - a) / (b - a));
            }
        }
    }
    let crossing: Vec<f64> = x0
        .iter()
        .zip(x1)
        .map(|(a, b)| a + share * (b - a))
        .collect();
    let crossing = clamped(sim.model, &crossing);
    if !share.is_finite()
        || sim.is_target(&crossing)?.is_none()
        || !inside(sim.model, m, &crossing)?
    {
        return Ok(None);
    }
    Ok(Some(share))
}

/// The point `x` with each constrained real variable clamped onto its interval.
fn clamped(model: &Model, x: &[f64]) -> Vec<f64> {
    model
        .states
        .iter()
        .zip(x)
        .map(|(s, v)| match s.domain {
            Domain::Real {
                lo,
                hi,
                boundary: Boundary::Constrained,
                ..
            } => v.clamp(lo, hi),
            _ => *v,
        })
        .collect()
}

/// The best control level at a point: its Q-value by one planning step and interpolation.
fn best_flow(
    sim: &Sim<'_>,
    m: usize,
    x: &[f64],
    levels: &[Vec<f64>],
    dt: f64,
    lambda: f64,
) -> Result<Option<(f64, Vec<f64>)>, String> {
    if sim.model.modes[m].flow.is_empty() || !sim.ir.primitives {
        return Ok(None);
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for u in levels {
        let Some(step) = plan_step(sim, m, x, u, dt)? else {
            continue;
        };
        let Some(v) = sim.value(step.mode, &step.point) else {
            continue;
        };
        let q = dt * step.running + step.jump_cost + (-lambda * dt).exp() * v;
        if best.as_ref().is_none_or(|b| sim.sign * q < sim.sign * b.0) {
            best = Some((q, u.clone()));
        }
    }
    Ok(best)
}
