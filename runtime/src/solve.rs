//! Solver options, results, errors and the [`solve`] entry point.
//!
//! Input: a [`Model`] and [`SolveOptions`]. Output: a [`Solution`] or a [`SolveError`].
//!
//! # Semantics
//!
//! The value of a non-target state is the optimal expected sum of (discounted) step costs
//! until a target is reached, plus the (discounted) terminal value of that target; the best is
//! the minimum under [`Objective::Minimize`] and the maximum under [`Objective::Maximize`].
//! A step with discount `b < 1` is treated as leaving the system with probability `1 - b`, so
//! a state has a finite value only if some policy reaches a target or leaves with probability
//! 1 ("feasible"); other states get [`Objective::infeasible`] and [`NO_CHOICE`](crate::NO_CHOICE).
//!
//! # Methods
//!
//! - [`Method::ValueIteration`]: sweeps of [`Model::update_block`], Gauss-Seidel (default) or
//!   Jacobi, see [`Sweep`]. Starts from 0 at non-targets and the terminal value at targets.
//!   When some step is undiscounted, a qualitative pre-pass first computes the feasible states
//!   (the "Prob1E" fixpoint over the successor graph); infeasible states start at and are held
//!   at the infeasible value, and do not count in the residual. Where at most four sweeps
//!   over the states (forward, backward) show that every state reaches a target, every state
//!   is feasible and no graph is built (`graph::every_state_reaches`). When every step is discounted
//!   the pre-pass is skipped (values of dead ends become infinite through the sweeps).
//! - [`Method::PolicyIteration`]: value iteration to the coarse residual
//!   `max(tolerance, min(sqrt(tolerance), 1e-4))` gives a first greedy policy,
//!   whose improper states (those that never reach a target) take the "attractor" choice of the
//!   pre-pass; then the policy is evaluated (a dense LU solve of `(I - bP) v = g` when at most
//!   [`SolveOptions::exact_threshold`] states are unknown, else Gauss-Seidel to
//!   `tolerance / 10`) and improved greedily until it is stable. An improvement that keeps the
//!   old choice unless another is better by more than `1e-12` relative (by `tolerance` when the
//!   evaluation is iterative) makes it terminate.
//! - [`Method::IntervalIteration`]: a lower bound `L` and an upper bound `U` that are proven
//!   sub- and super-solutions (`T L >= L`, `T U <= U`) are swept until the largest relative gap
//!   `(U - L) / max(|U|, 1)` is at most the tolerance; the value is `(L + U) / 2`. See the
//!   `interval` module docs for how the bounds are built.
//! - [`Method::LinearProgram`]: after the same pre-pass as policy iteration, the Bellman
//!   equation over the feasible non-target states as one linear program (maximize the sum
//!   of the values subject to `V <= T_c V` for every allowed choice when minimizing, the
//!   mirror when maximizing), solved by a simplex (microlp); the policy is one Bellman step from
//!   its values. Models above [`crate::linear_program::MAX_LP_ENTRIES`] (state, choice,
//!   successor) entries are refused. See the [`crate::linear_program`] docs.
//! - [`Method::FastMarching`]: for minimization with non-negative step costs only (a model
//!   that maximizes or has a negative cost is [`SolveError::Unsupported`]). After the
//!   pre-pass, states are accepted in value order from a binary heap (Dijkstra's order, exact
//!   on deterministic models), an accepted state whose value still moves is re-opened once, and
//!   Gauss-Seidel sweeps in acceptance order finish under value iteration's stopping rule.
//!   `iterations` counts those sweeps. See [`crate::fast_marching`].
//!
//! # Sweeps and determinism
//!
//! States are cut into fixed blocks of [`SolveOptions::block_size`] states (by default
//! [`auto_block_size`]: sixteen blocks, at least [`MIN_BLOCK`] states each, so that few
//! block boundaries slow down the propagation of values; rounded up to whole rows of
//! [`Model::row_len`] where a row fits). A sweep copies the
//! values into a snapshot, then updates all blocks in parallel on a local rayon pool of
//! [`SolveOptions::threads`] threads; a block reads other blocks from the snapshot and (under
//! Gauss-Seidel) its own states from the values it is updating. Sweep `k` (from 0) runs through
//! each block forward when `k` is even and backward when it is odd (symmetric Gauss-Seidel);
//! where the blocks are whole rows of more than one state, sweeps cycle through four orders
//! instead (forward, backward, rows forward with each row backward, rows backward with each
//! row forward: the orders of a fast-sweeping method on a 2-D grid, which propagate values
//! along characteristics in every quadrant). Value iteration then aims the orders at its
//! greedy policy's flow, keeping to one direction along an axis where the flow does
//! (`order.rs`).
//! Since nothing depends on which thread runs a block, results are bit-identical for every
//! thread count.
//!
//! # Convergence and divergence
//!
//! The residual of a sweep is the largest relative change `|new - old| / max(|new|, 1)` over
//! the feasible states. Iteration stops when it is at most [`SolveOptions::tolerance`] after at
//! least one sweep; reaching [`SolveOptions::max_iterations`] first gives
//! [`SolveError::NotConverged`], which carries the last iterate. A finite value beyond
//! [`VALUE_LIMIT`] in magnitude, or an infinite value of the wrong sign (`-inf` when
//! minimizing), is [`SolveError::Diverged`]. When some step is undiscounted, value iteration
//! also checks its final greedy policy: a state that never reaches a target under it and
//! whose value still moved in the improving direction in the last sweep reveals a loop whose
//! repetition improves the value without bound, which is also [`SolveError::Diverged`]. (A loop
//! of cost exactly 0 is not detected: value iteration then returns the least fixed point.)

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use crate::model::{Model, ModelError, Objective};

