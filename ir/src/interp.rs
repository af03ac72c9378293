//! The reference interpreter of the kernel IR: the oracle the JIT is tested against, and the
//! explainer of run-time failures.
//!
//! Input: a [`KernelIr`]. Output: an implementation of the runtime's [`Model`] trait that
//! evaluates the IR's expressions directly, and [`Interpreter::explain`], which finds the
//! expression that produced a NaN or a bad probability at a state.
//! Invariants: the semantics are those of `eval.rs` under `Arith::Wrapping`, exactly what the
//! compiled kernels do; the choice order, tie-breaking (lowest index) and relative change are
//! those documented on the runtime's `Model::update_block`.

use crate::eval::{self, Arith};
use crate::expr::{Coord, GExpr, GExprKind, GridSpace, Memo, Sub, Value, print_expr};
use crate::kernel::{ChoiceKind, KernelIr, Names};
use crate::span::Span;
use hybridc_runtime::{
    Model, ModelError, NO_CHOICE, Objective, Step, discounted, relative_change, renormalized_mean,
    stay_solved,
};

/// Evaluates the kernel IR directly.
pub struct Interpreter {
    ir: KernelIr,
}

/// The condition terms of a behavior's `until`, after one of its steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conditions {
    /// The step was blocked.
    pub blocked: bool,
    /// The step made a jump.
    pub jumped: bool,
    /// Steps taken so far (this one included).
    pub steps: i64,
    /// Time elapsed so far (one unit per discrete step).
    pub time: f64,
    /// The mode now.
    pub mode: usize,
}

/// Evaluates an expression with the given state variable values.
pub fn eval_expr(e: &GExpr, vars: &[i64]) -> Result<Value, String> {
    eval_in(e, vars, None)
}

/// Evaluates an expression with the given state variable values and, for behavior
/// conditions, the condition terms.
pub fn eval_in(e: &GExpr, vars: &[i64], cond: Option<&Conditions>) -> Result<Value, String> {
    eval_memo(e, vars, cond, &mut Memo::new())
}

/// [`eval_in`], with the values of the shared nodes evaluated so far in `memo` (a `let` used
/// twice is evaluated once).
fn eval_memo(
    e: &GExpr,
    vars: &[i64],
    cond: Option<&Conditions>,
    memo: &mut Memo<Result<Value, String>>,
) -> Result<Value, String> {
    let mut rec = |x: &Sub<GridSpace>| memo.get(x, |memo, x| eval_memo(x, vars, cond, memo));
    Ok(match &e.kind {
        GExprKind::Int(v) => Value::Int(*v),
        GExprKind::Real(v) => Value::Real(*v),
        GExprKind::Bool(v) => Value::Bool(*v),
        GExprKind::State(Coord(i)) => Value::Int(vars[*i]),
        GExprKind::ToReal(a) => Value::Real(rec(a)?.as_f64()),
        GExprKind::Unary(op, a) => eval::unary(*op, rec(a)?, Arith::Wrapping).map_err(|e| e.0)?,
        GExprKind::Binary(op, a, b) => {
            let x = rec(a)?;
            let y = rec(b)?;
            eval::binary(*op, x, y, Arith::Wrapping).map_err(|e| e.0)?
        }
        GExprKind::If(c, a, b) => match rec(c)? {
            Value::Bool(true) => rec(a)?,
            _ => rec(b)?,
        },
        GExprKind::Call(f, args) => {
            let vals = args.iter().map(&mut rec).collect::<Result<Vec<_>, _>>()?;
            eval::call(*f, &vals, Arith::Wrapping).map_err(|e| e.0)?
        }
        GExprKind::Blocked
        | GExprKind::Jumped
        | GExprKind::Steps
        | GExprKind::Time
        | GExprKind::InMode(_) => {
            let Some(c) = cond else {
                return Err("a behavior condition term outside a behavior".into());
            };
            match &e.kind {
                GExprKind::Blocked => Value::Bool(c.blocked),
                GExprKind::Jumped => Value::Bool(c.jumped),
                GExprKind::Steps => Value::Int(c.steps),
                GExprKind::Time => Value::Real(c.time),
                GExprKind::InMode(m) => Value::Bool(c.mode == *m),
                _ => Value::Bool(false),
            }
        }
        GExprKind::Control(_) => return Err("a control outside a flow".into()),
    })
}

