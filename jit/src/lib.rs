//! Code generation with cranelift: the kernel IR compiled to native Bellman-update and
//! successor-enumeration functions, behind a safe wrapper that implements the runtime's
//! [`Model`] trait.
//!
//! Input: a [`KernelIr`]. Output: a [`CompiledKernel`] owning the JIT module (its code is freed
//! when the kernel drops) and the CLIF text of its functions (`hybridc emit clif`).
//! Layout: `codegen` builds the CLIF of each function from the IR (safe code); `abi` is the one
//! module of the workspace with `unsafe` code, the boundary where Rust calls the generated
//! functions; this file ties them together.
//! Invariants: every compiled function has one uniform `extern "C"` signature of pointers and
//! lengths, and the safe wrappers check every length before the call; the generated code
//! follows the same semantics as the interpreter (the oracle): same choice order,
//! lowest-index tie-breaking, blocked moves staying put, zero-probability branches skipped,
//! and on a non-finite cost, probability, terminal value or Q-value it stops and reports the
//! state, which the interpreter then explains.

mod abi;
mod codegen;
mod numbering;

pub use codegen::CodegenError;
use hybridc_ir::interp::Interpreter;
use hybridc_ir::kernel::KernelIr;
use hybridc_ir::stepper::{LastStep, Sample, Stepper};
use hybridc_runtime::{Model, ModelError, NO_CHOICE, Objective, Step};

/// The compiled kernels of one model.
pub struct CompiledKernel {
    kernels: abi::Kernels,
    interp: Interpreter,
    clif: String,
    /// For a model with interpolated choices, its stay-probability model
    /// ([`KernelIr::stay_probability`]), which the runtime solves for the feasible set:
    /// compiled on the first solve that asks for it, so that `emit` and `export` do not pay
    /// for it (`None` inside when there is none, or when it does not compile: the runtime
    /// then evaluates it through `successors`).
    stay: std::sync::OnceLock<Option<Box<CompiledKernel>>>,
}

impl CompiledKernel {
    /// Compiles the IR (without keeping the CLIF text: [`CompiledKernel::clif`] is empty).
    pub fn compile(ir: KernelIr) -> Result<CompiledKernel, CodegenError> {
        Self::build(ir, false)
    }

    /// Compiles the IR and keeps the CLIF text of its functions ([`CompiledKernel::clif`]).
    pub fn compile_with_clif(ir: KernelIr) -> Result<CompiledKernel, CodegenError> {
        Self::build(ir, true)
    }

    fn build(ir: KernelIr, text: bool) -> Result<CompiledKernel, CodegenError> {
        let (kernels, clif) = codegen::compile(&ir, text)?;
        Ok(CompiledKernel {
            kernels,
            interp: Interpreter::new(ir),
            clif,
            stay: std::sync::OnceLock::new(),
        })
    }

    /// Successors of `(state, choice)` with, for each branch, whether it was blocked:
    /// `out` receives `(successor, probability, blocked)`.
    pub fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        self.enumerate(state, choice, |t, p, b| out.push((t, p, b)))
    }

    /// Samples one step of `(state, choice)` with the uniform number `u` in [0, 1), without
    /// allocating: `(successor, cost, discount, blocked)`.
    pub fn sample(&self, state: usize, choice: u32, u: f64) -> Result<Option<Sample>, ModelError> {
        match self.kernels.sample(state, choice, u) {
            None | Some((-1, _)) => Ok(None),
            Some((0, out)) => Ok(Some((
                out[0] as usize,
                f64::from_bits(out[1]),
                f64::from_bits(out[2]),
                out[3] != 0,
            ))),
            Some(_) => Err(self.interp.explain(state, Some(choice))),
        }
    }

    /// Whether behavior `behavior`'s condition holds at `state` after the step `last`,
    /// `steps` steps and `time` time into the behavior; false for a behavior index out of
    /// range.
    pub fn until(
        &self,
        behavior: usize,
        state: usize,
        last: LastStep,
        steps: u64,
        time: f64,
    ) -> bool {
        self.kernels
            .until(behavior, state, (last.blocked, last.jumped, steps, time))
    }

    /// Calls the compiled successor function and hands each branch to `each`.
    fn enumerate(
        &self,
        state: usize,
        choice: u32,
        mut each: impl FnMut(usize, f64, bool),
    ) -> Result<Option<Step>, ModelError> {
        let max = self.kernels.shape().max_branches;
        let mut idx_stack = [0u64; 8];
        let mut prob_stack = [0f64; 8];
        let mut blocked_stack = [0u8; 8];
        let mut idx_heap = Vec::new();
        let mut prob_heap = Vec::new();
        let mut blocked_heap = Vec::new();
        let (idx, prob, blocked): (&mut [u64], &mut [f64], &mut [u8]) = if max <= 8 {
            (&mut idx_stack, &mut prob_stack, &mut blocked_stack)
        } else {
            idx_heap.resize(max, 0);
            prob_heap.resize(max, 0.0);
            blocked_heap.resize(max, 0);
            (&mut idx_heap, &mut prob_heap, &mut blocked_heap)
        };
        let mut step = [0f64; 2];
        match self
            .kernels
            .successors(state, choice, idx, prob, blocked, &mut step)
        {
            None | Some(-1) => Ok(None),
            Some(n) if n < 0 => Err(self.interp.explain(state, Some(choice))),
            Some(n) => {
                for i in 0..n as usize {
                    each(idx[i] as usize, prob[i], blocked[i] != 0);
                }
                Ok(Some(Step {
                    cost: step[0],
                    discount: step[1],
                }))
            }
        }
    }

    /// The CLIF text of the compiled functions, after cranelift's verifier accepted them
    /// (empty unless compiled by [`CompiledKernel::compile_with_clif`]).
    pub fn clif(&self) -> &str {
        &self.clif
    }

    /// The interpreter of the same IR (names, explanations).
    pub fn interpreter(&self) -> &Interpreter {
        &self.interp
    }
}