/// Largest magnitude a finite value may reach before the solve is declared divergent.
pub const VALUE_LIMIT: f64 = 1e15;

/// The solution method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// Value iteration with [`SolveOptions::sweep`] sweeps.
    #[default]
    ValueIteration,
    /// Policy iteration with exact (dense) or iterative evaluation.
    PolicyIteration,
    /// Interval iteration: certified lower and upper bounds.
    IntervalIteration,
    /// The Bellman equation as one linear program (microlp's simplex), for models of at most
    /// [`crate::linear_program::MAX_LP_ENTRIES`] entries.
    LinearProgram,
    /// Fast marching: label setting in value order, then Gauss-Seidel sweeps in that order
    /// (minimization with non-negative costs only; see [`crate::fast_marching`]).
    FastMarching,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::ValueIteration => "value iteration",
            Method::PolicyIteration => "policy iteration",
            Method::IntervalIteration => "interval iteration",
            Method::LinearProgram => "linear program",
            Method::FastMarching => "fast marching",
        })
    }
}

/// How a value-iteration sweep reads the states of its own block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sweep {
    /// In place: a state of the block sees the already updated states of its block.
    #[default]
    GaussSeidel,
    /// Every state reads the values of the previous sweep.
    Jacobi,
}

/// What the solver is doing when it reports [`Progress`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Value-iteration sweeps.
    ValueIteration,
    /// Value-iteration sweeps that produce the first policy of policy or interval iteration.
    WarmStart,
    /// Gauss-Seidel sweeps that evaluate a fixed policy.
    PolicyEvaluation,
    /// One policy-improvement step of policy iteration (`iteration` counts them).
    PolicyImprovement,
    /// Interval-iteration sweeps (`residual` is the relative gap between the bounds).
    IntervalIteration,
    /// Sweeps of the stay-probability model that decide the state-constrained feasible set
    /// of a model with interpolated choices (`crate::feasible`), before the solve proper.
    FeasibleSet,
    /// The Gauss-Seidel sweeps, in acceptance order, that finish fast marching.
    FastMarching,
}

/// One progress report: sent after every sweep or improvement step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// What is being iterated.
    pub phase: Phase,
    /// Sweeps (or improvement steps) done in this phase, from 1.
    pub iteration: u64,
    /// The residual (or gap) after this iteration.
    pub residual: f64,
    /// The tolerance the residual is compared with.
    pub tolerance: f64,
}

/// A progress callback; it is called on the thread that called [`solve`].
pub type ProgressCallback = Arc<dyn Fn(&Progress) + Send + Sync>;