fn truth(e: &GExpr, vars: &[i64]) -> Result<bool, String> {
    Ok(matches!(eval_expr(e, vars)?, Value::Bool(true)))
}

fn number(e: &GExpr, vars: &[i64]) -> Result<f64, String> {
    Ok(eval_expr(e, vars)?.as_f64())
}

fn int(e: &GExpr, vars: &[i64]) -> Result<i64, String> {
    match eval_expr(e, vars)? {
        Value::Int(v) => Ok(v),
        v => Ok(v.as_f64() as i64),
    }
}

/// The states of `ir` that exist (not forbidden, inside their mode's invariant), in order
/// (a state whose condition cannot be evaluated does not exist).
pub fn existing_states(ir: &KernelIr) -> Vec<usize> {
    (0..ir.layout.num_states as usize)
        .filter(|&s| {
            let (mode, vars) = ir.layout.decode(s as u64);
            truth(&ir.modes[mode].exists, &vars).unwrap_or(false)
        })
        .collect()
}

/// The start states among `existing`, in order: where the mode's start set holds (every
/// state of a model without a `start` line).
pub fn start_states(ir: &KernelIr, existing: &[usize]) -> Vec<usize> {
    existing
        .iter()
        .copied()
        .filter(|&s| {
            let (mode, vars) = ir.layout.decode(s as u64);
            start_holds(ir, mode, &vars)
        })
        .collect()
}

/// Whether a `start` of `mode` holds at the grid point `vars` (whether or not it exists).
pub fn start_holds(ir: &KernelIr, mode: usize, vars: &[i64]) -> bool {
    truth(&ir.modes[mode].start, vars).unwrap_or(false)
}

/// One evaluated choice: cost, discount and (successor, probability) pairs.
type Evaluated = (f64, f64, Vec<(usize, f64, bool)>);

impl Interpreter {
    /// Wraps the IR.
    pub fn new(ir: KernelIr) -> Interpreter {
        Interpreter { ir }
    }

    /// The IR interpreted.
    pub fn ir(&self) -> &KernelIr {
        &self.ir
    }

    fn err(&self, state: usize, choice: Option<u32>, message: String) -> ModelError {
        ModelError {
            state,
            choice,
            message,
            source: None,
        }
    }

    /// [`Interpreter::err`] pointing at the source text of `span` (none for a built node).
    fn err_at(&self, state: usize, choice: Option<u32>, message: String, span: Span) -> ModelError {
        let mut e = self.err(state, choice, message);
        if span != Span::default() {
            e.source = Some((span.start, span.end));
        }
        e
    }

    fn exists(&self, mode: usize, vars: &[i64]) -> Result<bool, String> {
        truth(&self.ir.modes[mode].exists, vars)
    }

