//! Reinforcement learning on the compiled model used as a simulator: TD(0) policy evaluation,
//! TD(0) control (state values, choices made greedily through the model's one-step
//! lookahead), Q-learning and SARSA over primitive choices, SMDP Q-learning and intra-option
//! Q-learning over behaviors.
//!
//! Input: a [`Stepper`] (the compiled kernel: its successor function is the simulator), the
//! [`KernelIr`] (layout, behaviors), the start states, the planner's values for the same
//! choice set (the yardstick of the learning curve) and, for TD(0), the policy to evaluate.
//! Output: [`Learned`]: the learned values, the greedy policy and one [`EpisodeRecord`] per
//! episode.
//!
//! TD(0) control ([`Algorithm::Td0Control`]) learns state values `V` only. At each decision
//! it looks one step ahead through the model (`lookahead.rs`: `Q(s, c) = cost + discount * sum
//! p V(s')` from the kernel's transitions for a primitive choice, from the behavior's macro
//! model for a behavior), takes the greedy choice or, with probability epsilon, a uniformly
//! random allowed one, and executes it in the simulator. After a greedy choice it moves
//! `V(s)` towards the sampled target `reward + discount * V(s')` (over a behavior, the run's
//! discounted reward and `beta^steps`); an exploratory choice moves the learner without
//! learning (Sutton and Barto's tic-tac-toe learner), so `V` learns the values of the greedy
//! policy, which are the optimal ones at the fixed point: the expected update is
//! `V(s) += alpha (T V(s) - V(s))` with `T` the Bellman optimality operator of the choice set.
//!
//! Invariants:
//! - one thread, one seeded xoshiro256++ stream: the same seed gives the same curve on any
//!   machine and thread count;
//! - the learned value of a state is `best_c Q(s, c)` (TD(0) and TD(0) control: `V(s)`),
//!   targets keep their terminal value; the errors of the curve are relative, `|learned -
//!   planned| / max(|planned|, 1)`, over the existing non-target states whose planned value is
//!   finite;
//! - a choice is executed exactly as the planner models it: a primitive choice is one sampled
//!   step, a behavior runs primitive steps until its condition holds, a target is reached or
//!   its action is no longer allowed, accumulating discounted rewards;
//! - a learning run whose values leave the finite range below 1e12 in magnitude stops with an
//!   error naming the episode (a too-large constant alpha).

mod lookahead;

use crate::behavior::{LastStep, Stepper, behavior_step};
use crate::model::{Algorithm, Value};
use hybridc_ir::interp::eval_in;
use hybridc_ir::kernel::KernelIr;
use hybridc_runtime::{ModelError, NO_CHOICE, Objective};
use lookahead::Lookahead;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Largest magnitude a learned value may reach.
pub const LEARN_LIMIT: f64 = 1e12;

/// Learning settings.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnOptions {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Episodes to run.
    pub episodes: u64,
    /// Learning rate.
    pub alpha: f64,
    /// Step size schedule: `alpha / (1 + alpha_decay * visits(s, c))` (0: constant).
    pub alpha_decay: f64,
    /// Exploration rate of epsilon-greedy choices.
    pub epsilon: f64,
    /// Exploration schedule: `epsilon / (1 + epsilon_decay * episode)` (0: constant).
    pub epsilon_decay: f64,
    /// Seed of the sampler.
    pub seed: u64,
    /// Most primitive steps of one episode.
    pub max_steps: u64,
    /// Most primitive steps of one behavior.
    pub behavior_max_steps: u64,
    /// Whether to measure the errors after every episode (the learning curve); without it the
    /// curve's error columns are NaN (used to time the simulator alone).
    pub record_errors: bool,
    /// Called after every episode with the episodes done and the total (progress reports;
    /// the callback does the IO, the learner none).
    pub progress: Option<EpisodeProgress>,
}

/// A callback of [`LearnOptions::progress`]: `(episodes done, episodes in all)`. Two are
/// always equal, so that options compare by their settings alone.
#[derive(Clone)]
pub struct EpisodeProgress(pub std::sync::Arc<dyn Fn(u64, u64) + Send + Sync>);

impl std::fmt::Debug for EpisodeProgress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EpisodeProgress")
    }
}

impl PartialEq for EpisodeProgress {
    fn eq(&self, _: &EpisodeProgress) -> bool {
        true
    }
}