/// Options of [`solve`]; [`SolveOptions::default`] gives sensible values.
#[derive(Clone)]
pub struct SolveOptions {
    /// The solution method (default value iteration).
    pub method: Method,
    /// Gauss-Seidel (default) or Jacobi sweeps.
    pub sweep: Sweep,
    /// Stop when the residual (or interval gap) is at most this (default `1e-9`; must be > 0).
    pub tolerance: f64,
    /// Most sweeps (value and interval iteration) or improvement steps (policy iteration;
    /// each iterative evaluation gets as many sweeps) before giving up (default 100000).
    pub max_iterations: u64,
    /// Worker threads; 0 means all cores (default 0), at most [`MAX_THREADS`]. Results do not
    /// depend on it.
    pub threads: usize,
    /// States per block; 0 (the default) chooses [`auto_block_size`]. Results depend on it,
    /// not on the thread count.
    pub block_size: usize,
    /// Policy iteration evaluates exactly with a dense LU solve when at most this many states
    /// are unknown (default 2000), else iteratively.
    pub exact_threshold: usize,
    /// Called after each sweep or improvement step.
    pub progress: Option<ProgressCallback>,
    /// When set (to `true`, from another thread, e.g. on Ctrl-C), every iteration stops
    /// after its current sweep, as if it had reached [`SolveOptions::max_iterations`]: the
    /// solve then returns [`SolveError::NotConverged`] with its last iterate.
    pub stop: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            method: Method::ValueIteration,
            sweep: Sweep::GaussSeidel,
            tolerance: 1e-9,
            max_iterations: 100_000,
            threads: 0,
            block_size: 0,
            exact_threshold: 2000,
            progress: None,
            stop: None,
        }
    }
}

impl fmt::Debug for SolveOptions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SolveOptions")
            .field("method", &self.method)
            .field("sweep", &self.sweep)
            .field("tolerance", &self.tolerance)
            .field("max_iterations", &self.max_iterations)
            .field("threads", &self.threads)
            .field("block_size", &self.block_size)
            .field("exact_threshold", &self.exact_threshold)
            .field("progress", &self.progress.as_ref().map(|_| "callback"))
            .field(
                "stop",
                &self.stop.as_ref().map(|s| s.load(Ordering::Relaxed)),
            )
            .finish()
    }
}

/// The result of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// The method that produced it.
    pub method: Method,
    /// Value of every state (`(lower + upper) / 2` for interval iteration).
    pub values: Vec<f64>,
    /// Best choice of every state; [`crate::NO_CHOICE`] at targets and at states whose value
    /// is infeasible (infinite).
    pub policy: Vec<u32>,
    /// Certified lower bounds (interval iteration only).
    pub lower: Option<Vec<f64>>,
    /// Certified upper bounds (interval iteration only).
    pub upper: Option<Vec<f64>>,
    /// Sweeps (value and interval iteration), improvement steps (policy iteration) or
    /// simplex pivots (linear program).
    pub iterations: u64,
    /// Every sweep run, warm-start and evaluation sweeps included.
    pub sweeps: u64,
    /// The final residual: the last sweep's relative change (value iteration), the relative
    /// Bellman residual of the final values (policy iteration and the linear program), or
    /// the relative gap between the bounds (interval iteration).
    pub residual: f64,
    /// A proven bound `e` on the relative error of [`Solution::values`] against the exact
    /// solution of the model: `|V(s) - V*(s)| <= e * max(|V(s)|, 1)` at every state (see
    /// [`crate::error_bound`]); `None` where none was proven (the values then only have a
    /// small last residual).
    pub error_bound: Option<f64>,
    /// Whether the residual reached the tolerance (always true in an `Ok` result).
    pub converged: bool,
    /// Number of states whose value is infeasible because of the qualitative pre-pass.
    pub infeasible_states: usize,
}

