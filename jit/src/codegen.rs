//! CLIF generation: the kernel IR's expressions and choices as cranelift functions.
//!
//! Input: a [`KernelIr`]. Output: the finalized functions (as [`abi::Kernels`]) and their CLIF
//! text. Safe code only: what the generated code may touch is fixed by the signatures in
//! [`abi`] and checked by cranelift's verifier; what it computes follows the interpreter's
//! semantics.
//! Invariants: successor indices are computed only by [`Gen::successor_checked`], which keeps
//! a blocked branch at its state, so every index is a state of the layout (debug builds trap
//! otherwise).

use crate::abi;
use crate::numbering::{NodeKey, Numbering};
use cranelift_codegen::Context;
use cranelift_codegen::ir::condcodes::{FloatCC, IntCC};
use cranelift_codegen::ir::{Block, FuncRef, InstBuilder, MemFlagsData, TrapCode, Value, types};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext, Variable};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{FuncId, Linkage, Module};
use hybridc_ir::expr::{Coord, Func, GExpr, GExprKind, GridSpace, Sub, Type};
use hybridc_ir::kernel::{BranchIr, ChoiceIr, KernelIr, Names};
use hybridc_ir::ops::{BinOp, Sense, UnOp};
use hybridc_runtime::NO_CHOICE;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// Why compilation failed (a cranelift error: a bug, reported rather than hidden).
#[derive(Debug)]
pub struct CodegenError(pub String);

impl std::fmt::Display for CodegenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "code generation failed: {}", self.0)
    }
}

extern "C" fn hyb_sin(x: f64) -> f64 {
    x.sin()
}
extern "C" fn hyb_cos(x: f64) -> f64 {
    x.cos()
}
extern "C" fn hyb_tan(x: f64) -> f64 {
    x.tan()
}
extern "C" fn hyb_exp(x: f64) -> f64 {
    x.exp()
}
extern "C" fn hyb_ln(x: f64) -> f64 {
    x.ln()
}
extern "C" fn hyb_tanh(x: f64) -> f64 {
    x.tanh()
}
extern "C" fn hyb_round(x: f64) -> f64 {
    hybridc_ir::eval::round_half_away(x)
}
extern "C" fn hyb_pow(x: f64, y: f64) -> f64 {
    x.powf(y)
}
extern "C" fn hyb_atan2(y: f64, x: f64) -> f64 {
    y.atan2(x)
}
extern "C" fn hyb_fmin(x: f64, y: f64) -> f64 {
    x.min(y)
}
extern "C" fn hyb_fmax(x: f64, y: f64) -> f64 {
    x.max(y)
}

const UNARY_LIBCALLS: [(&str, extern "C" fn(f64) -> f64); 7] = [
    ("hyb_sin", hyb_sin),
    ("hyb_cos", hyb_cos),
    ("hyb_tan", hyb_tan),
    ("hyb_exp", hyb_exp),
    ("hyb_ln", hyb_ln),
    ("hyb_tanh", hyb_tanh),
    ("hyb_round", hyb_round),
];
const BINARY_LIBCALLS: [(&str, extern "C" fn(f64, f64) -> f64); 4] = [
    ("hyb_pow", hyb_pow),
    ("hyb_atan2", hyb_atan2),
    ("hyb_fmin", hyb_fmin),
    ("hyb_fmax", hyb_fmax),
];

/// Compiles the IR: the finalized functions and, when `text`, their CLIF text (empty
/// otherwise: printing takes as long as a fifth of the compilation and as much memory as the
/// functions).
pub(crate) fn compile(ir: &KernelIr, text: bool) -> Result<(abi::Kernels, String), CodegenError> {
    let mut module = jit_module(large(ir))?;
    let libcalls = declare_libcalls(&mut module)?;
    let max_branches = ir
        .choices
        .iter()
        .chain(&ir.behavior_steps)
        .map(|c| c.branches.len())
        .max()
        .unwrap_or(0)
        .max(1);
    // The row orders only where the layout has rows (two state variables or more).
    let ids = abi::declare(&mut module, ir.row_len() > 1).map_err(|x| err(&x))?;
    let [bellman_sig, successors_sig, sample_sig, until_sig] = abi::signatures(&module);
    let frontend = module.isa().frontend_config();
    let mut fctx = FunctionBuilderContext::new();
    let mut ctx = module.make_context();
    let mut clif = String::new();
    let mut functions: Vec<(FuncId, cranelift_codegen::ir::Signature, Body)> =
        vec![(ids.bellman, bellman_sig.clone(), Body::Bellman(false))];
    if let Some(id) = ids.bellman_rows {
        functions.push((id, bellman_sig, Body::Bellman(true)));
    }
    functions.push((ids.successors, successors_sig, Body::Successors(false)));
    functions.push((ids.sample, sample_sig, Body::Successors(true)));
    functions.push((ids.until, until_sig, Body::Until));
    for (id, signature, body) in functions {
        ctx.func.signature = signature;
        {
            let mut g = Gen::new(&mut module, &mut ctx, &mut fctx, &libcalls, ir);
            match body {
                Body::Bellman(rows) => g.bellman(rows),
                Body::Successors(sample) => g.successors(sample),
                Body::Until => g.until(),
            }
            g.b.finalize(frontend);
        }
        define(&mut module, &mut ctx, id, text.then_some(&mut clif))?;
    }
    let shape = abi::Shape {
        num_states: ir.layout.num_states as usize,
        num_step_ids: ir.num_step_ids(),
        max_branches,
    };
    let kernels = abi::finalize(module, &ids, shape).map_err(|x| err(&x))?;
    Ok((kernels, clif))
}

/// Which function body to generate.
#[derive(Clone, Copy)]
enum Body {
    /// The Bellman update (in the row orders when true).
    Bellman(bool),
    /// The successor enumeration (the sampler when true).
    Successors(bool),
    /// The behaviors' termination conditions.
    Until,
}

fn err(x: &dyn std::fmt::Display) -> CodegenError {
    CodegenError(x.to_string())
}

/// Kernels with more branches than this over all their choices are register-allocated in one
/// pass. Each compiled function holds every choice, and the backtracking allocator's time
/// and memory grow faster than the function: on a 41 x 41 model with six chained jumps (567
/// choices, 2,268 branches) it took 2.0 s and 236 MB of the run's 2.9 s and 236 MB peak,
/// the single-pass one 1.0 s and under 190 MB, for code that sweeps about 25% slower (the
/// double integrator of `bench/`, measured side by side). Smaller kernels, whose sweeps
/// dominate their run, keep the better code.
const LARGE_KERNEL_BRANCHES: usize = 1000;

/// Whether the IR's kernels are large (see [`LARGE_KERNEL_BRANCHES`]).
fn large(ir: &KernelIr) -> bool {
    let branches: usize = ir
        .choices
        .iter()
        .chain(&ir.behavior_steps)
        .map(|c| c.branches.len())
        .sum();
    branches > LARGE_KERNEL_BRANCHES
}

/// A JIT module for the host, with the math functions the generated code calls (allocating
/// registers in a single pass when `large`).
fn jit_module(large: bool) -> Result<JITModule, CodegenError> {
    let mut flags = settings::builder();
    flags.set("opt_level", "speed").map_err(|x| err(&x))?;
    if large {
        flags
            .set("regalloc_algorithm", "single_pass")
            .map_err(|x| err(&x))?;
    }
    flags
        .set("use_colocated_libcalls", "false")
        .map_err(|x| err(&x))?;
    flags.set("is_pic", "false").map_err(|x| err(&x))?;
    let isa = cranelift_native::builder()
        .map_err(|x| err(&x))?
        .finish(settings::Flags::new(flags))
        .map_err(|x| err(&x))?;
    let mut jb = JITBuilder::with_isa(isa, cranelift_module::default_libcall_names());
    for (name, f) in UNARY_LIBCALLS {
        jb.symbol(name, f as *const u8);
    }
    for (name, f) in BINARY_LIBCALLS {
        jb.symbol(name, f as *const u8);
    }
    Ok(JITModule::new(jb))
}

/// Declares the math functions as imports.
fn declare_libcalls(
    module: &mut JITModule,
) -> Result<BTreeMap<&'static str, FuncId>, CodegenError> {
    let mut libcalls = BTreeMap::new();
    let f = types::F64;
    let unary = UNARY_LIBCALLS.iter().map(|(n, _)| (*n, vec![f]));
    let binary = BINARY_LIBCALLS.iter().map(|(n, _)| (*n, vec![f, f]));
    for (name, params) in unary.chain(binary) {
        let s = abi::signature(module, &params, &[f]);
        let id = module
            .declare_function(name, Linkage::Import, &s)
            .map_err(|x| err(&x))?;
        libcalls.insert(name, id);
    }
    Ok(libcalls)
}

fn define(
    module: &mut JITModule,
    ctx: &mut Context,
    id: FuncId,
    clif: Option<&mut String>,
) -> Result<(), CodegenError> {
    if let Err(errors) = cranelift_codegen::verify_function(&ctx.func, module.isa().flags()) {
        module.clear_context(ctx);
        return Err(CodegenError(format!(
            "the verifier rejected the generated code: {errors}"
        )));
    }
    if let Some(clif) = clif {
        clif.push_str(&ctx.func.display().to_string());
        clif.push('\n');
    }
    let r = module
        .define_function(id, ctx)
        .map_err(|x| CodegenError(format!("{x:?}")));
    module.clear_context(ctx);
    r
}

/// The condition terms as values of the `until` function.
#[derive(Clone, Copy)]
struct CondValues {
    /// The last step was blocked (i8).
    blocked: Value,
    /// The last step made a jump (i8).
    jumped: Value,
    /// Steps so far (i64).
    steps: Value,
    /// Time so far (f64).
    time: Value,
    /// The current mode (i64).
    mode: Value,
}