/// Most rows the learning curve keeps.
pub const MAX_CURVE_POINTS: u64 = 10_000;

/// One row of the learning curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// Episode number, from 1.
    pub episode: u64,
    /// Root-mean-square relative error of the learned values.
    pub rms_error: f64,
    /// Largest relative error.
    pub max_error: f64,
    /// Root-mean-square relative error against the optimal values of [`learn_against`]
    /// (NaN without them, or when errors are not recorded).
    pub rms_vs_optimal: f64,
    /// Largest relative error against the optimal values (NaN without them).
    pub max_vs_optimal: f64,
    /// Discounted return of the episode (terminal term included).
    pub ret: f64,
    /// Primitive steps taken.
    pub steps: u64,
}

/// The result of a learning run.
#[derive(Clone, Debug, PartialEq)]
pub struct Learned {
    /// Learned value of every state.
    pub values: Vec<f64>,
    /// Greedy choice of every state (NO_CHOICE at targets and where nothing is allowed).
    pub policy: Vec<u32>,
    /// The learning curve: every episode when there are at most [`MAX_CURVE_POINTS`], else
    /// every k-th (k = ceil(episodes / MAX_CURVE_POINTS)) and the last, so that its memory
    /// stays bounded whatever `episodes`.
    pub curve: Vec<EpisodeRecord>,
    /// The first episode whose rms error is at most 1% (among all episodes, recorded or not).
    pub first_within_1pct: Option<EpisodeRecord>,
    /// Primitive steps simulated in all.
    pub steps: u64,
}

/// Why learning failed.
#[derive(Clone, Debug, PartialEq)]
pub enum LearnError {
    /// The model's code failed.
    Model(ModelError),
    /// The algorithm does not fit the choice set, or the options are out of range.
    Setup(String),
    /// The values left the finite range.
    Diverged(String),
}

impl std::fmt::Display for LearnError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LearnError::Model(e) => write!(f, "{e}"),
            LearnError::Setup(m) | LearnError::Diverged(m) => f.write_str(m),
        }
    }
}

impl From<ModelError> for LearnError {
    fn from(e: ModelError) -> Self {
        LearnError::Model(e)
    }
}

/// Called with every primitive step a choice takes: (learner, from, primitive action,
/// reward, discount, to, blocked).
type OnStep<'f> = dyn for<'a, 'b> FnMut(
        &'a mut Learner<'b>,
        usize,
        u32,
        f64,
        f64,
        usize,
        bool,
    ) -> Result<(), LearnError>
    + 'f;

/// What one executed choice produced.
struct Outcome {
    next: usize,
    reward: f64,
    discount: f64,
    steps: u64,
}

struct Learner<'a> {
    sim: &'a dyn Stepper,
    ir: &'a KernelIr,
    opts: &'a LearnOptions,
    prims: usize,
    k: usize,
    sense: f64,
    q: Vec<f64>,
    visits: Vec<u32>,
    /// Allowed choices of state `s`: `allowed[allowed_start[s]..allowed_start[s + 1]]`.
    allowed: Vec<u32>,
    allowed_start: Vec<usize>,
    terminal: Vec<Option<f64>>,
    rng: Xoshiro256PlusPlus,
    /// TD(0)'s learned values `V` (unused by the Q-learners). Under TD(0) control it also
    /// holds the terminal value of every target and the infeasible value of every state where
    /// nothing is allowed, so that the lookahead reads every successor from it.
    v: Vec<f64>,
    /// TD(0) control's one-step lookahead through the model.
    look: Lookahead<'a>,
    /// TD(0) control: the greedy choice at the state of the last decision and its `Q`.
    greedy_at: (u32, f64),
    /// Per behavior, whether it is Markov: whether it ends, and which step it takes, by the
    /// state and the last step alone (its `until` reads neither `steps` nor `time`, and its
    /// law does not follow `time`). Only those learn from steps that other choices took
    /// (intra-option learning): whether another behavior would have ended after such a step
    /// depends on how long it would have been running, which the step does not tell.
    markov: Vec<bool>,
}