    /// Successors of `(state, choice)` with, for each branch, whether it was blocked.
    pub fn successors_blocked(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64, bool)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        if !self.state_exists(state)? || self.terminal_value(state)?.is_some() {
            return Ok(None);
        }
        match self.evaluate(state, choice as usize)? {
            None => Ok(None),
            Some((cost, discount, succ)) => {
                out.extend(succ);
                Ok(Some(Step { cost, discount }))
            }
        }
    }

    /// Whether the state is a start state: it exists and its mode's start set holds there.
    pub fn is_start(&self, state: usize) -> Result<bool, ModelError> {
        let (mode, vars) = self.ir.layout.decode(state as u64);
        Ok(self.state_exists(state)?
            && truth(&self.ir.modes[mode].start, &vars).map_err(|m| self.err(state, None, m))?)
    }

    /// The states that exist (not forbidden, inside their mode's invariant), in order.
    pub fn existing_states(&self) -> Vec<usize> {
        existing_states(&self.ir)
    }

    /// The start states among `existing`, in order (all of them without a `start` line).
    pub fn start_states(&self, existing: &[usize]) -> Vec<usize> {
        start_states(&self.ir, existing)
    }

    /// Whether the state exists (not forbidden, inside its mode's invariant).
    pub fn state_exists(&self, state: usize) -> Result<bool, ModelError> {
        let (mode, vars) = self.ir.layout.decode(state as u64);
        self.exists(mode, &vars)
            .map_err(|m| self.err(state, None, m))
    }

    /// Evaluates choice `c` at `state` (which must exist and not be a target); `None` when
    /// the choice is not allowed there.
    fn evaluate(&self, state: usize, c: usize) -> Result<Option<Evaluated>, ModelError> {
        let ir = &self.ir;
        let (mode, vars) = ir.layout.decode(state as u64);
        let Some(choice) = ir.choice(c) else {
            return Ok(None);
        };
        if choice.mode != mode {
            return Ok(None);
        }
        // A failure names the expression that is not a finite number where it can (an int of
        // NaN in an update, a remainder by 0), else says what failed.
        let fail = |m: String| {
            self.find_cause(state, Some(c as u32))
                .unwrap_or_else(|| self.err(state, Some(c as u32), m))
        };
        if !truth(&choice.guard, &vars).map_err(fail)? {
            return Ok(None);
        }
        let cost = number(&choice.cost, &vars).map_err(fail)?;
        let mut succ = Vec::with_capacity(choice.branches.len());
        let mut total = 0.0;
        for b in &choice.branches {
            let p = number(&b.probability, &vars).map_err(fail)?;
            let new: Vec<i64> = b
                .updates
                .iter()
                .map(|u| int(u, &vars))
                .collect::<Result<_, _>>()
                .map_err(fail)?;
            let (target, blocked) = match ir.layout.encode(b.to_mode, &new) {
                Some(t) if self.exists(b.to_mode, &new).map_err(fail)? => (t as usize, false),
                _ => (state, true),
            };
            total += p;
            succ.push((target, p, blocked));
        }
        if choice.dynamic_probabilities
            && (!(total - 1.0).abs().le(&1e-9) || succ.iter().any(|(_, p, _)| *p < 0.0))
        {
            return Err(self.explain(state, Some(c as u32)));
        }
        if !cost.is_finite() || succ.iter().any(|(_, p, _)| !p.is_finite()) {
            return Err(self.explain(state, Some(c as u32)));
        }
        Ok(Some((cost, choice.discount, succ)))
    }

    fn terminal_value(&self, state: usize) -> Result<Option<f64>, ModelError> {
        let (mode, vars) = self.ir.layout.decode(state as u64);
        let m = &self.ir.modes[mode];
        let fail = |msg: String| self.err(state, None, msg);
        if !self.exists(mode, &vars).map_err(fail)? || !truth(&m.target, &vars).map_err(fail)? {
            return Ok(None);
        }
        let v = number(&m.terminal, &vars).map_err(fail)?;
        if !v.is_finite() {
            return Err(self.explain(state, None));
        }
        Ok(Some(v))
    }

    /// Explains a failure at a state: names the first expression whose value is not a finite
    /// number, or the probabilities that do not sum to 1.
    pub fn explain(&self, state: usize, choice: Option<u32>) -> ModelError {
        let at = self.ir.layout.state_name(state as u64);
        self.find_cause(state, choice).unwrap_or_else(|| {
            self.err(
                state,
                choice,
                format!("a value is not a finite number at {at}"),
            )
        })
    }

    /// The cause [`Interpreter::explain`] names, `None` where it finds none: the terminal
    /// value, then the choice's cost, probabilities, guard and updates (the first with a
    /// sub-expression that is not a finite number), or its probabilities' sum; without a
    /// choice, every choice of the state's mode in turn.
    fn find_cause(&self, state: usize, choice: Option<u32>) -> Option<ModelError> {
        let ir = &self.ir;
        let (mode, vars) = ir.layout.decode(state as u64);
        let at = ir.layout.state_name(state as u64);
        let m = &ir.names;
        // The innermost sub-expression that is not a finite number (its operands are): the
        // one that produced it, such as `sqrt((x - 0.5))`.
        // A shared node is searched once (`found`) and evaluated once (`values`).
        type Found = Option<(String, Span)>;
        fn origin(
            m: &Names,
            e: &GExpr,
            vars: &[i64],
            found: &mut Memo<Found>,
            values: &mut Memo<Result<Value, String>>,
        ) -> Found {
            for c in e.kind.children() {
                let inner = found.get(c, |found, c| origin(m, c, vars, found, values));
                if inner.is_some() {
                    return inner;
                }
            }
            match eval_memo(e, vars, None, values) {
                Ok(Value::Real(v)) if !v.is_finite() => Some((print_expr(m, e), e.span)),
                _ => None,
            }
        }
        let bad = |e: &GExpr| origin(m, e, &vars, &mut Memo::new(), &mut Memo::new());
        // With a source span the diagnostic shows the user's expression; without one (a node
        // lowering built) the message quotes the lowered one.
        let quoted = |(text, span): &(String, Span)| {
            if *span == Span::default() {
                format!(": `{text}`")
            } else {
                String::new()
            }
        };
        let mode_ir = &ir.modes[mode];
        if let Some(e) = bad(&mode_ir.terminal) {
            let msg = format!(
                "the terminal value is not a finite number at {at}{}",
                quoted(&e)
            );
            return Some(self.err_at(state, choice, msg, e.1));
        }
        if let Some(ch) = choice.and_then(|c| ir.choice(c as usize)) {
            if let Some(e) = bad(&ch.cost) {
                let msg = format!(
                    "the cost of `{}` is not a finite number at {at}{}",
                    ch.name,
                    quoted(&e)
                );
                return Some(self.err_at(state, choice, msg, e.1));
            }
            let mut total = 0.0;
            for b in &ch.branches {
                if let Some(e) = bad(&b.probability) {
                    let msg = if ch.kind == ChoiceKind::Flow {
                        format!(
                            "the flow step `{}` is not a finite number at {at}{}",
                            ch.name,
                            quoted(&e)
                        )
                    } else {
                        format!(
                            "a probability of `{}` is not a finite number at {at}{}",
                            ch.name,
                            quoted(&e)
                        )
                    };
                    return Some(self.err_at(state, choice, msg, e.1));
                }
                let p = number(&b.probability, &vars).unwrap_or(f64::NAN);
                if p < 0.0 {
                    return Some(self.err(
                        state,
                        choice,
                        format!(
                            "the probability `{}` of `{}` is {} at {at}",
                            print_expr(m, &b.probability),
                            ch.name,
                            crate::num::Precision::Readable.show(p)
                        ),
                    ));
                }
                total += p;
            }
            if (total - 1.0).abs() > 1e-9 {
                return Some(self.err(
                    state,
                    choice,
                    format!(
                        "the probabilities of `{}` sum to {}, not 1, at {at}",
                        ch.name,
                        crate::num::Precision::Readable.show(total)
                    ),
                ));
            }
            if let Some(e) = bad(&ch.guard) {
                let msg = format!(
                    "the guard of `{}` is not a finite number at {at}{}",
                    ch.name,
                    quoted(&e)
                );
                return Some(self.err_at(state, choice, msg, e.1));
            }
            for b in &ch.branches {
                if let Some(e) = b.updates.iter().find_map(&bad) {
                    let msg = format!(
                        "an update of `{}` is not a finite number at {at}{}",
                        ch.name,
                        quoted(&e)
                    );
                    return Some(self.err_at(state, choice, msg, e.1));
                }
            }
        }
        if choice.is_none() {
            let mode = &ir.modes[mode];
            return mode
                .choices
                .clone()
                .find_map(|c| self.find_cause(state, Some(c as u32)));
        }
        None
    }
}