/// What the pieces of a Bellman function share: its parameters, the sweep's directions, the
/// odometer's and the loop's variables, and the loop's blocks.
struct Sweep {
    /// The values read outside the in-place part (`read`, indexed by state).
    read: Value,
    /// The block's values and policy (indexed from `first`).
    values: Value,
    policy: Value,
    /// The block's first state and its number of states.
    first: Value,
    len: Value,
    /// Where a failure's state and choice are written.
    err: Value,
    /// The sweep's direction (i8) and the direction along the last axis (i8).
    forward: Value,
    inner_forward: Value,
    /// Whether this is the row-order function.
    rows: bool,
    /// Successors within `first..first + gs_len` are read from `values` (i64).
    gs_len: Value,
    /// `values - 8 * first`: state `s`'s slot in `values` is at `values_base + 8 * s`.
    values_base: Value,
    /// The odometer: the state index, its mode and its axis values (i64 each).
    s_var: Variable,
    mode_var: Variable,
    axis_vars: Vec<Variable>,
    /// States done (i64) and the largest relative change so far (f64).
    k_var: Variable,
    maxc_var: Variable,
    /// The current state's best value so far (f64) and its choice (i32).
    new_var: Variable,
    arg_var: Variable,
    /// Whether a choice of the current state failed (i8).
    bad_var: Variable,
    /// The loop's blocks: the count test, a state's code, its store, the return, and the
    /// failure report (with the state and choice as parameters).
    head: Block,
    body: Block,
    store: Block,
    exit: Block,
    fail: Block,
}

/// The successor values loaded at one state, by [`successor_key`]: those loaded outside any
/// guard serve every later choice, those loaded inside a guarded choice only that choice.
#[derive(Default)]
struct LoadedValues {
    shared: HashMap<String, (Value, Value)>,
    local: HashMap<String, (Value, Value)>,
}

impl LoadedValues {
    /// The value loaded for successor `key`, and the i8 that is 1 where that successor is the
    /// state itself, if any.
    fn get(&self, key: &str) -> Option<(Value, Value)> {
        self.local.get(key).or(self.shared.get(key)).copied()
    }
}

/// What a choice's solve of its branches back to the state needs (see [`Gen::solve_stay`]):
/// the i8 that is 1 when some branch stays, whether some branch stays by construction (it
/// changes no variable and no mode, as a "nothing happens" branch), and each branch's
/// contribution to the plain sum, probability and i8 "stays".
struct Stays {
    any: Value,
    always: bool,
    branches: Vec<(Value, Value, Value)>,
}

struct Gen<'a> {
    b: FunctionBuilder<'a>,
    ir: &'a KernelIr,
    calls: HashMap<&'static str, FuncRef>,
    /// The condition terms while compiling a behavior's `until`.
    cond: Option<CondValues>,
    /// The values computed so far in the state's (or the choice's) code, while compiling
    /// choices (see [`Numbering`]): cranelift numbers pure instructions itself, but not calls,
    /// and not before it has built them all.
    memo: Option<Numbering>,
    /// The values of the shared nodes of the one expression now compiled outside choices.
    alone: Option<HashMap<(usize, Vec<Value>), Value>>,
    /// While compiling a state's choices: an i8 variable set to 1 once `floor`, `ceil` or
    /// `round` has been given NaN or an infinity, which has no int (the choice then fails
    /// as a non-finite cost does, and the interpreter names the expression).
    conversion_fail: Option<Variable>,
}

/// Whether a call node goes to the math library (a call of constants is then computed at
/// compile time).
fn is_libcall(e: &GExpr) -> bool {
    match &e.kind {
        GExprKind::Call(f, args) => {
            matches!(
                f,
                Func::Exp | Func::Ln | Func::Sin | Func::Cos | Func::Tan | Func::Tanh | Func::Atan2
            ) || (matches!(f, Func::Min | Func::Max | Func::Round)
                && args.first().is_some_and(|a| a.ty == Type::Real))
        }
        GExprKind::Binary(BinOp::Pow, _, _) => true,
        _ => false,
    }
}