impl Learner<'_> {
    fn allowed(&self, s: usize) -> &[u32] {
        &self.allowed[self.allowed_start[s]..self.allowed_start[s + 1]]
    }

    fn is_allowed(&self, s: usize, c: u32) -> bool {
        self.allowed(s).contains(&c)
    }

    fn value(&self, s: usize) -> f64 {
        if let Some(t) = self.terminal[s] {
            return t;
        }
        match self.greedy(s) {
            NO_CHOICE => 0.0,
            c => self.q[s * self.k + c as usize],
        }
    }

    /// The best allowed choice (the lowest index among equals).
    fn greedy(&self, s: usize) -> u32 {
        let row = &self.q[s * self.k..(s + 1) * self.k];
        let allowed = self.allowed(s);
        let Some((&first, rest)) = allowed.split_first() else {
            return NO_CHOICE;
        };
        let mut best = first;
        let mut best_v = self.sense * row[first as usize];
        // Written as selects: the comparisons depend on learned values and would mispredict.
        for &c in rest {
            let v = self.sense * row[c as usize];
            let better = v > best_v;
            best = if better { c } else { best };
            best_v = if better { v } else { best_v };
        }
        best
    }

    fn choose(&mut self, s: usize, epsilon: f64) -> u32 {
        let g = self.greedy(s);
        self.choose_given(s, epsilon, g)
    }

    /// Epsilon-greedy, with the greedy choice `g` of `s` already known.
    fn choose_given(&mut self, s: usize, epsilon: f64, g: u32) -> u32 {
        let n = self.allowed_start[s + 1] - self.allowed_start[s];
        if n == 0 {
            return NO_CHOICE;
        }
        if self.rng.random::<f64>() < epsilon {
            let i = self.rng.random_range(0..n);
            self.allowed[self.allowed_start[s] + i]
        } else {
            g
        }
    }

    /// One sampled primitive step: (next, reward, discount, blocked).
    fn step(&mut self, s: usize, c: u32) -> Result<Option<(usize, f64, f64, bool)>, ModelError> {
        let u: f64 = self.rng.random();
        self.sim.sample(s, c, u)
    }

    /// Whether behavior `b` ends at `t` after step `a` (whose branch was `blocked` or not),
    /// `steps` steps in.
    fn behavior_ends(
        &self,
        b: usize,
        a: u32,
        t: usize,
        blocked: bool,
        steps: u64,
    ) -> Result<bool, ModelError> {
        if self.terminal[t].is_some() {
            return Ok(true);
        }
        let (mode, _) = self.ir.layout.decode(t as u64);
        if self.ir.behaviors[b].steps[mode].is_empty() {
            return Ok(true);
        }
        let jumped = self.ir.choice(a as usize).is_some_and(|c| c.jumped);
        self.sim
            .until(self.ir, b, t, LastStep { blocked, jumped }, steps)
    }

    /// One sampled step of behavior `b` at `s`, `k` steps into its run: the first of its
    /// step choices allowed there.
    fn behavior_step(
        &mut self,
        b: usize,
        s: usize,
        k: u64,
    ) -> Result<Option<(u32, crate::behavior::Sample)>, ModelError> {
        let (mode, _) = self.ir.layout.decode(s as u64);
        let u: f64 = self.rng.random();
        for &a in self.ir.behaviors[b].steps_at(mode, k) {
            if let Some(step) = self.sim.sample(s, a as u32, u)? {
                return Ok(Some((a as u32, step)));
            }
        }
        Ok(None)
    }

    /// Executes choice `c` from `s`; `each_step` sees every primitive step (for intra-option
    /// updates): (from, primitive action, reward, discount, to, blocked).
    fn execute(
        &mut self,
        s: usize,
        c: u32,
        each_step: &mut OnStep<'_>,
    ) -> Result<Outcome, LearnError> {
        if (c as usize) < self.prims {
            let (t, r, d, blocked) = self.step(s, c)?.ok_or_else(|| {
                LearnError::Setup(format!(
                    "choice {c} is not allowed at {}",
                    self.ir.layout.state_name(s as u64)
                ))
            })?;
            each_step(self, s, c, r, d, t, blocked)?;
            return Ok(Outcome {
                next: t,
                reward: r,
                discount: d,
                steps: 1,
            });
        }
        let b = c as usize - self.prims;
        let (mut at, mut reward, mut discount, mut steps) = (s, 0.0, 1.0, 0u64);
        while let Some((a, (t, r, d, blocked))) = self.behavior_step(b, at, steps)? {
            each_step(self, at, a, r, d, t, blocked)?;
            reward += discount * r;
            discount *= d;
            steps += 1;
            at = t;
            if self.behavior_ends(b, a, t, blocked, steps)? {
                break;
            }
            if steps >= self.opts.behavior_max_steps {
                return Err(LearnError::Model(ModelError {
                    state: s,
                    choice: Some(c),
                    message: format!(
                        "behavior `{}` started at {} has not ended after {steps} steps (max_steps)",
                        self.ir.behaviors[b].name,
                        self.ir.layout.state_name(s as u64)
                    ),
                    source: None,
                }));
            }
        }
        Ok(Outcome {
            next: at,
            reward,
            discount,
            steps,
        })
    }

    fn rate(&mut self, s: usize, c: u32) -> f64 {
        if self.opts.alpha_decay == 0.0 {
            return self.opts.alpha;
        }
        let i = s * self.k + c as usize;
        let n = self.visits[i];
        self.visits[i] = n.saturating_add(1);
        self.opts.alpha / (1.0 + self.opts.alpha_decay * f64::from(n))
    }

    fn update(&mut self, s: usize, c: u32, target: f64, episode: u64) -> Result<(), LearnError> {
        let a = self.rate(s, c);
        let i = s * self.k + c as usize;
        self.q[i] += a * (target - self.q[i]);
        if self.q[i].is_nan() || self.q[i].abs() >= LEARN_LIMIT {
            return Err(LearnError::Diverged(format!(
                "learning diverged in episode {episode}: the value of `{}` at {} reached {}; lower --alpha (or give it a decaying schedule with --alpha-decay)",
                self.choice_name(c),
                self.ir.layout.state_name(s as u64),
                hybridc_ir::num::scientific(self.q[i])
            )));
        }
        Ok(())
    }

    fn choice_name(&self, c: u32) -> String {
        if (c as usize) < self.prims {
            self.sim.choice_name(c)
        } else {
            self.ir.behaviors[c as usize - self.prims].name.clone()
        }
    }
}