/// Why a solve failed. `Display` gives a complete user-level message.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveError {
    /// The model's code failed at run time.
    Model(ModelError),
    /// The model breaks the [`Model`] contract (probabilities, discounts, costs, indices).
    InvalidModel {
        /// The state where it was found.
        state: usize,
        /// The choice, if the problem belongs to one.
        choice: Option<u32>,
        /// The complete message.
        message: String,
    },
    /// An option is out of range.
    InvalidOptions(String),
    /// No step is discounted and there is no target: every value would diverge.
    NoDiscountNoTarget,
    /// No state is a target and no state has an allowed choice: every step leaves the state
    /// box or lands where no state exists (a flow step longer than the box, a `forbid` that
    /// holds everywhere), so nothing can be solved.
    NothingMoves,
    /// Values grow without bound, or a policy never reaches a target.
    Diverged {
        /// A state where it shows.
        state: usize,
        /// The complete message.
        message: String,
    },
    /// The model computed NaN for a state.
    NotANumber {
        /// The state whose value is NaN.
        state: usize,
        /// The complete message.
        message: String,
    },
    /// The iteration limit was reached before the tolerance.
    NotConverged {
        /// What did not converge, e.g. `value iteration` or `policy evaluation`.
        what: String,
        /// Sweeps or improvement steps done.
        iterations: u64,
        /// The residual (or gap) reached.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
        /// The last iterate (with `converged == false`).
        partial: Box<Solution>,
    },
    /// The method cannot handle this model soundly.
    Unsupported(String),
    /// The thread pool could not be built.
    ThreadPool(String),
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolveError::Model(e) => write!(f, "{e}"),
            SolveError::InvalidModel { message, .. } => write!(f, "invalid model: {message}"),
            SolveError::InvalidOptions(m) => write!(f, "invalid solver options: {m}"),
            SolveError::NoDiscountNoTarget => f.write_str(
                "no state is a target and no step is discounted: values diverge (a `target` \
                 whose guard holds at no existing state of the grid counts as none, as does one \
                 that holds only where a `forbid` or an invariant removes the states; add a \
                 target region that holds somewhere, or a discount below 1)",
            ),
            SolveError::NothingMoves => f.write_str(
                "no state is a target and no state has an allowed choice: every step leaves \
                 the state box or lands where no state exists (a flow step longer than the box, \
                 a `forbid` or invariant that holds everywhere), so there is nothing to solve",
            ),
            SolveError::Diverged { message, .. } => write!(f, "the solution diverges: {message}"),
            SolveError::NotANumber { message, .. } => write!(f, "{message}"),
            SolveError::NotConverged {
                what,
                iterations,
                residual,
                tolerance,
                ..
            } if residual <= tolerance => write!(
                f,
                "{what} stopped after {iterations} iterations before its error was proven \
                 within the tolerance {tolerance:.3e}: the residual {residual:.3e} is small, but \
                 where the sweeps shrink the error slowly (a discount close to 1, a chain that \
                 mixes slowly) a small residual leaves a large error (where the iteration \
                 limit stopped it, raise the limit; or use --method policy_iteration)"
            ),
            SolveError::NotConverged {
                what,
                iterations,
                residual,
                tolerance,
                ..
            } => write!(
                f,
                "{what} did not converge: residual {residual:.3e} after {iterations} iterations \
                 is above the tolerance {tolerance:.3e} (raise the iteration limit or the tolerance)"
            ),
            SolveError::Unsupported(m) => write!(f, "{m}"),
            SolveError::ThreadPool(m) => write!(f, "cannot start the solver threads: {m}"),
        }
    }
}

impl std::error::Error for SolveError {}

impl From<ModelError> for SolveError {
    fn from(e: ModelError) -> Self {
        SolveError::Model(e)
    }
}

/// Everything a method needs: the model, the options and the thread pool it runs in.
pub(crate) struct Ctx<'a> {
    pub model: &'a dyn Model,
    pub opts: &'a SolveOptions,
    pub n: usize,
    pub k: usize,
    pub objective: Objective,
    pub block_size: usize,
    /// For a model with interpolated choices, its state-constrained feasible set
    /// ([`crate::feasible`]): the qualitative pre-pass starts from it and always runs.
    pub constraint: Option<Vec<bool>>,
}

impl<'a> Ctx<'a> {
    /// The context of `model` under `opts` with the default block size and no constraint, for
    /// the unit tests of the methods' parts.
    #[cfg(test)]
    pub fn of_model(model: &'a dyn Model, opts: &'a SolveOptions) -> Ctx<'a> {
        Ctx {
            model,
            opts,
            n: model.num_states(),
            k: model.num_choices(),
            objective: model.objective(),
            block_size: auto_block_size(model.num_states()),
            constraint: None,
        }
    }
}