impl<'a> Gen<'a> {
    fn new(
        module: &mut JITModule,
        ctx: &'a mut Context,
        fctx: &'a mut FunctionBuilderContext,
        libcalls: &BTreeMap<&'static str, FuncId>,
        ir: &'a KernelIr,
    ) -> Gen<'a> {
        let b = FunctionBuilder::new(&mut ctx.func, fctx);
        let mut calls = HashMap::new();
        for (name, id) in libcalls {
            calls.insert(*name, module.declare_func_in_func(*id, b.func));
        }
        Gen {
            memo: None,
            conversion_fail: None,
            alone: None,
            b,
            ir,
            calls,
            cond: None,
        }
    }

    fn fconst(&mut self, v: f64) -> Value {
        self.b.ins().f64const(v)
    }

    fn iconst(&mut self, v: i64) -> Value {
        self.b.ins().iconst(types::I64, v)
    }

    fn call1(&mut self, name: &'static str, x: Value) -> Value {
        let f = self.calls[name];
        let c = self.b.ins().call(f, &[x]);
        self.b.inst_results(c)[0]
    }

    fn call2(&mut self, name: &'static str, x: Value, y: Value) -> Value {
        let f = self.calls[name];
        let c = self.b.ins().call(f, &[x, y]);
        self.b.inst_results(c)[0]
    }

    /// Compiles an expression over the variable values `vars` (i64 each). Bools are i8 0/1.
    /// A math-library call of constants is computed here, with the interpreter's function;
    /// inside a choice, a node already computed on the same operands is reused. A shared node
    /// (a `let` used twice) is compiled once: for the rest of the choice inside one, for the
    /// rest of the expression elsewhere (an expression's code is one straight line).
    fn expr(&mut self, e: &GExpr, vars: &[Value]) -> Value {
        if self.memo.is_some() {
            return self.expr_in(e, vars);
        }
        let outer = self.alone.replace(HashMap::new());
        let v = self.expr_in(e, vars);
        self.alone = outer;
        v
    }

    /// Compiles operand `a` of a node, once per shared node and variable values.
    fn sub(&mut self, a: &Sub<GridSpace>, vars: &[Value]) -> Value {
        if Arc::strong_count(a) == 1 {
            return self.expr_in(a, vars);
        }
        let key = (Arc::as_ptr(a) as usize, vars.to_vec());
        let known = match (&self.memo, &self.alone) {
            (Some(m), _) => m.get_node(&key),
            (None, Some(alone)) => alone.get(&key).copied(),
            (None, None) => None,
        };
        if let Some(v) = known {
            return v;
        }
        let v = self.expr_in(a, vars);
        match (&mut self.memo, &mut self.alone) {
            (Some(m), _) => m.insert_node(key, v),
            (None, Some(alone)) => {
                alone.insert(key, v);
            }
            (None, None) => {}
        }
        v
    }

    fn expr_in(&mut self, e: &GExpr, vars: &[Value]) -> Value {
        if is_libcall(e)
            && let Some(v) = self.constant_call(e)
        {
            return v;
        }
        let args: Vec<Value> = match &e.kind {
            GExprKind::State(Coord(i)) => return vars[*i],
            GExprKind::ToReal(a) | GExprKind::Unary(_, a) => vec![self.sub(a, vars)],
            GExprKind::Binary(_, a, c) => {
                let x = self.sub(a, vars);
                vec![x, self.sub(c, vars)]
            }
            GExprKind::If(c, a, d) => {
                let cond = self.sub(c, vars);
                let x = self.sub(a, vars);
                vec![cond, x, self.sub(d, vars)]
            }
            GExprKind::Call(_, args) => args.iter().map(|a| self.sub(a, vars)).collect(),
            _ => Vec::new(),
        };
        let key = self.memo.as_ref().and_then(|_| NodeKey::of(e, &args));
        if let (Some(memo), Some(key)) = (&self.memo, &key)
            && let Some(v) = memo.get(key)
        {
            return v;
        }
        let v = self.expr_node(e, &args);
        if let (Some(memo), Some(key)) = (&mut self.memo, key) {
            memo.insert(key, v);
        }
        v
    }

    /// The value of a math-library call whose arguments are constants, computed at compile
    /// time by `eval` (the functions the generated calls and the interpreter use).
    fn constant_call(&mut self, e: &GExpr) -> Option<Value> {
        let value = match &e.kind {
            GExprKind::Call(f, args) => {
                let vals = args
                    .iter()
                    .map(|a| a.constant())
                    .collect::<Option<Vec<_>>>()?;
                hybridc_ir::eval::call(*f, &vals, hybridc_ir::eval::Arith::Wrapping).ok()?
            }
            GExprKind::Binary(op, a, b) => hybridc_ir::eval::binary(
                *op,
                a.constant()?,
                b.constant()?,
                hybridc_ir::eval::Arith::Wrapping,
            )
            .ok()?,
            _ => return None,
        };
        match value {
            hybridc_ir::expr::Value::Real(v) => Some(self.fconst(v)),
            hybridc_ir::expr::Value::Int(v) => Some(self.iconst(v)),
            hybridc_ir::expr::Value::Bool(_) => None,
        }
    }

    /// Compiles one node whose operands (in order) have the values `args`.
    fn expr_node(&mut self, e: &GExpr, args: &[Value]) -> Value {
        match &e.kind {
            GExprKind::Int(v) => self.iconst(*v),
            GExprKind::Real(v) => self.fconst(*v),
            GExprKind::Bool(v) => self.b.ins().iconst(types::I8, i64::from(*v)),
            GExprKind::ToReal(_) => self.b.ins().fcvt_from_sint(types::F64, args[0]),
            GExprKind::Unary(UnOp::Neg, a) => {
                if a.ty == Type::Int {
                    self.b.ins().ineg(args[0])
                } else {
                    self.b.ins().fneg(args[0])
                }
            }
            GExprKind::Unary(UnOp::Not, _) => self.b.ins().bxor_imm_u(args[0], 1),
            GExprKind::Binary(op, a, _) => self.binary(*op, a.ty, args[0], args[1]),
            GExprKind::If(..) => self.b.ins().select(args[0], args[1], args[2]),
            GExprKind::Call(f, operands) => {
                let int = operands.first().is_some_and(|a| a.ty == Type::Int);
                self.func(*f, int, args)
            }
            // Condition terms appear only in behavior conditions (the checker sees to it),
            // compiled with `cond` set; controls only under flows, which lowering replaces by
            // their levels; state variables are read by `expr` itself. Constants keep any
            // other code well formed.
            GExprKind::State(_) | GExprKind::Control(_) => self.fconst(0.0),
            GExprKind::Blocked => match self.cond {
                Some(c) => c.blocked,
                None => self.b.ins().iconst(types::I8, 0),
            },
            GExprKind::Jumped => match self.cond {
                Some(c) => c.jumped,
                None => self.b.ins().iconst(types::I8, 0),
            },
            GExprKind::InMode(m) => match self.cond {
                Some(c) => self.b.ins().icmp_imm_s(IntCC::Equal, c.mode, *m as i64),
                None => self.b.ins().iconst(types::I8, 0),
            },
            GExprKind::Steps => match self.cond {
                Some(c) => c.steps,
                None => self.iconst(0),
            },
            GExprKind::Time => match self.cond {
                Some(c) => c.time,
                None => self.fconst(0.0),
            },
        }
    }

    fn binary(&mut self, op: BinOp, ty: Type, x: Value, y: Value) -> Value {
        let ins = self.b.ins();
        match (op, ty) {
            (BinOp::Or, _) => ins.bor(x, y),
            (BinOp::And, _) => ins.band(x, y),
            (BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge, Type::Real) => {
                let cc = match op {
                    BinOp::Eq => FloatCC::Equal,
                    BinOp::Ne => FloatCC::NotEqual,
                    BinOp::Lt => FloatCC::LessThan,
                    BinOp::Le => FloatCC::LessThanOrEqual,
                    BinOp::Gt => FloatCC::GreaterThan,
                    _ => FloatCC::GreaterThanOrEqual,
                };
                ins.fcmp(cc, x, y)
            }
            (BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge, _) => {
                let cc = match op {
                    BinOp::Eq => IntCC::Equal,
                    BinOp::Ne => IntCC::NotEqual,
                    BinOp::Lt => IntCC::SignedLessThan,
                    BinOp::Le => IntCC::SignedLessThanOrEqual,
                    BinOp::Gt => IntCC::SignedGreaterThan,
                    _ => IntCC::SignedGreaterThanOrEqual,
                };
                ins.icmp(cc, x, y)
            }
            (BinOp::Add, Type::Int) => ins.iadd(x, y),
            (BinOp::Sub, Type::Int) => ins.isub(x, y),
            (BinOp::Mul, Type::Int) => ins.imul(x, y),
            (BinOp::Add, _) => ins.fadd(x, y),
            (BinOp::Sub, _) => ins.fsub(x, y),
            (BinOp::Mul, _) => ins.fmul(x, y),
            (BinOp::Div, _) => ins.fdiv(x, y),
            (BinOp::Pow, _) => self.call2("hyb_pow", x, y),
        }
    }

    fn func(&mut self, f: Func, int: bool, a: &[Value]) -> Value {
        match (f, int) {
            (Func::Abs, true) => self.b.ins().iabs(a[0]),
            (Func::Abs, false) => self.b.ins().fabs(a[0]),
            (Func::Min, true) => self.b.ins().smin(a[0], a[1]),
            (Func::Max, true) => self.b.ins().smax(a[0], a[1]),
            (Func::Min, false) => self.call2("hyb_fmin", a[0], a[1]),
            (Func::Max, false) => self.call2("hyb_fmax", a[0], a[1]),
            (Func::Clamp, true) => {
                let lo = self.b.ins().smax(a[0], a[1]);
                self.b.ins().smin(lo, a[2])
            }
            (Func::Clamp, false) => {
                // if x < lo then lo else if x > hi then hi else x (as `eval::call`).
                let below = self.b.ins().fcmp(FloatCC::LessThan, a[0], a[1]);
                let above = self.b.ins().fcmp(FloatCC::GreaterThan, a[0], a[2]);
                let upper = self.b.ins().select(above, a[2], a[0]);
                self.b.ins().select(below, a[1], upper)
            }
            (Func::Sign, true) => {
                let zero = self.iconst(0);
                let one = self.iconst(1);
                let minus = self.iconst(-1);
                let pos = self.b.ins().icmp(IntCC::SignedGreaterThan, a[0], zero);
                let neg = self.b.ins().icmp(IntCC::SignedLessThan, a[0], zero);
                let r = self.b.ins().select(neg, minus, zero);
                self.b.ins().select(pos, one, r)
            }
            (Func::Sign, false) => {
                let zero = self.fconst(0.0);
                let one = self.fconst(1.0);
                let minus = self.fconst(-1.0);
                let pos = self.b.ins().fcmp(FloatCC::GreaterThan, a[0], zero);
                let neg = self.b.ins().fcmp(FloatCC::LessThan, a[0], zero);
                let r = self.b.ins().select(neg, minus, zero);
                self.b.ins().select(pos, one, r)
            }
            (Func::Floor | Func::Ceil | Func::Round, true) => a[0],
            (Func::Floor, false) => {
                let r = self.b.ins().floor(a[0]);
                self.note_conversion(r);
                self.b.ins().fcvt_to_sint_sat(types::I64, r)
            }
            (Func::Ceil, false) => {
                let r = self.b.ins().ceil(a[0]);
                self.note_conversion(r);
                self.b.ins().fcvt_to_sint_sat(types::I64, r)
            }
            (Func::Round, false) => {
                let r = self.call1("hyb_round", a[0]);
                self.note_conversion(r);
                self.b.ins().fcvt_to_sint_sat(types::I64, r)
            }
            (Func::Sqrt, _) => self.b.ins().sqrt(a[0]),
            (Func::Exp, _) => self.call1("hyb_exp", a[0]),
            (Func::Ln, _) => self.call1("hyb_ln", a[0]),
            (Func::Sin, _) => self.call1("hyb_sin", a[0]),
            (Func::Cos, _) => self.call1("hyb_cos", a[0]),
            (Func::Tan, _) => self.call1("hyb_tan", a[0]),
            (Func::Tanh, _) => self.call1("hyb_tanh", a[0]),
            (Func::Atan2, _) => self.call2("hyb_atan2", a[0], a[1]),
        }
    }

    /// Sets [`Gen::conversion_fail`] where the real `r` about to become an int is not finite.
    fn note_conversion(&mut self, r: Value) {
        if let Some(var) = self.conversion_fail {
            let fine = self.finite(r);
            let bad = self.b.ins().bxor_imm_u(fine, 1);
            let seen = self.b.use_var(var);
            let seen = self.b.ins().bor(seen, bad);
            self.b.def_var(var, seen);
        }
    }

    /// i8 1 when `x` is a finite real.
    fn finite(&mut self, x: Value) -> Value {
        let ax = self.b.ins().fabs(x);
        let inf = self.fconst(f64::INFINITY);
        self.b.ins().fcmp(FloatCC::LessThan, ax, inf)
    }

    /// Decodes a state index into (mode, variable values).
    fn decode(&mut self, s: Value) -> (Value, Vec<Value>) {
        let l = self.ir.layout.clone();
        let (mode, r) = if l.modes.len() == 1 {
            (self.iconst(0), s)
        } else {
            self.divmod(s, l.per_mode)
        };
        let mut vars = Vec::new();
        for a in &l.axes {
            let q = if a.stride == 1 {
                r
            } else {
                self.divmod(r, a.stride).0
            };
            let v = if a.stride * a.count == l.per_mode {
                q
            } else {
                self.divmod(q, a.count).1
            };
            vars.push(self.b.ins().iadd_imm_s(v, a.lo));
        }
        (mode, vars)
    }

    /// `(x / d, x % d)` for a state index `x < 2^32` and a constant `d`, by multiplication:
    /// with `m = ceil(2^64 / d)`, `floor(x * m / 2^64) = floor(x / d)` exactly whenever
    /// `x < 2^32` and `d < 2^32` (the error term `x * (m - 2^64 / d) / 2^64` is below
    /// `2^-32 <= 1/d`, which the fraction of `x / d` never exceeds `1 - 1/d` by). The runtime
    /// refuses models with 2^32 states or more; larger divisors fall back to division.
    fn divmod(&mut self, x: Value, d: u64) -> (Value, Value) {
        if d == 1 {
            return (x, self.iconst(0));
        }
        let q = if d.is_power_of_two() {
            self.b.ins().ushr_imm_u(x, i64::from(d.trailing_zeros()))
        } else if d < (1 << 32) {
            // ceil(2^64 / d), as d does not divide 2^64.
            let m = self.iconst((u64::MAX / d + 1) as i64);
            self.b.ins().umulhi(x, m)
        } else {
            self.b.ins().udiv_imm_u(x, d as i64)
        };
        let qd = self.b.ins().imul_imm_s(q, d as i64);
        let r = self.b.ins().isub(x, qd);
        (q, r)
    }

    /// The successor index of a branch: its target when in range and existing, else `s`.
    ///
    /// Specialized at compile time: a variable the branch leaves unchanged needs no range test
    /// (the current state is in range), `x := x + c` moves the index by a constant, and an
    /// `exists` that is constantly true is not tested.
    #[allow(clippy::too_many_arguments)]
    fn successor(
        &mut self,
        s: Value,
        from_mode: usize,
        to_mode: usize,
        vars: &[Value],
        updates: &[GExpr],
        new: &[Value],
    ) -> Value {
        self.successor_checked(s, from_mode, to_mode, vars, updates, new)
            .0
    }

    /// The successor index and, unless the branch can never be blocked, the i8 that is 1 when
    /// it is in range and exists (not blocked).
    #[allow(clippy::too_many_arguments)]
    fn successor_checked(
        &mut self,
        s: Value,
        from_mode: usize,
        to_mode: usize,
        vars: &[Value],
        updates: &[GExpr],
        new: &[Value],
    ) -> (Value, Option<Value>) {
        let l = self.ir.layout.clone();
        let mut ok: Option<Value> = None;
        let mut shift = (to_mode as i64 - from_mode as i64) * l.per_mode as i64;
        let mut idx = s;
        for (i, a) in l.axes.iter().enumerate() {
            if matches!(updates[i].kind, GExprKind::State(Coord(j)) if j == i)
                && to_mode == from_mode
            {
                continue;
            }
            let off = if a.lo == 0 {
                new[i]
            } else {
                self.b.ins().iadd_imm_s(new[i], -a.lo)
            };
            let in_range = self
                .b
                .ins()
                .icmp_imm_s(IntCC::UnsignedLessThan, off, a.count as i64);
            ok = Some(match ok {
                Some(o) => self.b.ins().band(o, in_range),
                None => in_range,
            });
            match constant_step(&updates[i], i) {
                Some(c) => shift += c * a.stride as i64,
                None => {
                    let mut d = self.b.ins().isub(new[i], vars[i]);
                    if a.stride != 1 {
                        d = self.b.ins().imul_imm_s(d, a.stride as i64);
                    }
                    idx = self.b.ins().iadd(idx, d);
                }
            }
        }
        if shift != 0 {
            idx = self.b.ins().iadd_imm_s(idx, shift);
        }
        let exists = self.ir.modes[to_mode].exists.clone();
        if exists.kind != GExprKind::Bool(true) {
            let ex = self.expr(&exists, new);
            ok = Some(match ok {
                Some(o) => self.b.ins().band(o, ex),
                None => ex,
            });
        }
        let (idx, ok) = match ok {
            Some(o) => (self.b.ins().select(o, idx, s), Some(o)),
            None => (idx, None),
        };
        if cfg!(debug_assertions) {
            // Debug builds check what release builds trust: every successor is a state.
            let n = self.ir.layout.num_states as i64;
            let out = self
                .b
                .ins()
                .icmp_imm_s(IntCC::UnsignedGreaterThanOrEqual, idx, n);
            self.b.ins().trapnz(out, TrapCode::HEAP_OUT_OF_BOUNDS);
        }
        (idx, ok)
    }

    /// Like [`Gen::successor`], also giving an i8 that is 1 when the branch is blocked.
    #[allow(clippy::too_many_arguments)]
    fn successor_and_blocked(
        &mut self,
        s: Value,
        from_mode: usize,
        to_mode: usize,
        vars: &[Value],
        updates: &[GExpr],
        new: &[Value],
    ) -> (Value, Value) {
        match self.successor_checked(s, from_mode, to_mode, vars, updates, new) {
            (idx, Some(ok)) => (idx, self.b.ins().bxor_imm_u(ok, 1)),
            (idx, None) => (idx, self.b.ins().iconst(types::I8, 0)),
        }
    }

    /// Steps the odometer `(mode, axes...)` and the state index to the next state of the sweep
    /// order, carrying through the axes as a mixed-radix counter: the last (fastest) axis steps
    /// in the direction `inner_forward`, the others and the mode in the direction `forward`
    /// (the same direction for the plain orders, opposite ones for the row orders). The index
    /// moves by one, except where a row order leaves a row: then it moves to the far end of
    /// the next row, `2 * row - 1` on in the direction of `forward`.
    fn advance(
        &mut self,
        forward: Value,
        inner_forward: Value,
        rows: bool,
        s_var: Variable,
        mode_var: Variable,
        axis_vars: &[Variable],
    ) {
        let axes = self.ir.layout.axes.clone();
        let mut carry = self.b.ins().iconst(types::I8, 1);
        let mut row_wrapped = None;
        let last = axes.len().saturating_sub(1);
        for (i, (a, var)) in axes.iter().zip(axis_vars).enumerate().rev() {
            let dir = if i == last { inner_forward } else { forward };
            let hi = a.lo + a.count as i64 - 1;
            let v = self.b.use_var(*var);
            let c64 = self.b.ins().uextend(types::I64, carry);
            let up = self.b.ins().iadd(v, c64);
            let down = self.b.ins().isub(v, c64);
            let over = self.b.ins().icmp_imm_s(IntCC::SignedGreaterThan, up, hi);
            let under = self.b.ins().icmp_imm_s(IntCC::SignedLessThan, down, a.lo);
            let lo_v = self.iconst(a.lo);
            let hi_v = self.iconst(hi);
            let up = self.b.ins().select(over, lo_v, up);
            let down = self.b.ins().select(under, hi_v, down);
            let next = self.b.ins().select(dir, up, down);
            self.b.def_var(*var, next);
            carry = self.b.ins().select(dir, over, under);
            if i == last {
                row_wrapped = Some(carry);
            }
        }
        let mode = self.b.use_var(mode_var);
        let c64 = self.b.ins().uextend(types::I64, carry);
        let up = self.b.ins().iadd(mode, c64);
        let down = self.b.ins().isub(mode, c64);
        let next_mode = self.b.ins().select(forward, up, down);
        self.b.def_var(mode_var, next_mode);
        let one = self.iconst(1);
        let minus_one = self.iconst(-1);
        let inner_step = self.b.ins().select(inner_forward, one, minus_one);
        let delta = match row_wrapped {
            Some(wrapped) if rows => {
                let row = axes[last].count as i64;
                let jump_up = self.iconst(2 * row - 1);
                let jump_down = self.iconst(1 - 2 * row);
                let jump = self.b.ins().select(forward, jump_up, jump_down);
                self.b.ins().select(wrapped, jump, inner_step)
            }
            _ => inner_step,
        };
        let s = self.b.use_var(s_var);
        let s_new = self.b.ins().iadd(s, delta);
        self.b.def_var(s_var, s_new);
    }

    /// The Bellman update of a block: `bellman(read, values, policy, first, len, flags, err)`
    /// with flags bit 0 = in place (Gauss-Seidel), bit 1 = forward. With `rows` (the
    /// `bellman_rows` function, for blocks of whole rows) the rows are visited in the
    /// direction of `forward` and each row's states the other way.
    ///
    /// A loop over the block's states ([`Gen::bellman_entry`] sets it up): `head` counts the
    /// states, `body` dispatches on the mode to the mode's code ([`Gen::bellman_mode`]), which
    /// goes on to `store` ([`Gen::bellman_store`]) with the state's new value and choice, or to
    /// `fail` with the state and choice whose value is not finite ([`Gen::bellman_exits`]).
    fn bellman(&mut self, rows: bool) {
        let sw = self.bellman_entry(rows);

        self.b.switch_to_block(sw.head);
        let k = self.b.use_var(sw.k_var);
        let done = self
            .b
            .ins()
            .icmp(IntCC::UnsignedGreaterThanOrEqual, k, sw.len);
        self.b.ins().brif(done, sw.exit, &[], sw.body, &[]);

        self.b.switch_to_block(sw.body);
        let s = self.b.use_var(sw.s_var);
        let mode = self.b.use_var(sw.mode_var);
        let vars: Vec<Value> = sw.axis_vars.iter().map(|v| self.b.use_var(*v)).collect();
        let idx = self.b.ins().isub(s, sw.first);
        self.start_state(&sw);
        let mode_blocks = self.mode_dispatch(mode, sw.store);
        for (mi, mb) in mode_blocks.into_iter().enumerate() {
            self.bellman_mode(&sw, mi, mb, s, &vars);
        }

        self.bellman_store(&sw, idx, k);
        self.bellman_exits(&sw);
        self.b.seal_all_blocks();
    }

    /// The entry block of a Bellman function: its parameters, the sweep's directions, the
    /// odometer at the first state of the sweep order, the loop's variables and its blocks
    /// (the entry ends jumping to `head`).
    fn bellman_entry(&mut self, rows: bool) -> Sweep {
        let entry = self.b.create_block();
        self.b.append_block_params_for_function_params(entry);
        self.b.switch_to_block(entry);
        let params = self.b.block_params(entry).to_vec();
        let (read, values, policy, first, len, flags, err) = (
            params[0], params[1], params[2], params[3], params[4], params[5], params[6],
        );
        let (in_place, forward, inner_forward) = self.sweep_flags(flags, rows);
        // Successors within `first..first + gs_len` are read from this block's new values:
        // the whole block under Gauss-Seidel, none under Jacobi.
        let zero_len = self.iconst(0);
        let gs_len = self.b.ins().select(in_place, len, zero_len);
        // `values` indexed by state: values_base + 8 * s is state s's slot in this block.
        let first8 = self.b.ins().imul_imm_s(first, 8);
        let values_base = self.b.ins().isub(values, first8);
        // The states are visited with an odometer over the layout: decoded once here, then
        // stepped without division.
        let s0 = self.sweep_start(first, len, forward, rows);
        let (s_var, mode_var, axis_vars) = self.odometer_at(s0);
        let k_var = self.b.declare_var(types::I64);
        let maxc_var = self.b.declare_var(types::F64);
        let new_var = self.b.declare_var(types::F64);
        let arg_var = self.b.declare_var(types::I32);
        let bad_var = self.b.declare_var(types::I8);
        let zero = self.iconst(0);
        self.b.def_var(k_var, zero);
        let fz = self.fconst(0.0);
        self.b.def_var(maxc_var, fz);

        let head = self.b.create_block();
        let body = self.b.create_block();
        let store = self.b.create_block();
        let exit = self.b.create_block();
        let fail = self.b.create_block();
        self.b.append_block_param(fail, types::I64);
        self.b.append_block_param(fail, types::I64);
        self.b.ins().jump(head, &[]);
        Sweep {
            read,
            values,
            policy,
            first,
            len,
            err,
            forward,
            inner_forward,
            rows,
            gs_len,
            values_base,
            s_var,
            mode_var,
            axis_vars,
            k_var,
            maxc_var,
            new_var,
            arg_var,
            bad_var,
            head,
            body,
            store,
            exit,
            fail,
        }
    }

    /// The flags decoded: (in place, forward, forward along the last axis), each an i8.
    fn sweep_flags(&mut self, flags: Value, rows: bool) -> (Value, Value, Value) {
        let in_place = self.b.ins().band_imm_u(flags, 1);
        let in_place = self.b.ins().icmp_imm_s(IntCC::NotEqual, in_place, 0);
        let forward = self.b.ins().band_imm_u(flags, 2);
        let forward = self.b.ins().icmp_imm_s(IntCC::NotEqual, forward, 0);
        let inner_forward = if rows {
            self.b.ins().bxor_imm_u(forward, 1)
        } else {
            forward
        };
        (in_place, forward, inner_forward)
    }

    /// The first state of the sweep order over `first..first + len`.
    fn sweep_start(&mut self, first: Value, len: Value, forward: Value, rows: bool) -> Value {
        let last = self.b.ins().iadd_imm_s(len, -1);
        let last_s = self.b.ins().iadd(first, last);
        if rows {
            // Row orders start at the first row's last state, or at the last row's first.
            let row = self.ir.layout.axes.last().map_or(1, |a| a.count) as i64;
            let first_row_end = self.b.ins().iadd_imm_s(first, row - 1);
            let last_row_start = self.b.ins().iadd_imm_s(last_s, 1 - row);
            self.b.ins().select(forward, first_row_end, last_row_start)
        } else {
            self.b.ins().select(forward, first, last_s)
        }
    }

    /// The odometer's variables (state index, mode, axis values), set to state `s0` decoded.
    fn odometer_at(&mut self, s0: Value) -> (Variable, Variable, Vec<Variable>) {
        let (mode0, vars0) = self.decode(s0);
        let s_var = self.b.declare_var(types::I64);
        let mode_var = self.b.declare_var(types::I64);
        let axis_vars: Vec<_> = vars0
            .iter()
            .map(|_| self.b.declare_var(types::I64))
            .collect();
        self.b.def_var(s_var, s0);
        self.b.def_var(mode_var, mode0);
        for (v, x) in axis_vars.iter().zip(&vars0) {
            self.b.def_var(*v, *x);
        }
        (s_var, mode_var, axis_vars)
    }

    /// The objective's infeasible value (`+inf` when minimizing, `-inf` when maximizing).
    fn infeasible(&mut self) -> Value {
        self.fconst(match self.ir.sense {
            Sense::Minimize => f64::INFINITY,
            Sense::Maximize => f64::NEG_INFINITY,
        })
    }

    /// A state's best value and choice before any choice is seen: infeasible, no choice.
    fn start_state(&mut self, sw: &Sweep) {
        let infeasible = self.infeasible();
        let no_choice = self.b.ins().iconst(types::I32, i64::from(NO_CHOICE as i32));
        self.b.def_var(sw.new_var, infeasible);
        self.b.def_var(sw.arg_var, no_choice);
    }

    /// Branches on `mode` to one new block per mode (returned in mode order), or to `other`
    /// when it is none of them.
    fn mode_dispatch(&mut self, mode: Value, other: Block) -> Vec<Block> {
        let mode_blocks: Vec<Block> = self
            .ir
            .modes
            .iter()
            .map(|_| self.b.create_block())
            .collect();
        for (mi, mb) in mode_blocks.iter().enumerate() {
            let next = self.b.create_block();
            let is = self.b.ins().icmp_imm_s(IntCC::Equal, mode, mi as i64);
            self.b.ins().brif(is, *mb, &[], next, &[]);
            self.b.switch_to_block(next);
        }
        self.b.ins().jump(other, &[]);
        mode_blocks
    }

    /// Mode `mi`'s code in block `mb` for state `s` (variable values `vars`): a state that
    /// does not exist keeps the infeasible value, a target takes its terminal value, any
    /// other state the best of its mode's choices.
    fn bellman_mode(&mut self, sw: &Sweep, mi: usize, mb: Block, s: Value, vars: &[Value]) {
        let ir = self.ir;
        let m = &ir.modes[mi];
        self.b.switch_to_block(mb);
        let ex = self.expr(&m.exists, vars);
        let check_target = self.b.create_block();
        self.b.ins().brif(ex, check_target, &[], sw.store, &[]);
        self.b.switch_to_block(check_target);
        let t = self.expr(&m.target, vars);
        let term = self.b.create_block();
        let choices = self.b.create_block();
        self.b.ins().brif(t, term, &[], choices, &[]);

        self.b.switch_to_block(term);
        let tv = self.expr(&m.terminal, vars);
        let fin = self.finite(tv);
        let ok = self.b.create_block();
        let nc = self.iconst(i64::from(NO_CHOICE));
        self.b
            .ins()
            .brif(fin, ok, &[], sw.fail, &[s.into(), nc.into()]);
        self.b.switch_to_block(ok);
        self.b.def_var(sw.new_var, tv);
        self.b.ins().jump(sw.store, &[]);

        self.b.switch_to_block(choices);
        if ir.has_interpolated() {
            self.skip_held_infeasible(sw, s);
        }
        self.bellman_choices(sw, mi, s, vars);
    }

    /// In a model with interpolated choices, a state whose value at the start of the sweep is
    /// the infeasible value is outside the feasible set the runtime holds: it keeps that value
    /// (on to `store` with the infeasible value and no choice), so that a state updated
    /// earlier in the same block never looks feasible to the renormalized interpolation of a
    /// later one.
    fn skip_held_infeasible(&mut self, sw: &Sweep, s: Value) {
        let off = self.b.ins().ishl_imm_u(s, 3);
        let addr = self.b.ins().iadd(sw.read, off);
        let old = self
            .b
            .ins()
            .load(types::F64, MemFlagsData::trusted(), addr, 0);
        let infeasible = self.infeasible();
        let held = self.b.ins().fcmp(FloatCC::Equal, old, infeasible);
        let live = self.b.create_block();
        self.b.ins().brif(held, sw.store, &[], live, &[]);
        self.b.switch_to_block(live);
    }

    /// The best of mode `mi`'s choices at state `s`, into the best-value and choice
    /// variables; then on to `store`, or to `fail` when a choice failed.
    fn bellman_choices(&mut self, sw: &Sweep, mi: usize, s: Value, vars: &[Value]) {
        let clean = self.b.ins().iconst(types::I8, 0);
        self.b.def_var(sw.bad_var, clean);
        // Until a choice allowed everywhere has been seen, the best may still be "none".
        let mut maybe_none = true;
        let mut loaded = LoadedValues::default();
        // The choices' guards are tested one after the other in one chain of blocks, so what
        // a guard (or a choice allowed everywhere) computes serves every later choice.
        self.memo = Some(Numbering::default());
        self.conversion_fail = Some(sw.bad_var);
        for ci in self.ir.modes[mi].choices.clone() {
            loaded.local.clear();
            maybe_none = self.bellman_choice(sw, mi, ci, s, vars, maybe_none, &mut loaded);
        }
        self.conversion_fail = None;
        self.memo = None;
        // Which choice failed is found by the interpreter (see `update_block`).
        let seen = self.b.use_var(sw.bad_var);
        let unknown = self.iconst(i64::from(NO_CHOICE));
        self.b
            .ins()
            .brif(seen, sw.fail, &[s.into(), unknown.into()], sw.store, &[]);
    }

    /// Choice `ci` of mode `mi` at state `s`: when its guard holds, its Q-value replaces the
    /// best so far when better. `maybe_none` says whether the best may still be "none";
    /// returned updated.
    #[allow(clippy::too_many_arguments)]
    fn bellman_choice(
        &mut self,
        sw: &Sweep,
        mi: usize,
        ci: usize,
        s: Value,
        vars: &[Value],
        maybe_none: bool,
        loaded: &mut LoadedValues,
    ) -> bool {
        let ir = self.ir;
        let c = &ir.choices[ci];
        // A choice allowed everywhere gets no branch, so that the successors and value loads
        // it shares with other choices are computed once.
        let guarded = c.guard.kind != GExprKind::Bool(true);
        let cnext = self.b.create_block();
        if guarded {
            let g = self.expr(&c.guard, vars);
            let cbody = self.b.create_block();
            self.b.ins().brif(g, cbody, &[], cnext, &[]);
            self.b.switch_to_block(cbody);
            if let Some(m) = &mut self.memo {
                m.set_body(true);
            }
        }
        let (q, all_finite) = self.choice_q(sw, mi, c, s, vars, guarded, loaded);
        self.note_failure(sw, c, q, all_finite);
        if let Some(m) = &mut self.memo {
            m.set_body(false);
        }
        let first_everywhere = maybe_none && !guarded && ci == self.ir.modes[mi].choices.start;
        self.take_if_better(sw, ci, q, maybe_none, first_everywhere);
        self.b.ins().jump(cnext, &[]);
        self.b.switch_to_block(cnext);
        maybe_none && guarded
    }

    /// A choice's Q-value, `cost + discount * sum_b p_b * V(succ_b)`, and the i8 that is 1
    /// when its computed cost and probabilities are finite (and, with dynamic probabilities,
    /// nonnegative and summing to 1).
    #[allow(clippy::too_many_arguments)]
    fn choice_q(
        &mut self,
        sw: &Sweep,
        mi: usize,
        c: &ChoiceIr,
        s: Value,
        vars: &[Value],
        guarded: bool,
        loaded: &mut LoadedValues,
    ) -> (Value, Value) {
        let cost = self.expr(&c.cost, vars);
        // Constants are finite (the checker folds them with overflow checks), so only
        // computed costs and probabilities are tested.
        let all_finite = if c.cost.constant().is_some() {
            self.b.ins().iconst(types::I8, 1)
        } else {
            self.finite(cost)
        };
        let (acc, stays, all_finite) =
            self.expectation(sw, mi, c, s, vars, guarded, loaded, all_finite);
        let acc = match acc {
            Some(a) => a,
            None => self.fconst(0.0),
        };
        let q = self.discounted(cost, c.discount, acc);
        match stays {
            None => (q, all_finite),
            Some(stays) => (self.solve_stay(sw, c, s, cost, q, &stays), all_finite),
        }
    }

    /// `cost + discount * acc`; a discount of 1 is left out (multiplying by it is exact).
    fn discounted(&mut self, cost: Value, discount: f64, acc: Value) -> Value {
        let bacc = if discount == 1.0 {
            acc
        } else {
            let beta = self.fconst(discount);
            self.b.ins().fmul(beta, acc)
        };
        self.b.ins().fadd(cost, bacc)
    }

    /// A choice's Q-value with its branches back to the state itself solved for exactly, as
    /// [`hybridc_runtime::stay_solved`] defines it. `q` is the plain `cost + discount * acc`
    /// over every branch. Where a branch stays, `rest = cost + discount * acc` over the
    /// branches that leave, `stay` sums the probabilities of those that stay, and the value is
    /// `rest / (1 - discount * stay)` where `discount * stay` is below 1; where it is 1, the
    /// infeasible value when `rest` pays against the objective, else the plain `rest +
    /// discount * stay * V(s)`.
    ///
    /// Most states have no branch that stays, so the code branches around the solve: where
    /// none does, the value is `q` itself (bit for bit what the solve gives: the same sum,
    /// divided by 1), and neither the selects, the division nor the load of the state's own
    /// value is made. A choice with a branch that stays by construction takes the solve
    /// with no branch (its plain sum `q` is then never used, and not computed).
    fn solve_stay(
        &mut self,
        sw: &Sweep,
        c: &ChoiceIr,
        s: Value,
        cost: Value,
        q: Value,
        stays: &Stays,
    ) -> Value {
        if stays.always {
            return self.stay_solved(sw, c, s, cost, stays);
        }
        let solve = self.b.create_block();
        let done = self.b.create_block();
        let result = self.b.append_block_param(done, types::F64);
        self.b.ins().brif(stays.any, solve, &[], done, &[q.into()]);
        self.b.switch_to_block(solve);
        let solved = self.stay_solved(sw, c, s, cost, stays);
        self.b.ins().jump(done, &[solved.into()]);
        self.b.switch_to_block(done);
        result
    }

    /// The solve of [`Gen::solve_stay`] where some branch stays, in the current block.
    fn stay_solved(
        &mut self,
        sw: &Sweep,
        c: &ChoiceIr,
        s: Value,
        cost: Value,
        stays: &Stays,
    ) -> Value {
        let zero = self.fconst(0.0);
        // The sum over the branches that leave starts from its first term, as the
        // interpreter's does (adding 0 in place of a branch that stays gives the same sum).
        let mut acc: Option<Value> = None;
        let mut stay = zero;
        for &(contrib, p, own) in &stays.branches {
            let leave = self.b.ins().select(own, zero, contrib);
            acc = Some(match acc {
                Some(a) => self.b.ins().fadd(a, leave),
                None => leave,
            });
            let p_own = self.b.ins().select(own, p, zero);
            stay = self.b.ins().fadd(stay, p_own);
        }
        let rest = self.discounted(cost, c.discount, acc.unwrap_or(zero));
        let keep = if c.discount == 1.0 {
            stay
        } else {
            let beta = self.fconst(c.discount);
            self.b.ins().fmul(beta, stay)
        };
        let one = self.fconst(1.0);
        let left = self.b.ins().fsub(one, keep);
        let solved = self.b.ins().fdiv(rest, left);
        // The state's own value is loaded here, not shared with other choices: this block
        // does not dominate them.
        let addr = self.successor_value_addr(sw, s);
        let own = self
            .b
            .ins()
            .load(types::F64, MemFlagsData::trusted(), addr, 0);
        let own = self.b.ins().fmul(keep, own);
        let plain = self.b.ins().fadd(rest, own);
        let infeasible = self.infeasible();
        let against = self.b.ins().fmul(rest, infeasible);
        let against = self.b.ins().fcmp(FloatCC::GreaterThan, against, zero);
        let looped = self.b.ins().select(against, infeasible, plain);
        let below = self.b.ins().fcmp(FloatCC::LessThan, keep, one);
        self.b.ins().select(below, solved, looped)
    }

    /// The expected successor value `sum_b p_b * V(succ_b)` of a choice over the branches
    /// that leave the state (`None` without branches), the probability of those that stay
    /// (`None` for an interpolated step, whose sum keeps them), and `all_finite` with its
    /// probabilities' checks added.
    #[allow(clippy::too_many_arguments)]
    fn expectation(
        &mut self,
        sw: &Sweep,
        mi: usize,
        c: &ChoiceIr,
        s: Value,
        vars: &[Value],
        guarded: bool,
        loaded: &mut LoadedValues,
        mut all_finite: Value,
    ) -> (Option<Value>, Option<Stays>, Value) {
        if c.renormalized && !c.branches.is_empty() {
            let mean = self.renormalized_expectation(sw, mi, c, s, vars, guarded, loaded);
            return (Some(mean), None, all_finite);
        }
        // The sum starts from its first term (the interpreter sums the same way, skipping
        // the branches that stay; adding 0 in their place gives the same sum).
        let mut acc: Option<Value> = None;
        let mut stays = Stays {
            any: self.b.ins().iconst(types::I8, 0),
            always: false,
            branches: Vec::with_capacity(c.branches.len()),
        };
        let mut psum = self.fconst(0.0);
        let mut nonneg = self.b.ins().iconst(types::I8, 1);
        for br in &c.branches {
            let constant_p = br.probability.constant().map(|v| v.as_f64());
            let p = self.expr(&br.probability, vars);
            if constant_p.is_none() {
                let pf = self.finite(p);
                all_finite = self.b.ins().band(all_finite, pf);
            }
            let (v, own) = self.branch_value(sw, mi, br, s, vars, guarded, loaded);
            let pv = self.b.ins().fmul(p, v);
            let zero = self.fconst(0.0);
            // A zero-probability branch contributes nothing (not 0 * inf = NaN).
            let contrib = if constant_p.is_some_and(|c| c != 0.0) {
                pv
            } else {
                let pz = self.b.ins().fcmp(FloatCC::Equal, p, zero);
                self.b.ins().select(pz, zero, pv)
            };
            stays.any = self.b.ins().bor(stays.any, own);
            stays.always |= stays_by_construction(br, mi);
            stays.branches.push((contrib, p, own));
            acc = Some(match acc {
                Some(a) => self.b.ins().fadd(a, contrib),
                None => contrib,
            });
            if c.dynamic_probabilities {
                psum = self.b.ins().fadd(psum, p);
                let ge = self.b.ins().fcmp(FloatCC::GreaterThanOrEqual, p, zero);
                nonneg = self.b.ins().band(nonneg, ge);
            }
        }
        if c.dynamic_probabilities {
            let one = self.fconst(1.0);
            let d = self.b.ins().fsub(psum, one);
            let d = self.b.ins().fabs(d);
            let tol = self.fconst(1e-9);
            let close = self.b.ins().fcmp(FloatCC::LessThanOrEqual, d, tol);
            all_finite = self.b.ins().band(all_finite, close);
            all_finite = self.b.ins().band(all_finite, nonneg);
        }
        (acc, Some(stays), all_finite)
    }

    /// The expected successor value of an interpolated step, as
    /// [`hybridc_runtime::renormalized_mean`] defines it: the interpolation over the corners
    /// whose value is finite, renormalized by their weight, where that weight is positive
    /// (else the infeasible value); the plain sum, not
    /// divided, where every corner with a positive weight is finite. (Interpolation weights
    /// are finite and nonnegative by construction, so they need no checks.)
    #[allow(clippy::too_many_arguments)]
    fn renormalized_expectation(
        &mut self,
        sw: &Sweep,
        mi: usize,
        c: &ChoiceIr,
        s: Value,
        vars: &[Value],
        guarded: bool,
        loaded: &mut LoadedValues,
    ) -> Value {
        let zero = self.fconst(0.0);
        let inf = self.fconst(f64::INFINITY);
        let (mut num, mut den) = (zero, zero);
        let mut all = self.b.ins().iconst(types::I8, 1);
        for br in &c.branches {
            let p = self.expr(&br.probability, vars);
            let (v, _) = self.branch_value(sw, mi, br, s, vars, guarded, loaded);
            let mag = self.b.ins().fabs(v);
            let finite = self.b.ins().fcmp(FloatCC::LessThan, mag, inf);
            let pz = self.b.ins().fcmp(FloatCC::Equal, p, zero);
            let counts = self.b.ins().bor(finite, pz);
            all = self.b.ins().band(all, counts);
            // An infinite corner contributes nothing to either sum (not p * inf).
            let pv = self.b.ins().fmul(p, v);
            let term = self.b.ins().select(finite, pv, zero);
            let term = self.b.ins().select(pz, zero, term);
            num = self.b.ins().fadd(num, term);
            let w = self.b.ins().select(finite, p, zero);
            den = self.b.ins().fadd(den, w);
        }
        let infeasible = self.infeasible();
        let enough = self.b.ins().fcmp(FloatCC::GreaterThan, den, zero);
        let ratio = self.b.ins().fdiv(num, den);
        let partial = self.b.ins().select(enough, ratio, infeasible);
        self.b.ins().select(all, num, partial)
    }

    /// The value of a branch's successor and the i8 that is 1 where the successor is the state
    /// itself, loaded once per state and successor: the same
    /// successor under several choices is computed and loaded once (nothing is stored while
    /// a state's choices are evaluated). A value made inside a guarded choice is reused only
    /// within that choice, where its block dominates the use.
    #[allow(clippy::too_many_arguments)]
    fn branch_value(
        &mut self,
        sw: &Sweep,
        mi: usize,
        br: &BranchIr,
        s: Value,
        vars: &[Value],
        guarded: bool,
        loaded: &mut LoadedValues,
    ) -> (Value, Value) {
        let key = successor_key(&self.ir.names, br);
        if let Some(loaded) = loaded.get(&key) {
            return loaded;
        }
        let new: Vec<Value> = br.updates.iter().map(|u| self.expr(u, vars)).collect();
        let succ = self.successor(s, mi, br.to_mode, vars, &br.updates, &new);
        let addr = self.successor_value_addr(sw, succ);
        let v = self
            .b
            .ins()
            .load(types::F64, MemFlagsData::trusted(), addr, 0);
        let own = self.b.ins().icmp(IntCC::Equal, succ, s);
        if guarded {
            loaded.local.insert(key, (v, own));
        } else {
            loaded.shared.insert(key, (v, own));
        }
        (v, own)
    }

    /// The address of successor `succ`'s value: inside this block from `values` when in
    /// place, else from `read`.
    fn successor_value_addr(&mut self, sw: &Sweep, succ: Value) -> Value {
        let local = self.b.ins().isub(succ, sw.first);
        let use_local = self.b.ins().icmp(IntCC::UnsignedLessThan, local, sw.gs_len);
        let base = self.b.ins().select(use_local, sw.values_base, sw.read);
        let off = self.b.ins().ishl_imm_u(succ, 3);
        self.b.ins().iadd(base, off)
    }

    /// Remembers a failure of a choice (a NaN Q-value, or `all_finite` 0) in the failure
    /// variable.
    fn note_failure(&mut self, sw: &Sweep, c: &ChoiceIr, q: Value, all_finite: Value) {
        // A failure is remembered and reported after the last choice, so that the choices
        // need no branches between them. With a constant cost and constant probabilities
        // nothing can fail: constants are finite, and the values read are never NaN nor
        // infinite of the wrong sign (the runtime checks every value it stores), so the
        // Q-value cannot be NaN.
        let constant_choice = c.cost.constant().is_some()
            && c.branches
                .iter()
                .all(|b| b.probability.constant().is_some());
        if !constant_choice {
            let is_nan = self.b.ins().fcmp(FloatCC::Unordered, q, q);
            let okv = self.b.ins().bxor_imm_u(all_finite, 1);
            let bad = self.b.ins().bor(is_nan, okv);
            let seen = self.b.use_var(sw.bad_var);
            let seen = self.b.ins().bor(seen, bad);
            self.b.def_var(sw.bad_var, seen);
        }
    }

    /// Makes choice `ci` with Q-value `q` the best so far when it is better (or the best is
    /// still "none", when `maybe_none`); `first_everywhere`: it is the mode's first choice and
    /// allowed everywhere, so it is the best so far.
    fn take_if_better(
        &mut self,
        sw: &Sweep,
        ci: usize,
        q: Value,
        maybe_none: bool,
        first_everywhere: bool,
    ) {
        let best = self.b.use_var(sw.new_var);
        let arg = self.b.use_var(sw.arg_var);
        let cc = match self.ir.sense {
            Sense::Minimize => FloatCC::LessThan,
            Sense::Maximize => FloatCC::GreaterThan,
        };
        let ci32 = self.b.ins().iconst(types::I32, ci as i64);
        let (nb, na) = if first_everywhere {
            (q, ci32)
        } else {
            let better = self.b.ins().fcmp(cc, q, best);
            let take = if maybe_none {
                let none = self
                    .b
                    .ins()
                    .icmp_imm_s(IntCC::Equal, arg, i64::from(NO_CHOICE as i32));
                self.b.ins().bor(better, none)
            } else {
                better
            };
            (
                self.b.ins().select(take, q, best),
                self.b.ins().select(take, ci32, arg),
            )
        };
        self.b.def_var(sw.new_var, nb);
        self.b.def_var(sw.arg_var, na);
    }

    /// The `store` block: stores the state's new value and choice (at offset `idx` of the
    /// block), tracks the largest relative change, counts the state (`k` states before it)
    /// and steps the odometer; then back to `head`.
    fn bellman_store(&mut self, sw: &Sweep, idx: Value, k: Value) {
        let mem = MemFlagsData::trusted();
        self.b.switch_to_block(sw.store);
        let new = self.b.use_var(sw.new_var);
        let arg = self.b.use_var(sw.arg_var);
        let off = self.b.ins().imul_imm_s(idx, 8);
        let vaddr = self.b.ins().iadd(sw.values, off);
        let old = self.b.ins().load(types::F64, mem, vaddr, 0);
        self.b.ins().store(mem, new, vaddr, 0);
        let poff = self.b.ins().imul_imm_s(idx, 4);
        let paddr = self.b.ins().iadd(sw.policy, poff);
        self.b.ins().store(mem, arg, paddr, 0);
        let change = self.relative_change(new, old);
        let maxc = self.b.use_var(sw.maxc_var);
        let bigger = self.b.ins().fcmp(FloatCC::GreaterThan, change, maxc);
        let m2 = self.b.ins().select(bigger, change, maxc);
        self.b.def_var(sw.maxc_var, m2);
        let k1 = self.b.ins().iadd_imm_s(k, 1);
        self.b.def_var(sw.k_var, k1);
        self.advance(
            sw.forward,
            sw.inner_forward,
            sw.rows,
            sw.s_var,
            sw.mode_var,
            &sw.axis_vars,
        );
        self.b.ins().jump(sw.head, &[]);
    }

    /// `|new - old| / max(|new|, 1)`: 0 when they are equal, infinite when it is NaN.
    fn relative_change(&mut self, new: Value, old: Value) -> Value {
        let diff = self.b.ins().fsub(new, old);
        let diff = self.b.ins().fabs(diff);
        let an = self.b.ins().fabs(new);
        let one = self.fconst(1.0);
        let above = self.b.ins().fcmp(FloatCC::GreaterThan, an, one);
        let denom = self.b.ins().select(above, an, one);
        let rel = self.b.ins().fdiv(diff, denom);
        let inf = self.fconst(f64::INFINITY);
        let rel_nan = self.b.ins().fcmp(FloatCC::Unordered, rel, rel);
        let rel = self.b.ins().select(rel_nan, inf, rel);
        let same = self.b.ins().fcmp(FloatCC::Equal, new, old);
        let zero = self.fconst(0.0);
        self.b.ins().select(same, zero, rel)
    }

    /// The `exit` block (returns the largest relative change) and the `fail` block (writes
    /// the failing state and choice to `err` and returns NaN).
    fn bellman_exits(&mut self, sw: &Sweep) {
        let mem = MemFlagsData::trusted();
        self.b.switch_to_block(sw.exit);
        let m = self.b.use_var(sw.maxc_var);
        self.b.ins().return_(&[m]);

        self.b.switch_to_block(sw.fail);
        let fp = self.b.block_params(sw.fail).to_vec();
        self.b.ins().store(mem, fp[0], sw.err, 0);
        self.b.ins().store(mem, fp[1], sw.err, 8);
        let nan = self.fconst(f64::NAN);
        self.b.ins().return_(&[nan]);
    }

    /// `until(behavior, state, blocked, jumped, steps, time) -> 1 or 0`: whether behavior
    /// `behavior`'s condition holds at `state` after a step that was (or was not) blocked and
    /// made (or did not make) a jump, `steps` steps and `time` time into the behavior.
    fn until(&mut self) {
        let ir = self.ir;
        let entry = self.b.create_block();
        self.b.append_block_params_for_function_params(entry);
        self.b.switch_to_block(entry);
        let params = self.b.block_params(entry).to_vec();
        let (which, s, blocked, jumped, steps, time) = (
            params[0], params[1], params[2], params[3], params[4], params[5],
        );
        let (mode, vars) = self.decode(s);
        let blocked = self.b.ins().icmp_imm_s(IntCC::NotEqual, blocked, 0);
        let jumped = self.b.ins().icmp_imm_s(IntCC::NotEqual, jumped, 0);
        self.cond = Some(CondValues {
            blocked,
            jumped,
            steps,
            time,
            mode,
        });
        for (bi, b) in ir.behaviors.iter().enumerate() {
            let this = self.b.create_block();
            let other = self.b.create_block();
            let is = self.b.ins().icmp_imm_s(IntCC::Equal, which, bi as i64);
            self.b.ins().brif(is, this, &[], other, &[]);
            self.b.switch_to_block(this);
            let holds = self.expr(&b.until, &vars);
            let r = self.b.ins().uextend(types::I64, holds);
            self.b.ins().return_(&[r]);
            self.b.switch_to_block(other);
        }
        self.cond = None;
        let zero = self.iconst(0);
        self.b.ins().return_(&[zero]);
        self.b.seal_all_blocks();
    }

    /// The successor function (`sample == false`): every branch into the output arrays; or
    /// the sampler (`sample == true`): `sample(state, choice, u, out) -> status` picks the
    /// branch of `u` in [0, 1) by the rule of `behavior::pick` and writes `[successor, cost,
    /// discount, blocked]` to `out`. Both return -1 when the choice is not allowed and -2 on a
    /// non-finite cost or probability.
    fn successors(&mut self, sample: bool) {
        let ir = self.ir;
        let entry = self.b.create_block();
        self.b.append_block_params_for_function_params(entry);
        self.b.switch_to_block(entry);
        let params = self.b.block_params(entry).to_vec();
        let (s, choice) = (params[0], params[1]);
        let not_allowed = self.b.create_block();
        let failed = self.b.create_block();
        let (mode, vars) = self.decode(s);
        for (mi, m) in ir.modes.iter().enumerate() {
            let here = self.b.create_block();
            let next = self.b.create_block();
            let is = self.b.ins().icmp_imm_s(IntCC::Equal, mode, mi as i64);
            self.b.ins().brif(is, here, &[], next, &[]);
            self.b.switch_to_block(here);
            let ex = self.expr(&m.exists, &vars);
            let t = self.expr(&m.target, &vars);
            let nt = self.b.ins().bxor_imm_u(t, 1);
            let live = self.b.ins().band(ex, nt);
            let pick = self.b.create_block();
            self.b.ins().brif(live, pick, &[], not_allowed, &[]);
            self.b.switch_to_block(pick);
            // This mode's choices, then the steps of its `hold` behaviors.
            let own = m.choices.clone().map(|ci| (ci, &ir.choices[ci]));
            let hidden = ir
                .behavior_steps
                .iter()
                .enumerate()
                .filter(|(_, c)| c.mode == mi)
                .map(|(h, c)| (ir.choices.len() + h, c));
            for (ci, c) in own.chain(hidden) {
                let this = self.b.create_block();
                let other = self.b.create_block();
                let is_c = self.b.ins().icmp_imm_s(IntCC::Equal, choice, ci as i64);
                self.b.ins().brif(is_c, this, &[], other, &[]);
                self.b.switch_to_block(this);
                self.successors_of_choice(sample, &params, mi, c, &vars, [not_allowed, failed]);
                self.b.switch_to_block(other);
            }
            self.b.ins().jump(not_allowed, &[]);
            self.b.switch_to_block(next);
        }
        self.b.ins().jump(not_allowed, &[]);
        self.b.switch_to_block(not_allowed);
        let m1 = self.iconst(-1);
        self.b.ins().return_(&[m1]);
        self.b.switch_to_block(failed);
        let m2 = self.iconst(-2);
        self.b.ins().return_(&[m2]);
        self.b.seal_all_blocks();
    }

    /// The code of choice `c` (of mode `mi`) in the successor function or the sampler (see
    /// [`Gen::successors`], whose parameters are `params`): its guard, then every branch's
    /// successor written out, or the sampled one; it returns, or goes to `not_allowed` or
    /// `failed` (`exits`).
    fn successors_of_choice(
        &mut self,
        sample: bool,
        params: &[Value],
        mi: usize,
        c: &ChoiceIr,
        vars: &[Value],
        exits: [Block; 2],
    ) {
        let [not_allowed, failed] = exits;
        let s = params[0];
        let mem = MemFlagsData::trusted();
        // The guard's block dominates the body, so the choice's code is one scope.
        self.memo = Some(Numbering::default());
        // Only a choice that rounds a real to an int can fail that way: the others get no
        // variable and no test.
        let conversion = converts_a_real(c).then(|| {
            let var = self.b.declare_var(types::I8);
            let clean = self.b.ins().iconst(types::I8, 0);
            self.b.def_var(var, clean);
            var
        });
        self.conversion_fail = conversion;
        let g = self.expr(&c.guard, vars);
        let allowed = self.b.create_block();
        if let Some(var) = conversion {
            let guard_fine = self.b.create_block();
            let guard_failed = self.b.use_var(var);
            self.b
                .ins()
                .brif(guard_failed, failed, &[], guard_fine, &[]);
            self.b.switch_to_block(guard_fine);
        }
        self.b.ins().brif(g, allowed, &[], not_allowed, &[]);
        self.b.switch_to_block(allowed);
        let cost = self.expr(&c.cost, vars);
        let mut ok = self.finite(cost);
        let mut acc = self.fconst(0.0);
        let mut chosen = s;
        let mut chosen_blocked = self.b.ins().iconst(types::I8, 0);
        let mut have = self.b.ins().iconst(types::I8, 0);
        for (bi, br) in c.branches.iter().enumerate() {
            let p = self.expr(&br.probability, vars);
            let pf = self.finite(p);
            ok = self.b.ins().band(ok, pf);
            let new: Vec<Value> = br.updates.iter().map(|u| self.expr(u, vars)).collect();
            let (succ, blocked) =
                self.successor_and_blocked(s, mi, br.to_mode, vars, &br.updates, &new);
            if sample {
                // take = p > 0 && (nothing chosen yet || acc <= u)
                let zero = self.fconst(0.0);
                let positive = self.b.ins().fcmp(FloatCC::GreaterThan, p, zero);
                let below = self.b.ins().fcmp(FloatCC::LessThanOrEqual, acc, params[2]);
                let none = self.b.ins().bxor_imm_u(have, 1);
                let either = self.b.ins().bor(none, below);
                let take = self.b.ins().band(positive, either);
                chosen = self.b.ins().select(take, succ, chosen);
                chosen_blocked = self.b.ins().select(take, blocked, chosen_blocked);
                have = self.b.ins().bor(have, take);
                acc = self.b.ins().fadd(acc, p);
            } else {
                let (out_idx, out_p, out_blocked) = (params[2], params[3], params[5]);
                self.b.ins().store(mem, blocked, out_blocked, bi as i32);
                self.b.ins().store(mem, succ, out_idx, (bi * 8) as i32);
                self.b.ins().store(mem, p, out_p, (bi * 8) as i32);
            }
        }
        let beta = self.fconst(c.discount);
        let result = if sample {
            let out = params[3];
            self.b.ins().store(mem, chosen, out, 0);
            self.b.ins().store(mem, cost, out, 8);
            self.b.ins().store(mem, beta, out, 16);
            let b64 = self.b.ins().uextend(types::I64, chosen_blocked);
            self.b.ins().store(mem, b64, out, 24);
            self.iconst(0)
        } else {
            let out_step = params[4];
            self.b.ins().store(mem, cost, out_step, 0);
            self.b.ins().store(mem, beta, out_step, 8);
            self.iconst(c.branches.len() as i64)
        };
        self.memo = None;
        self.conversion_fail = None;
        if let Some(var) = conversion {
            let converted = self.b.use_var(var);
            let converted_fine = self.b.ins().bxor_imm_u(converted, 1);
            ok = self.b.ins().band(ok, converted_fine);
        }
        let done = self.b.create_block();
        self.b.ins().brif(ok, done, &[], failed, &[]);
        self.b.switch_to_block(done);
        self.b.ins().return_(&[result]);
    }
}