/// Runs a learning experiment. `reference` holds the planner's values for the same choice
/// set; `policy` the planner's policy (evaluated by TD(0)).
pub fn learn(
    sim: &dyn Stepper,
    ir: &KernelIr,
    starts: &[usize],
    reference: &[f64],
    policy: &[u32],
    opts: &LearnOptions,
) -> Result<Learned, LearnError> {
    learn_against(sim, ir, starts, reference, None, policy, opts)
}

/// [`learn`], measuring each episode's values also against `optimal` (the optimal values
/// of the same state space, the primitive actions' planned solution; one per state), with
/// the same relative errors over the existing non-target states whose optimal value is
/// finite: the records' `rms_vs_optimal` and `max_vs_optimal`.
pub fn learn_against(
    sim: &dyn Stepper,
    ir: &KernelIr,
    starts: &[usize],
    reference: &[f64],
    optimal: Option<&[f64]>,
    policy: &[u32],
    opts: &LearnOptions,
) -> Result<Learned, LearnError> {
    check_setup(ir, starts, opts)?;
    if optimal.is_some_and(|o| o.len() != sim.num_states()) {
        return Err(LearnError::Setup(
            "the optimal values are not over the learner's states".into(),
        ));
    }
    let mut l = Learner::new(sim, ir, opts)?;
    let every = opts.episodes.div_ceil(MAX_CURVE_POINTS).max(1);
    let mut curve = Vec::with_capacity(opts.episodes.min(MAX_CURVE_POINTS + 1) as usize);
    let mut first_within_1pct = None;
    let mut total_steps = 0u64;
    for episode in 1..=opts.episodes {
        let (ret, steps) = l.episode(episode, starts, policy)?;
        total_steps += steps;
        if let Some(EpisodeProgress(cb)) = &opts.progress {
            cb(episode, opts.episodes);
        }
        let (rms_error, max_error) = if opts.record_errors {
            l.curve_errors(reference)
        } else {
            (f64::NAN, f64::NAN)
        };
        let (rms_vs_optimal, max_vs_optimal) = match optimal {
            Some(o) if opts.record_errors => l.curve_errors(o),
            _ => (f64::NAN, f64::NAN),
        };
        let record = EpisodeRecord {
            episode,
            rms_error,
            max_error,
            rms_vs_optimal,
            max_vs_optimal,
            ret,
            steps,
        };
        if first_within_1pct.is_none() && rms_error <= 0.01 {
            first_within_1pct = Some(record);
        }
        if episode % every == 0 || episode == opts.episodes {
            curve.push(record);
        }
    }
    Ok(Learned {
        values: l.learned_values(),
        policy: l.learned_policy(policy)?,
        curve,
        first_within_1pct,
        steps: total_steps,
    })
}

