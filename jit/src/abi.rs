//! The boundary between Rust and the generated code: the one module of the workspace with
//! `unsafe` code.
//!
//! Input: a [`JITModule`] whose functions were declared by [`declare`] (so each has exactly
//! the signature its Rust type below says) and then defined by the code generator. Output:
//! [`Kernels`], whose safe methods check every length and index before they call the
//! generated code, and which frees the code when dropped.
//! Invariants: the function pointers never leave [`Kernels`]; every call passes buffers at
//! least as long as the generated code writes (`max_branches` branches, the block's states);
//! the generated code computes successor indices only inside `0..num_states` (the lowering's
//! layout encoding guarantees it, and debug builds compile a trap that checks it).

#![allow(unsafe_code)]

use cranelift_codegen::ir::{AbiParam, Signature, types};
use cranelift_jit::JITModule;
use cranelift_module::{FuncId, Linkage, Module};

/// `bellman(read, values, policy, first, len, flags, err) -> max relative change` where
/// `flags` bit 0 = in place (Gauss-Seidel), bit 1 = forward; on failure it writes the state and
/// choice to `err[0..2]` and returns NaN.
type BellmanFn =
    unsafe extern "C" fn(*const f64, *mut f64, *mut u32, u64, u64, u64, *mut u64) -> f64;
/// `successors(state, choice, out_idx, out_prob, out_step, out_blocked) -> count` (-1: not
/// allowed, -2: failure); `out_step` receives cost and discount, `out_blocked` one byte per
/// branch (1 when blocked); the output arrays hold `max_branches`.
type SuccessorsFn = unsafe extern "C" fn(u64, u64, *mut u64, *mut f64, *mut f64, *mut u8) -> i64;
/// `sample(state, choice, u, out) -> status` (0, or -1: not allowed, -2: failure); `out`
/// receives `[successor, cost, discount, blocked]` (8 bytes each) for the branch of `u`.
type SampleFn = unsafe extern "C" fn(u64, u64, f64, *mut u64) -> i64;
/// `until(behavior, state, blocked, jumped, steps, time) -> 1 or 0`: a behavior's
/// termination condition.
type UntilFn = unsafe extern "C" fn(u64, u64, u64, u64, u64, f64) -> i64;

/// The declared functions of one model, each with the signature of its Rust type above.
/// Only [`declare`] makes one, so an id here always has its documented signature.
pub(crate) struct FunctionIds {
    pub(crate) bellman: FuncId,
    pub(crate) bellman_rows: Option<FuncId>,
    pub(crate) successors: FuncId,
    pub(crate) sample: FuncId,
    pub(crate) until: FuncId,
}

/// A signature of the platform's C calling convention.
pub(crate) fn signature(
    module: &JITModule,
    params: &[types::Type],
    ret: &[types::Type],
) -> Signature {
    let mut s = module.make_signature();
    s.params.extend(params.iter().map(|t| AbiParam::new(*t)));
    s.returns.extend(ret.iter().map(|t| AbiParam::new(*t)));
    s
}

/// The signatures of the five functions, in the order of [`FunctionIds`]' fields.
pub(crate) fn signatures(module: &JITModule) -> [Signature; 4] {
    let p = types::I64;
    [
        signature(module, &[p, p, p, p, p, p, p], &[types::F64]),
        signature(module, &[p, p, p, p, p, p], &[types::I64]),
        signature(module, &[p, p, types::F64, p], &[types::I64]),
        signature(module, &[p, p, p, p, p, types::F64], &[types::I64]),
    ]
}

/// Declares the functions of one model (`bellman_rows` only with `rows`).
pub(crate) fn declare(module: &mut JITModule, rows: bool) -> Result<FunctionIds, String> {
    let [b, s, sa, u] = signatures(module);
    let mut local = |name: &str, sig: &Signature| {
        module
            .declare_function(name, Linkage::Local, sig)
            .map_err(|e| e.to_string())
    };
    let bellman = local("bellman", &b)?;
    let bellman_rows = if rows {
        Some(local("bellman_rows", &b)?)
    } else {
        None
    };
    Ok(FunctionIds {
        bellman,
        bellman_rows,
        successors: local("successors", &s)?,
        sample: local("sample", &sa)?,
        until: local("until", &u)?,
    })
}

/// The sizes the generated code was compiled for.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shape {
    /// States of the layout.
    pub(crate) num_states: usize,
    /// Choice ids (the choices and the behaviors' steps).
    pub(crate) num_step_ids: usize,
    /// The most branches any choice has (at least 1).
    pub(crate) max_branches: usize,
}

/// The compiled functions of one model and the module that owns their code.
pub(crate) struct Kernels {
    module: std::sync::Mutex<Option<JITModule>>,
    bellman: BellmanFn,
    bellman_rows: Option<BellmanFn>,
    successors: SuccessorsFn,
    sample: SampleFn,
    until: UntilFn,
    shape: Shape,
}

impl Kernels {
    /// Takes the finalized functions out of `module`.
    ///
    /// # Safety
    /// `ids` must come from [`declare`] on this `module`, every function must have been
    /// defined (and accepted by cranelift's verifier) before `finalize_definitions`, and the
    /// code must have been generated for an IR of `shape`: successor indices below
    /// `num_states`, at most `max_branches` branches written per choice.
    pub(crate) unsafe fn new(module: JITModule, ids: &FunctionIds, shape: Shape) -> Kernels {
        let get = |id: FuncId| module.get_finalized_function(id);
        // SAFETY: each pointer is a function declared by `declare` with exactly the signature
        // of the type it becomes (the caller's contract), and the module that owns the code
        // lives in the returned value until it drops.
        unsafe {
            Kernels {
                bellman: std::mem::transmute::<*const u8, BellmanFn>(get(ids.bellman)),
                bellman_rows: ids
                    .bellman_rows
                    .map(|id| std::mem::transmute::<*const u8, BellmanFn>(get(id))),
                successors: std::mem::transmute::<*const u8, SuccessorsFn>(get(ids.successors)),
                sample: std::mem::transmute::<*const u8, SampleFn>(get(ids.sample)),
                until: std::mem::transmute::<*const u8, UntilFn>(get(ids.until)),
                shape,
                module: std::sync::Mutex::new(Some(module)),
            }
        }
    }