/// Whether choice `c` rounds a real to an int anywhere (`floor`, `ceil`, `round` of a real in
/// its guard, cost, probabilities or updates), which fails where the real is not finite.
fn converts_a_real(c: &ChoiceIr) -> bool {
    // Shared nodes (a flow step's end point in every interpolation weight) are visited once.
    fn within(e: &GExpr, seen: &mut std::collections::HashSet<*const GExpr>) -> bool {
        if !seen.insert(e as *const GExpr) {
            return false;
        }
        let here = matches!(
            &e.kind,
            GExprKind::Call(Func::Floor | Func::Ceil | Func::Round, args)
                if args.first().is_some_and(|a| a.ty == Type::Real)
        );
        here || e.kind.children().into_iter().any(|a| within(a, seen))
    }
    let mut seen = std::collections::HashSet::new();
    within(&c.guard, &mut seen)
        || within(&c.cost, &mut seen)
        || c.branches.iter().any(|b| {
            within(&b.probability, &mut seen) || b.updates.iter().any(|u| within(u, &mut seen))
        })
}

/// Whether a branch of a choice in mode `mi` lands on the state itself by construction: it
/// stays in the mode and every update is the variable itself (the successor is then `s`,
/// [`Gen::successor_checked`]).
fn stays_by_construction(br: &BranchIr, mi: usize) -> bool {
    br.to_mode == mi
        && br
            .updates
            .iter()
            .enumerate()
            .all(|(i, u)| matches!(u.kind, GExprKind::State(Coord(j)) if j == i))
}

/// A key naming a branch's successor: its mode and the printed new values.
fn successor_key(names: &Names, br: &BranchIr) -> String {
    let ups: Vec<String> = br
        .updates
        .iter()
        .map(|u| hybridc_ir::expr::print_expr(names, u))
        .collect();
    format!("{}:{}", br.to_mode, ups.join(";"))
}

/// The constant `c` when `update` is `x + c` or `x - c` of variable `var` itself.
fn constant_step(update: &GExpr, var: usize) -> Option<i64> {
    match &update.kind {
        GExprKind::Binary(op @ (BinOp::Add | BinOp::Sub), a, b) => match (&a.kind, &b.kind) {
            (GExprKind::State(Coord(i)), GExprKind::Int(c)) if *i == var => {
                Some(if *op == BinOp::Add {
                    *c
                } else {
                    c.checked_neg()?
                })
            }
            (GExprKind::Int(c), GExprKind::State(Coord(i))) if *i == var && *op == BinOp::Add => {
                Some(*c)
            }
            _ => None,
        },
        _ => None,
    }
}