impl Model for Interpreter {
    fn num_states(&self) -> usize {
        self.ir.layout.num_states as usize
    }

    fn num_choices(&self) -> usize {
        self.ir.choices.len()
    }

    fn objective(&self) -> Objective {
        match self.ir.sense {
            crate::ops::Sense::Minimize => Objective::Minimize,
            crate::ops::Sense::Maximize => Objective::Maximize,
        }
    }

    fn terminal(&self, state: usize) -> Option<f64> {
        self.terminal_value(state).ok().flatten()
    }

    fn successors(
        &self,
        state: usize,
        choice: u32,
        out: &mut Vec<(usize, f64)>,
    ) -> Result<Option<Step>, ModelError> {
        out.clear();
        // The steps of `hold` behaviors are not choices of their own.
        if choice as usize >= self.ir.choices.len()
            || !self.state_exists(state)?
            || self.terminal_value(state)?.is_some()
        {
            return Ok(None);
        }
        match self.evaluate(state, choice as usize)? {
            None => Ok(None),
            Some((cost, discount, succ)) => {
                out.extend(succ.into_iter().map(|(t, p, _)| (t, p)));
                Ok(Some(Step { cost, discount }))
            }
        }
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
        let n = values.len();
        let order = |k: usize| if forward { k } else { n - 1 - k };
        self.sweep_block(first, read, values, policy, in_place, &order)
    }