    /// The sizes the code was compiled for.
    pub(crate) fn shape(&self) -> Shape {
        self.shape
    }

    /// One Bellman update of the states `first..first + values.len()` reading other states
    /// from `read` (`flags` as [`BellmanFn`] says); the row order where `rows` and the model
    /// has one. Returns the largest relative change, or the failing state and choice.
    ///
    /// Panics when `read` does not hold every state or the block is out of range.
    pub(crate) fn bellman(
        &self,
        rows: bool,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        flags: u64,
    ) -> Result<f64, [u64; 2]> {
        let n = self.shape.num_states;
        assert!(read.len() == n, "read must hold every state's value");
        assert!(
            values.len() == policy.len() && first + values.len() <= n,
            "block out of range"
        );
        let kernel = match self.bellman_rows {
            Some(k) if rows => k,
            _ => self.bellman,
        };
        // SAFETY: `read` holds every state (checked above), so every successor index the code
        // computes (below num_states, the contract of `new`) is in bounds; `values` and
        // `policy` hold exactly `len` elements for the states `first..first+len`, which is all
        // the code reads and writes there (the row kernel is asked for only by callers with
        // blocks of whole rows, and its order visits exactly those states); `err` holds the
        // two words written on failure.
        let mut err = [0u64; 2];
        let change = unsafe {
            kernel(
                read.as_ptr(),
                values.as_mut_ptr(),
                policy.as_mut_ptr(),
                first as u64,
                values.len() as u64,
                flags,
                err.as_mut_ptr(),
            )
        };
        if change.is_nan() {
            Err(err)
        } else {
            Ok(change)
        }
    }

    /// The successors of `(state, choice)` into `idx`, `prob` and `blocked` and the cost and
    /// discount into `step`; the count, -1 where not allowed, -2 on failure. `None` for a
    /// state or choice out of range.
    ///
    /// Panics when a buffer is shorter than `max_branches`.
    pub(crate) fn successors(
        &self,
        state: usize,
        choice: u32,
        idx: &mut [u64],
        prob: &mut [f64],
        blocked: &mut [u8],
        step: &mut [f64; 2],
    ) -> Option<i64> {
        let m = self.shape.max_branches;
        assert!(idx.len() >= m && prob.len() >= m && blocked.len() >= m);
        if state >= self.shape.num_states || choice as usize >= self.shape.num_step_ids {
            return None;
        }
        // SAFETY: `state` and `choice` are in range (checked above); `idx`, `prob` and
        // `blocked` hold at least `max_branches` elements, the most any choice writes; `step`
        // holds the two values written.
        Some(unsafe {
            (self.successors)(
                state as u64,
                u64::from(choice),
                idx.as_mut_ptr(),
                prob.as_mut_ptr(),
                step.as_mut_ptr(),
                blocked.as_mut_ptr(),
            )
        })
    }

    /// The branch of `u` in [0, 1) of `(state, choice)`: the status and
    /// `[successor, cost bits, discount bits, blocked]`. `None` out of range.
    pub(crate) fn sample(&self, state: usize, choice: u32, u: f64) -> Option<(i64, [u64; 4])> {
        if state >= self.shape.num_states || choice as usize >= self.shape.num_step_ids {
            return None;
        }
        let mut out = [0u64; 4];
        // SAFETY: `state` and `choice` are in range (checked above); `out` holds the four
        // 8-byte words the sampler writes.
        let status = unsafe { (self.sample)(state as u64, u64::from(choice), u, out.as_mut_ptr()) };
        Some((status, out))
    }

    /// Whether behavior `behavior`'s `until` holds (false for a state out of range).
    pub(crate) fn until(
        &self,
        behavior: usize,
        state: usize,
        terms: (bool, bool, u64, f64),
    ) -> bool {
        if state >= self.shape.num_states {
            return false;
        }
        let (blocked, jumped, steps, time) = terms;
        // SAFETY: `state` is in range (checked above); the function reads nothing but its six
        // arguments and answers 0 for a behavior index it does not know.
        let r = unsafe {
            (self.until)(
                behavior as u64,
                state as u64,
                u64::from(blocked),
                u64::from(jumped),
                steps,
                time,
            )
        };
        r != 0
    }
}

impl Drop for Kernels {
    fn drop(&mut self) {
        let module = match self.module.get_mut() {
            Ok(m) => m.take(),
            Err(poisoned) => poisoned.into_inner().take(),
        };
        if let Some(module) = module {
            // SAFETY: the function pointers into this module's code live in `self` only and
            // are never used after this point; no copy of them escapes `Kernels`.
            unsafe {
                module.free_memory();
            }
        }
    }
}

/// Finalizes the module and takes its functions: the code generator has defined every
/// function of `ids` for an IR of `shape`.
pub(crate) fn finalize(
    mut module: JITModule,
    ids: &FunctionIds,
    shape: Shape,
) -> Result<Kernels, String> {
    module.finalize_definitions().map_err(|e| e.to_string())?;
    // SAFETY: `ids` were declared by `declare` on this module and defined by the code
    // generator for an IR of `shape` (the caller, `CompiledKernel::compile`, passes the IR's
    // own sizes), and the definitions are now final.
    Ok(unsafe { Kernels::new(module, ids, shape) })
}