impl Model for CompiledKernel {
    fn num_states(&self) -> usize {
        self.interp.num_states()
    }

    fn num_choices(&self) -> usize {
        self.interp.num_choices()
    }

    fn objective(&self) -> Objective {
        self.interp.objective()
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        self.interp.terminal(state)
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        // The steps of `hold` behaviors are not choices of their own.
        if choice as usize >= self.num_choices() {
            return Ok(None);
        }
        self.enumerate(state, choice, |t, p, _| out.push((t, p)))
    }

    fn update_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
    ) -> Result<f64, ModelError> {
        self.sweep_block(first, read, values, policy, in_place, forward, false)
    }

    fn row_len(&self) -> usize {
        self.interp.row_len()
    }

    fn update_block_rows(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        rows_forward: bool,
    ) -> Result<f64, ModelError> {
        let row = self.row_len();
        let whole_rows = first.is_multiple_of(row) && values.len().is_multiple_of(row);
        self.sweep_block(
            first,
            read,
            values,
            policy,
            in_place,
            rows_forward,
            whole_rows,
        )
    }

    fn renormalized(&self, choice: u32) -> bool {
        self.interp.renormalized(choice)
    }

    fn stay_probability(&self) -> Option<&dyn Model> {
        self.stay
            .get_or_init(|| {
                let ir = self.interp.ir();
                ir.has_interpolated()
                    .then(|| CompiledKernel::compile(ir.stay_probability()).ok())
                    .flatten()
                    .map(Box::new)
            })
            .as_deref()
            .map(|k| k as &dyn Model)
    }

    fn choice_name(&self, choice: u32) -> String {
        self.interp.choice_name(choice)
    }

    fn state_name(&self, state: usize) -> String {
        self.interp.state_name(state)
    }
}

impl CompiledKernel {
    /// Runs the compiled Bellman update over one block, in the plain order of `forward` or
    /// (with `rows`, for blocks of whole rows) in a row order.
    #[allow(clippy::too_many_arguments)]
    fn sweep_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        forward: bool,
        rows: bool,
    ) -> Result<f64, ModelError> {
        if values.is_empty() {
            return Ok(0.0);
        }
        let flags = u64::from(in_place) | (u64::from(forward) << 1);
        let err = match self
            .kernels
            .bellman(rows, first, read, values, policy, flags)
        {
            Ok(change) => return Ok(change),
            Err(err) => err,
        };
        let state = err[0] as usize;
        if err[1] != u64::from(NO_CHOICE) {
            return Err(self.interp.explain(state, Some(err[1] as u32)));
        }
        // The kernel knows the state but not which choice failed: the interpreter, which
        // evaluates the choices in the same order, finds it and says why.
        let mut v = [0.0];
        let mut p = [NO_CHOICE];
        Err(
            match self
                .interp
                .update_block(state, read, &mut v, &mut p, false, true)
            {
                Err(e) => e,
                Ok(_) => self.interp.explain(state, None),
            },
        )
    }
}

impl Stepper for CompiledKernel {
    fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError> {
        CompiledKernel::successors_blocked(self, state, choice, out)
    }

    fn sample(&self, state: usize, choice: u32, u: f64) -> Result<Option<Sample>, ModelError> {
        CompiledKernel::sample(self, state, choice, u)
    }

    fn until(
        &self,
        ir: &KernelIr,
        b: usize,
        state: usize,
        last: LastStep,
        steps: u64,
    ) -> Result<bool, ModelError> {
        let time = steps as f64 * ir.behaviors[b].step_time;
        Ok(CompiledKernel::until(self, b, state, last, steps, time))
    }
}