/// Refuses an algorithm that does not fit the choice set, a model without start states and
/// options out of range.
fn check_setup(ir: &KernelIr, starts: &[usize], opts: &LearnOptions) -> Result<(), LearnError> {
    let with_behaviors = !ir.behaviors.is_empty();
    match opts.algorithm {
        Algorithm::SmdpQ | Algorithm::IntraOption if !with_behaviors => {
            return Err(LearnError::Setup(format!(
                "`{}` learns over behaviors, but the choice set has none: use --use behaviors or --use all (with a model that declares behaviors)",
                opts.algorithm.name()
            )));
        }
        _ => {}
    }
    if starts.is_empty() {
        return Err(LearnError::Setup(
            "the model has no start state to begin episodes from".into(),
        ));
    }
    if !(opts.alpha > 0.0 && opts.alpha.is_finite() && (0.0..=1.0).contains(&opts.epsilon)) {
        return Err(LearnError::Setup(
            "alpha must be a positive number and epsilon in [0, 1]".into(),
        ));
    }
    Ok(())
}

/// Every state's terminal value and allowed choices (see [`allowed_choices`]).
struct ChoiceSets {
    /// The terminal value of every state (`None` off the targets).
    terminal: Vec<Option<f64>>,
    /// Allowed choices of state `s`: `allowed[allowed_start[s]..allowed_start[s + 1]]`.
    allowed: Vec<u32>,
    allowed_start: Vec<usize>,
}

/// Every state's terminal value and allowed choices: none at a target; else the primitive
/// choices (`prims` of them) whose successors exist, then the behaviors whose guard holds
/// and whose first step is allowed, where the state exists.
fn allowed_choices(
    sim: &dyn Stepper,
    ir: &KernelIr,
    prims: usize,
) -> Result<ChoiceSets, ModelError> {
    let mut buf = Vec::new();
    let mut allowed = Vec::new();
    let mut allowed_start = vec![0usize];
    let mut terminal = vec![None; sim.num_states()];
    for (s, term) in terminal.iter_mut().enumerate() {
        *term = sim.terminal(s);
        if term.is_some() {
            allowed_start.push(allowed.len());
            continue;
        }
        for c in 0..prims as u32 {
            if sim.successors_blocked(s, c, &mut buf)?.is_some() {
                allowed.push(c);
            }
        }
        let (mode, vars) = ir.layout.decode(s as u64);
        let exists = matches!(
            eval_in(&ir.modes[mode].exists, &vars, None),
            Ok(Value::Bool(true))
        );
        for (i, b) in ir.behaviors.iter().enumerate() {
            let guard = matches!(eval_in(&b.guard, &vars, None), Ok(Value::Bool(true)));
            if exists && guard && behavior_step(sim, ir, i, s, &mut buf)?.is_some() {
                allowed.push((prims + i) as u32);
            }
        }
        allowed_start.push(allowed.len());
    }
    Ok(ChoiceSets {
        terminal,
        allowed,
        allowed_start,
    })
}