impl Ctx<'_> {
    /// Number of blocks.
    pub fn blocks(&self) -> usize {
        self.n.div_ceil(self.block_size)
    }

    /// Sends one progress report.
    pub fn report(&self, phase: Phase, iteration: u64, residual: f64) {
        if let Some(cb) = &self.opts.progress {
            cb(&Progress {
                phase,
                iteration,
                residual,
                tolerance: self.opts.tolerance,
            });
        }
    }

    /// Whether [`SolveOptions::stop`] asks the iterations to stop.
    pub fn stopped(&self) -> bool {
        self.opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// A state's display name.
    pub fn state(&self, s: usize) -> String {
        self.model.state_name(s)
    }

    /// A choice's display name.
    pub fn choice(&self, c: u32) -> String {
        self.model.choice_name(c)
    }

    /// The successors of `(s, c)` in `buf` as the Bellman equation reads them once the
    /// feasible states are known: for a renormalized choice restricted to the states where
    /// `feasible` holds ([`crate::model::within_feasible`]; `None` when they carry too little
    /// weight), for any other choice as the model gives them.
    pub fn successors_within(
        &self,
        s: usize,
        c: u32,
        buf: &mut Vec<(usize, f64)>,
        feasible: impl Fn(usize) -> bool,
    ) -> Result<Option<crate::model::Step>, ModelError> {
        let Some(step) = self.model.successors(s, c, buf)? else {
            return Ok(None);
        };
        if self.model.renormalized(c) && !crate::model::within_feasible(buf, feasible) {
            return Ok(None);
        }
        Ok(Some(step))
    }
}

/// The smallest block [`auto_block_size`] chooses.
pub const MIN_BLOCK: usize = 4096;

/// The default block size for `n` states: `n` cut into 16 blocks, but at least [`MIN_BLOCK`]
/// states each. It depends on `n` only, never on the thread count.
pub fn auto_block_size(n: usize) -> usize {
    n.div_ceil(16).max(MIN_BLOCK)
}

/// The default block size for `n` states in rows of `row` ([`Model::row_len`]):
/// [`auto_block_size`] rounded up to whole rows, so that sweeps can use the row orders
/// (unchanged when a row is longer than that).
pub fn auto_block_size_rows(n: usize, row: usize) -> usize {
    let b = auto_block_size(n);
    if row > 1 && row <= b {
        b.div_ceil(row) * row
    } else {
        b
    }
}

/// Most worker threads [`SolveOptions::threads`] may ask for: more are refused as invalid
/// options before any thread is started.
pub const MAX_THREADS: usize = 1024;

/// Stack of each solver thread. Work on the pool recurses over the model's expressions (the
/// interpreter's evaluation, the stay-probability kernel compiled on first use), whose depth
/// the front end bounds but which can exceed a default 2 MiB thread stack; the reservation
/// is virtual, so only the pages a deep expression touches are ever committed.
const WORKER_STACK: usize = 256 << 20;

/// Solves `model` with `options`.
///
/// # Errors
///
/// See [`SolveError`]: invalid options or model, model run-time errors, divergence, NaN,
/// non-convergence, and models a method cannot handle soundly.
pub fn solve(model: &dyn Model, options: &SolveOptions) -> Result<Solution, SolveError> {
    if !(options.tolerance > 0.0 && options.tolerance.is_finite()) {
        return Err(SolveError::InvalidOptions(format!(
            "the tolerance must be a positive number, not {}",
            options.tolerance
        )));
    }
    if options.threads > MAX_THREADS {
        return Err(SolveError::InvalidOptions(format!(
            "at most {MAX_THREADS} threads are supported, not {}",
            options.threads
        )));
    }
    let n = model.num_states();
    let k = model.num_choices();
    if n >= u32::MAX as usize || k >= u32::MAX as usize {
        return Err(SolveError::Unsupported(format!(
            "the model has {n} states and {k} choices; at most {} of each are supported",
            u32::MAX - 1
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads)
        .stack_size(WORKER_STACK)
        .build()
        .map_err(|e| SolveError::ThreadPool(e.to_string()))?;
    let block_size = if options.block_size == 0 {
        auto_block_size_rows(n, model.row_len())
    } else {
        options.block_size
    };
    let constraint =
        pool.install(|| crate::feasible::constrained_set(model, options, block_size))?;
    let ctx = Ctx {
        constraint,
        model,
        opts: options,
        n,
        k,
        objective: model.objective(),
        block_size,
    };
    pool.install(|| match options.method {
        Method::ValueIteration => crate::vi::run(&ctx),
        Method::PolicyIteration => crate::pi::run(&ctx),
        Method::IntervalIteration => crate::interval::run(&ctx),
        Method::LinearProgram => crate::linear_program::run(&ctx),
        Method::FastMarching => crate::fast_marching::run(&ctx),
    })
}