    fn row_len(&self) -> usize {
        self.ir.row_len()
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
        let (n, row) = (values.len(), self.row_len());
        if !(first.is_multiple_of(row) && n.is_multiple_of(row)) {
            return self.update_block(first, read, values, policy, in_place, rows_forward);
        }
        let rows = n / row;
        // The same order as the compiled kernel's: rows one way, each row the other.
        let order = |k: usize| {
            let (r, j) = (k / row, k % row);
            if rows_forward {
                r * row + (row - 1 - j)
            } else {
                (rows - 1 - r) * row + j
            }
        };
        self.sweep_block(first, read, values, policy, in_place, &order)
    }

    fn renormalized(&self, choice: u32) -> bool {
        self.ir
            .choice(choice as usize)
            .is_some_and(|c| c.renormalized)
    }

    fn choice_name(&self, choice: u32) -> String {
        self.ir
            .choice(choice as usize)
            .map_or_else(|| format!("choice {choice}"), |c| c.name.clone())
    }

    fn state_name(&self, state: usize) -> String {
        self.ir.layout.state_name(state as u64)
    }
}

impl Interpreter {
    /// One Bellman update of a block, visiting its `k`-th state at offset `order(k)`.
    fn sweep_block(
        &self,
        first: usize,
        read: &[f64],
        values: &mut [f64],
        policy: &mut [u32],
        in_place: bool,
        order: &dyn Fn(usize) -> usize,
    ) -> Result<f64, ModelError> {
        let objective = self.objective();
        let n = values.len();
        let mut max_change: f64 = 0.0;
        let held = self.ir.has_interpolated();
        for k in 0..n {
            let k = order(k);
            let s = first + k;
            let (new, choice) = if !self.state_exists(s)? {
                (objective.infeasible(), NO_CHOICE)
            } else if let Some(t) = self.terminal_value(s)? {
                (t, NO_CHOICE)
            } else if held && read[s] == objective.infeasible() {
                // Outside the feasible set the runtime holds, as in the compiled kernel.
                (objective.infeasible(), NO_CHOICE)
            } else {
                let (mode, _) = self.ir.layout.decode(s as u64);
                let mut best = objective.infeasible();
                let mut arg = NO_CHOICE;
                for c in self.ir.modes[mode].choices.clone() {
                    let Some((cost, beta, succ)) = self.evaluate(s, c)? else {
                        continue;
                    };
                    let value = |t: usize| {
                        if in_place && t >= first && t < first + n {
                            values[t - first]
                        } else {
                            read[t]
                        }
                    };
                    let q = if self.ir.choices[c].renormalized {
                        let mean = renormalized_mean(
                            succ.iter().map(|&(t, p, _)| (p, value(t))),
                            objective.infeasible(),
                        );
                        discounted(cost, beta, mean)
                    } else {
                        let step = Step {
                            cost,
                            discount: beta,
                        };
                        let succ = succ.iter().map(|&(t, p, _)| (t, p));
                        stay_solved(s, step, objective.infeasible(), succ, value)
                    };
                    if q.is_nan() {
                        return Err(self.err(
                            s,
                            Some(c as u32),
                            format!(
                                "the value of `{}` is not a number at {}",
                                self.ir.choices[c].name,
                                self.state_name(s)
                            ),
                        ));
                    }
                    if arg == NO_CHOICE || objective.better(q, best) {
                        best = q;
                        arg = c as u32;
                    }
                }
                (best, arg)
            };
            let old = values[k];
            let change = relative_change(new, old);
            max_change = max_change.max(change);
            values[k] = new;
            policy[k] = choice;
        }
        Ok(max_change)
    }
}