impl<'a> Learner<'a> {
    /// A learner at the start: every value 0, the allowed choices found, the sampler seeded.
    fn new(
        sim: &'a dyn Stepper,
        ir: &'a KernelIr,
        opts: &'a LearnOptions,
    ) -> Result<Learner<'a>, LearnError> {
        let n = sim.num_states();
        let prims = if ir.primitives { sim.num_choices() } else { 0 };
        let k = prims + ir.behaviors.len();
        let ChoiceSets {
            terminal,
            allowed,
            allowed_start,
        } = allowed_choices(sim, ir, prims)?;
        let sense = if sim.objective() == Objective::Maximize {
            1.0
        } else {
            -1.0
        };
        let v = if opts.algorithm == Algorithm::Td0Control {
            (0..n)
                .map(|s| match terminal[s] {
                    Some(t) => t,
                    None if allowed_start[s] == allowed_start[s + 1] => {
                        sim.objective().infeasible()
                    }
                    None => 0.0,
                })
                .collect()
        } else {
            vec![0.0; n]
        };
        Ok(Learner {
            sim,
            ir,
            opts,
            prims,
            k,
            sense,
            q: vec![0.0; n * k],
            visits: vec![0; n * k],
            allowed,
            allowed_start,
            terminal,
            rng: Xoshiro256PlusPlus::seed_from_u64(opts.seed),
            markov: ir
                .behaviors
                .iter()
                .map(|b| b.schedule.is_empty() && !reads_the_run(&b.until))
                .collect(),
            v,
            look: Lookahead::new(sim, ir, prims, opts.behavior_max_steps),
            greedy_at: (NO_CHOICE, 0.0),
        })
    }
}

