//! A model solved the way `hybridc run` solves it, kept whole for the views (`table`, `plot`):
//! the checked model, its kernel IR, the planner (the compiled kernel, or the planning model
//! over behaviors) and the solution.
//!
//! Input: the model arguments and `--use`. Output: a [`Solved`] model, or the [`Failure`] that
//! stops the command (diagnostics already written). Invariant: the solve uses the model's own
//! `solve` block (method, tolerance, iteration limit), so the values are those `run` prints;
//! a solve stopped by its iteration limit keeps its last iterate and says so in
//! [`Solved::unconverged`].

use crate::cli::{self, ModelArgs, UseArg};
use crate::failure::Failure;
use crate::results;
use hybridc_compiler::behavior::PlanningModel;
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model::{self, Method as ModelMethod, Use};
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{self as runtime, Model, Solution, SolveOptions};

/// A solved model.
pub struct Solved {
    /// The checked model.
    pub model: model::Model,
    /// Its kernel IR for the choice set planned with.
    pub ir: KernelIr,
    /// The choice set planned with.
    pub use_: Use,
    kernel: CompiledKernel,
    planning: Option<PlanningModel>,
    /// The values and the policy.
    pub solution: Solution,
    /// Why the solve stopped before its tolerance, when it did (the solution is then its last
    /// iterate).
    pub unconverged: Option<String>,
    /// The existing states, sorted.
    pub existing: Vec<usize>,
}

impl Solved {
    /// The model the policy's choices index: the planning model over behaviors, or the
    /// kernel.
    pub fn planner(&self) -> &dyn Model {
        match &self.planning {
            Some(m) => m,
            None => &self.kernel,
        }
    }

    /// What the views read of it.
    pub fn view(&self) -> View<'_> {
        View {
            name: &self.model.name,
            ir: &self.ir,
            use_: self.use_,
            planner: self.planner(),
            values: &self.solution.values,
            policy: &self.solution.policy,
            existing: &self.existing,
            learned: false,
        }
    }
}

/// What the views read of a solved model, borrowed, so that `run`, `learn` and `simulate`
/// show their own values and policy (`learn`: the learned ones) through the same code.
pub struct View<'a> {
    /// The model's name.
    pub name: &'a str,
    /// Its kernel IR (the layout).
    pub ir: &'a KernelIr,
    /// The choice set planned with.
    pub use_: Use,
    /// The model whose choices the policy indexes (it names them and knows the targets).
    pub planner: &'a dyn Model,
    /// One value per state.
    pub values: &'a [f64],
    /// One choice per state (`NO_CHOICE` for none).
    pub policy: &'a [u32],
    /// The existing states, sorted.
    pub existing: &'a [usize],
    /// Whether the values were learned (`learn`: the titles say "learned value" and "greedy
    /// policy") rather than planned.
    pub learned: bool,
}

impl View<'_> {
    /// What the figures call the values.
    pub fn value_word(&self) -> &'static str {
        if self.learned {
            "learned value"
        } else {
            "value"
        }
    }

    /// What the figures call the policy.
    pub fn policy_word(&self) -> &'static str {
        if self.learned {
            "greedy policy"
        } else {
            "policy"
        }
    }

    /// Whether `s` is a target state.
    pub fn is_target(&self, s: usize) -> bool {
        self.planner.terminal(s).is_some()
    }
}

/// Opens, lowers, compiles and solves the model with the `solve` block's settings; `fits`
/// refuses, after lowering and before the compile and the solve, a model the view cannot
/// show. Progress goes to stderr as `progress` asks (`crate::progress`).
pub fn solve(
    args: &ModelArgs,
    use_arg: Option<UseArg>,
    fits: &dyn Fn(&model::Model, &KernelIr) -> Result<(), Failure>,
    progress: crate::progress::ProgressArgs,
) -> Result<Solved, Failure> {
    let (mut session, checked) = cli::open(args)?;
    let model = checked.model;
    let use_ = UseArg::or_model(use_arg, &model);
    let reporter = progress.reporter();
    let built = results::Built::new(&mut session, &model, use_, &reporter, &|ir| {
        fits(&model, ir)
    })?;
    let options = SolveOptions {
        method: method(&model)?,
        tolerance: model.solve.tolerance,
        max_iterations: model.solve.max_iterations,
        progress: reporter.solve_callback(),
        ..SolveOptions::default()
    };
    let solved = runtime::solve(built.planner(), &options);
    reporter.close();
    let (solution, unconverged) = match solved {
        Ok(s) => (s, None),
        Err(e) => match &e {
            runtime::SolveError::NotConverged { partial, .. } => {
                ((**partial).clone(), Some(e.to_string()))
            }
            _ => return Err(session.solve_failure(&e)),
        },
    };
    let mut existing = results::existing_states(&built.ir);
    existing.sort_unstable();
    let results::Built {
        ir,
        kernel,
        planning,
    } = built;
    Ok(Solved {
        model,
        ir,
        use_,
        kernel,
        planning,
        solution,
        unconverged,
        existing,
    })
}

/// The runtime's method for the `solve` block's (the checker refuses, as H0039, those that do
/// not run; this says so again rather than solve with another).
fn method(model: &model::Model) -> Result<runtime::Method, Failure> {
    match model.solve.method {
        ModelMethod::ValueIteration => Ok(runtime::Method::ValueIteration),
        ModelMethod::PolicyIteration => Ok(runtime::Method::PolicyIteration),
        ModelMethod::IntervalIteration => Ok(runtime::Method::IntervalIteration),
        other => Err(Failure::Usage(format!(
            "the method `{}` is not implemented yet; use value_iteration, policy_iteration or interval_iteration",
            other.name()
        ))),
    }
}