impl Learner<'_> {
    /// Runs episode `episode` (from 1) from a sampled start: (its discounted return, terminal
    /// term included, and its primitive steps).
    fn episode(
        &mut self,
        episode: u64,
        starts: &[usize],
        policy: &[u32],
    ) -> Result<(f64, u64), LearnError> {
        let opts = self.opts;
        let epsilon = opts.epsilon / (1.0 + opts.epsilon_decay * (episode - 1) as f64);
        let mut s = starts[self.rng.random_range(0..starts.len())];
        let (mut ret, mut disc, mut steps) = (0.0, 1.0, 0u64);
        let mut c = match opts.algorithm {
            Algorithm::Td0 => policy[s],
            Algorithm::Td0Control => self.choose_through_model(s, epsilon)?,
            _ => self.choose(s, epsilon),
        };
        while self.terminal[s].is_none() && steps < opts.max_steps && c != NO_CHOICE {
            let intra = opts.algorithm == Algorithm::IntraOption;
            let mut on_step = |l: &mut Learner,
                               from: usize,
                               a: u32,
                               r: f64,
                               d: f64,
                               to: usize,
                               blocked: bool|
             -> Result<(), LearnError> {
                if !intra {
                    return Ok(());
                }
                l.intra_option_step(episode, from, a, r, d, to, blocked)
            };
            let out = self.execute(s, c, &mut on_step)?;
            ret += disc * out.reward;
            disc *= out.discount;
            steps += out.steps;
            let next_c = self.learn_from(episode, epsilon, s, c, &out, policy)?;
            s = out.next;
            c = next_c;
        }
        if let Some(term) = self.terminal[s] {
            ret += disc * term;
        }
        Ok((ret, steps))
    }

    /// The intra-option updates of one primitive step (from, primitive action `a`, reward,
    /// discount, to, blocked): every behavior that would have taken the same step learns from
    /// it (a `repeat` of the action taken; a `hold` behavior's steps are its own), and so does
    /// the action itself.
    #[allow(clippy::too_many_arguments)]
    fn intra_option_step(
        &mut self,
        episode: u64,
        from: usize,
        a: u32,
        r: f64,
        d: f64,
        to: usize,
        blocked: bool,
    ) -> Result<(), LearnError> {
        let (mode, _) = self.ir.layout.decode(from as u64);
        for b in 0..self.ir.behaviors.len() {
            let o = (self.prims + b) as u32;
            if !self.markov[b]
                || !self.ir.behaviors[b].steps[mode].contains(&(a as usize))
                || !self.is_allowed(from, o)
            {
                continue;
            }
            let ends = self.behavior_ends(b, a, to, blocked, 1)?;
            let cont = if ends || !self.is_allowed(to, o) {
                self.value(to)
            } else {
                self.q[to * self.k + o as usize]
            };
            self.update(from, o, r + d * cont, episode)?;
        }
        if (a as usize) < self.prims && self.is_allowed(from, a) {
            let target = r + d * self.value(to);
            self.update(from, a, target, episode)?;
        }
        Ok(())
    }

    /// The algorithm's update after choice `c` at `s` produced `out`, and the next choice
    /// (NO_CHOICE at a target).
    fn learn_from(
        &mut self,
        episode: u64,
        epsilon: f64,
        s: usize,
        c: u32,
        out: &Outcome,
        policy: &[u32],
    ) -> Result<u32, LearnError> {
        let t = out.next;
        Ok(match self.opts.algorithm {
            Algorithm::Td0 => {
                self.td0_update(episode, s, out)?;
                if self.terminal[t].is_some() {
                    NO_CHOICE
                } else {
                    policy[t]
                }
            }
            Algorithm::Td0Control => {
                self.td_control_update(episode, s, c, out)?;
                if self.terminal[t].is_some() {
                    NO_CHOICE
                } else {
                    self.choose_through_model(t, epsilon)?
                }
            }
            Algorithm::Sarsa => {
                let next = if self.terminal[t].is_some() {
                    NO_CHOICE
                } else {
                    self.choose(t, epsilon)
                };
                let q_next = match (self.terminal[t], next) {
                    (Some(term), _) => term,
                    (None, NO_CHOICE) => 0.0,
                    (None, a) => self.q[t * self.k + a as usize],
                };
                self.update(s, c, out.reward + out.discount * q_next, episode)?;
                next
            }
            // A behavior that is not Markov learned nothing step by step: it learns from its
            // whole run, as `smdp_q` does.
            Algorithm::IntraOption
                if (c as usize) >= self.prims && !self.markov[c as usize - self.prims] =>
            {
                self.q_learning_update(episode, epsilon, s, c, out)?
            }
            Algorithm::IntraOption => {
                if self.terminal[t].is_some() {
                    NO_CHOICE
                } else {
                    self.choose(t, epsilon)
                }
            }
            Algorithm::QLearning | Algorithm::SmdpQ => {
                self.q_learning_update(episode, epsilon, s, c, out)?
            }
        })
    }

    /// TD(0): moves `V(s)` towards the outcome's reward plus the discounted value where it
    /// ends.
    fn td0_update(&mut self, episode: u64, s: usize, out: &Outcome) -> Result<(), LearnError> {
        let t = out.next;
        let target = out.reward + out.discount * self.terminal[t].unwrap_or(self.v[t]);
        self.move_value(episode, s, target)
    }

    /// Moves `V(s)` towards `target` by the step size of `s`; an error where it leaves the
    /// finite range.
    fn move_value(&mut self, episode: u64, s: usize, target: f64) -> Result<(), LearnError> {
        let a = self.rate(s, 0);
        self.v[s] += a * (target - self.v[s]);
        if self.v[s].is_nan() || self.v[s].abs() >= LEARN_LIMIT {
            return Err(LearnError::Diverged(format!(
                "learning diverged in episode {episode}: the value at {} reached {}; lower --alpha",
                self.ir.layout.state_name(s as u64),
                hybridc_ir::num::scientific(self.v[s])
            )));
        }
        Ok(())
    }

    /// The greedy choice at `s` through the model's one-step lookahead under the current
    /// `V` (the lowest index among equals) and its `Q`; `(NO_CHOICE, infeasible)` where
    /// nothing is allowed.
    fn greedy_through_model(&mut self, s: usize) -> Result<(u32, f64), LearnError> {
        let mut best = (NO_CHOICE, self.sim.objective().infeasible());
        for i in self.allowed_start[s]..self.allowed_start[s + 1] {
            let c = self.allowed[i];
            let q = self.look.q(s, c, &self.v)?;
            if best.0 == NO_CHOICE || self.sense * q > self.sense * best.1 {
                best = (c, q);
            }
        }
        Ok(best)
    }

    /// TD(0) control's epsilon-greedy choice at `s`, the greedy one found through the model
    /// (and kept for the update that follows the choice).
    fn choose_through_model(&mut self, s: usize, epsilon: f64) -> Result<u32, LearnError> {
        self.greedy_at = self.greedy_through_model(s)?;
        Ok(self.choose_given(s, epsilon, self.greedy_at.0))
    }

    /// TD(0) control's update after choice `c` at `s` produced `out`: after the greedy
    /// choice, `V(s)` moves towards `reward + discount * V(next)`; an exploratory choice
    /// learns nothing. Where every choice's lookahead is infeasible (each reaches only states
    /// where nothing is allowed, or such states), `V(s)` is that infeasible value, exactly;
    /// a sampled successor that is infeasible (an interpolation corner the lookahead drops)
    /// gives no target.
    fn td_control_update(
        &mut self,
        episode: u64,
        s: usize,
        c: u32,
        out: &Outcome,
    ) -> Result<(), LearnError> {
        let (greedy, best) = self.greedy_at;
        if !best.is_finite() {
            self.v[s] = best;
            return Ok(());
        }
        let target = out.reward + out.discount * self.v[out.next];
        if c != greedy || !target.is_finite() {
            return Ok(());
        }
        self.move_value(episode, s, target)
    }

    /// Q-learning (SMDP Q-learning over behaviors): moves `Q(s, c)` towards the outcome's
    /// reward plus the discounted greedy value where it ends; returns the next choice.
    fn q_learning_update(
        &mut self,
        episode: u64,
        epsilon: f64,
        s: usize,
        c: u32,
        out: &Outcome,
    ) -> Result<u32, LearnError> {
        let t = out.next;
        // The greedy choice at `t` serves both the target and the next choice (recomputed
        // only when the update touched `t` itself).
        let (v_t, g) = match self.terminal[t] {
            Some(term) => (term, NO_CHOICE),
            None => match self.greedy(t) {
                NO_CHOICE => (0.0, NO_CHOICE),
                g => (self.q[t * self.k + g as usize], g),
            },
        };
        self.update(s, c, out.reward + out.discount * v_t, episode)?;
        Ok(if self.terminal[t].is_some() {
            NO_CHOICE
        } else {
            let g = if s == t { self.greedy(t) } else { g };
            self.choose_given(t, epsilon, g)
        })
    }

    /// The learned value of `s`: `V(s)` under TD(0), else `best_c Q(s, c)`; the terminal
    /// value at a target.
    fn learned(&self, s: usize) -> f64 {
        match self.opts.algorithm {
            Algorithm::Td0 | Algorithm::Td0Control => self.terminal[s].unwrap_or(self.v[s]),
            _ => self.value(s),
        }
    }

    /// The errors of the learning curve: (root-mean-square, largest) relative error against
    /// the planned values `reference`, over the existing non-target states whose planned
    /// value is finite.
    fn curve_errors(&self, reference: &[f64]) -> (f64, f64) {
        let (mut sum, mut count, mut max) = (0.0, 0usize, 0.0f64);
        for (s, &planned) in reference.iter().enumerate() {
            if self.terminal[s].is_some() || self.allowed(s).is_empty() || !planned.is_finite() {
                continue;
            }
            let e = (self.learned(s) - planned).abs() / planned.abs().max(1.0);
            sum += e * e;
            count += 1;
            max = max.max(e);
        }
        let rms = if count == 0 {
            0.0
        } else {
            (sum / count as f64).sqrt()
        };
        (rms, max)
    }

    /// The learned value of every state (infeasible where nothing is allowed, except under
    /// TD(0)).
    fn learned_values(&self) -> Vec<f64> {
        (0..self.terminal.len())
            .map(|s| match (self.terminal[s], self.opts.algorithm) {
                (Some(t), _) => t,
                (None, Algorithm::Td0 | Algorithm::Td0Control) => self.v[s],
                (None, _) if self.allowed(s).is_empty() => self.sim.objective().infeasible(),
                (None, _) => self.value(s),
            })
            .collect()
    }

    /// The greedy choice of every state (the evaluated `policy` under TD(0); under TD(0)
    /// control the greedy choice through the model's lookahead under the learned `V`).
    fn learned_policy(&mut self, policy: &[u32]) -> Result<Vec<u32>, LearnError> {
        (0..self.terminal.len())
            .map(|s| {
                Ok(match (self.terminal[s], self.opts.algorithm) {
                    (Some(_), _) => NO_CHOICE,
                    (None, Algorithm::Td0) => policy[s],
                    (None, Algorithm::Td0Control) => match self.greedy_through_model(s)? {
                        (c, q) if q.is_finite() => c,
                        _ => NO_CHOICE,
                    },
                    (None, _) => self.greedy(s),
                })
            })
            .collect()
    }
}

/// Whether a behavior's `until` reads how long its run has gone on (`steps`, `time`).
fn reads_the_run(e: &hybridc_ir::expr::GExpr) -> bool {
    use hybridc_ir::expr::GExprKind;
    matches!(e.kind, GExprKind::Steps | GExprKind::Time)
        || e.kind.children().into_iter().any(|c| reads_the_run(c))
}
