//! Typed expressions in two spaces: the checked model's, over the *values* of state
//! variables, and the kernel IR's, over the *grid coordinates* of states.
//!
//! Input: built by the checker (value space, [`TExpr`]) and by lowering (grid space,
//! [`GExpr`]). Output: read by every later stage; printed by [`print_expr`].
//! Invariants: an expression's `ty` is what it evaluates to (int operands of real operations
//! are wrapped in [`ExprKind::ToReal`]). The two spaces differ only in what a state-variable
//! node means, and that difference is in the type: [`TExprKind::State`] holds a `usize` (the
//! variable's value), [`GExprKind::State`] a [`Coord`] (the state's coordinate on the variable's
//! axis: the value itself for an int variable, the grid index `0..points` for a real one).
//! Lowering is the one place that turns the first into the second; an evaluator of one space
//! does not accept the other.
//!
//! Expressions are DAGs: a node's operands are shared pointers ([`Sub`]), so that a use of a
//! `let` is its value's node again, not a copy, and an expression is as large as its text.
//! Every walk that computes something per node remembers the result of a shared node (one
//! whose pointer is held more than once) in a [`Memo`], so that it stays linear in the nodes
//! of the DAG however often they are reached; a walk that builds an expression from another
//! maps a shared node to one shared node, so the sharing survives lowering and codegen.

use crate::ops::{BinOp, UnOp, format_real};
use crate::span::Span;
use std::collections::HashMap;
use std::fmt::{Debug, Write};
use std::sync::Arc;

/// The value types of the language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type {
    /// 64-bit signed integer.
    Int,
    /// 64-bit float.
    Real,
    /// Boolean.
    Bool,
}

impl Type {
    /// The type's name as written in the language.
    pub fn name(self) -> &'static str {
        match self {
            Type::Int => "int",
            Type::Real => "real",
            Type::Bool => "bool",
        }
    }
}

/// The built-in functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Func {
    /// `abs(x)`
    Abs,
    /// `min(a, b)`
    Min,
    /// `max(a, b)`
    Max,
    /// `sqrt(x)`
    Sqrt,
    /// `exp(x)`
    Exp,
    /// `ln(x)`
    Ln,
    /// `sin(x)`
    Sin,
    /// `cos(x)`
    Cos,
    /// `tan(x)`
    Tan,
    /// `atan2(y, x)`
    Atan2,
    /// `tanh(x)`
    Tanh,
    /// `floor(x)`: int
    Floor,
    /// `ceil(x)`: int
    Ceil,
    /// `round(x)`: int, halves away from zero
    Round,
    /// `clamp(x, lo, hi)`
    Clamp,
    /// `sign(x)`: -1, 0 or 1 of x's type
    Sign,
}

impl Func {
    /// Every function with its name and argument count.
    pub const ALL: [(Func, &'static str, usize); 16] = [
        (Func::Abs, "abs", 1),
        (Func::Min, "min", 2),
        (Func::Max, "max", 2),
        (Func::Sqrt, "sqrt", 1),
        (Func::Exp, "exp", 1),
        (Func::Ln, "ln", 1),
        (Func::Sin, "sin", 1),
        (Func::Cos, "cos", 1),
        (Func::Tan, "tan", 1),
        (Func::Atan2, "atan2", 2),
        (Func::Tanh, "tanh", 1),
        (Func::Floor, "floor", 1),
        (Func::Ceil, "ceil", 1),
        (Func::Round, "round", 1),
        (Func::Clamp, "clamp", 3),
        (Func::Sign, "sign", 1),
    ];

    /// The function's name.
    pub fn name(self) -> &'static str {
        Func::ALL
            .iter()
            .find(|(f, _, _)| *f == self)
            .map_or("?", |(_, n, _)| n)
    }
}

/// Which space an expression lives in: what its state-variable nodes refer to.
pub trait Space: Clone + Copy + Debug + PartialEq + 'static {
    /// The payload of a state-variable node.
    type StateRef: Clone + Copy + Debug + PartialEq;
    /// The variable's index in declaration order.
    fn var(r: Self::StateRef) -> usize;
}

/// The checked model's space: a state-variable node is the variable's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ValueSpace;

impl Space for ValueSpace {
    type StateRef = usize;
    fn var(r: usize) -> usize {
        r
    }
}

/// The kernel IR's space: a state-variable node is the state's coordinate on that axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridSpace;

/// The coordinate of a state on the axis of variable `.0`: its value for an int variable, its
/// grid index for a real one (the grid point is `lo + step * index`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Coord(pub usize);

impl Space for GridSpace {
    type StateRef = Coord;
    fn var(r: Coord) -> usize {
        r.0
    }
}

/// A typed expression in space `S`.
#[derive(Clone, Debug)]
pub struct Expr<S: Space> {
    /// What it computes.
    pub kind: ExprKind<S>,
    /// Its type.
    pub ty: Type,
    /// The source text it came from (for a `let`, the use site; default for built nodes).
    pub span: Span,
}

/// Structural equality (spans included); a node is equal to itself without a walk, so that
/// comparing an expression with a copy of it is linear in its DAG.
impl<S: Space> PartialEq for Expr<S> {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self, other)
            || (self.ty == other.ty && self.span == other.span && self.kind == other.kind)
    }
}

/// An operand: a shared pointer to a node, so that one value may be the operand of many
/// nodes (a `let` used twice) without being copied.
pub type Sub<S> = Arc<Expr<S>>;

/// A value-space expression: the checked model's.
pub type TExpr = Expr<ValueSpace>;
/// A value-space expression node.
pub type TExprKind = ExprKind<ValueSpace>;
/// A grid-space expression: the kernel IR's.
pub type GExpr = Expr<GridSpace>;
/// A grid-space expression node.
pub type GExprKind = ExprKind<GridSpace>;

/// Typed expression nodes.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind<S: Space> {
    /// Integer constant.
    Int(i64),
    /// Real constant.
    Real(f64),
    /// Boolean constant.
    Bool(bool),
    /// A state variable: its value (value space) or its coordinate (grid space).
    State(S::StateRef),
    /// The value of control `i`.
    Control(usize),
    /// An int converted to real.
    ToReal(Sub<S>),
    /// Unary operation (`-` keeps the operand's type, `!` is bool).
    Unary(UnOp, Sub<S>),
    /// Binary operation; arithmetic operands have the result's type, comparison operands
    /// have one common numeric type.
    Binary(BinOp, Sub<S>, Sub<S>),
    /// `if c then a else b` (a and b of the result's type).
    If(Sub<S>, Sub<S>, Sub<S>),
    /// Built-in function call.
    Call(Func, Vec<Sub<S>>),
    /// `blocked`: the last step was blocked.
    Blocked,
    /// `jumped`: the last step made a jump.
    Jumped,
    /// `steps`: steps taken by the behavior so far (int).
    Steps,
    /// `time`: time elapsed in the behavior so far (real).
    Time,
    /// `in MODE`.
    InMode(usize),
}

/// Constructors of the nodes with operands, taking each operand as a node (wrapped in a new
/// pointer) or as a [`Sub`] (shared as it is).
impl<S: Space> ExprKind<S> {
    /// `real(a)`.
    pub fn to_real(a: impl Into<Sub<S>>) -> Self {
        ExprKind::ToReal(a.into())
    }

    /// `op a`.
    pub fn unary(op: UnOp, a: impl Into<Sub<S>>) -> Self {
        ExprKind::Unary(op, a.into())
    }

    /// `a op b`.
    pub fn binary(op: BinOp, a: impl Into<Sub<S>>, b: impl Into<Sub<S>>) -> Self {
        ExprKind::Binary(op, a.into(), b.into())
    }

    /// `if c then a else b`.
    pub fn if_(c: impl Into<Sub<S>>, a: impl Into<Sub<S>>, b: impl Into<Sub<S>>) -> Self {
        ExprKind::If(c.into(), a.into(), b.into())
    }

    /// `f(args)`.
    pub fn call<A: Into<Sub<S>>>(f: Func, args: impl IntoIterator<Item = A>) -> Self {
        ExprKind::Call(f, args.into_iter().map(Into::into).collect())
    }

    /// The operands, in order.
    pub fn children(&self) -> Vec<&Sub<S>> {
        match self {
            ExprKind::ToReal(a) | ExprKind::Unary(_, a) => vec![a],
            ExprKind::Binary(_, a, b) => vec![a, b],
            ExprKind::If(c, a, b) => vec![c, a, b],
            ExprKind::Call(_, args) => args.iter().collect(),
            _ => Vec::new(),
        }
    }
}

/// The results of a per-node computation over an expression DAG, remembered for its shared
/// nodes: a node held by one pointer is reached once through its one parent, so only nodes
/// whose pointer is held more than once (`Arc::strong_count > 1`) are looked up and stored,
/// and a tree-shaped expression costs no more than before.
///
/// Invariant: the nodes are keyed by address, so a memo may be used only while every
/// expression it has seen is alive (one walk, over borrowed expressions).
pub struct Memo<T> {
    done: HashMap<usize, T>,
}

impl<T> Default for Memo<T> {
    fn default() -> Self {
        Memo {
            done: HashMap::new(),
        }
    }
}

impl<T: Clone> Memo<T> {
    /// An empty memo.
    pub fn new() -> Self {
        Self::default()
    }

    /// The result for operand `a`: `f(self, a)`, computed once per shared node.
    pub fn get<S: Space>(&mut self, a: &Sub<S>, f: impl FnOnce(&mut Self, &Expr<S>) -> T) -> T {
        if let Some(v) = self.lookup(a) {
            return v;
        }
        let v = f(self, a);
        self.store(a, &v);
        v
    }

    /// The stored result for operand `a`, if it is shared and was stored: with
    /// [`Memo::store`], for a walk that keeps its memo beside other state (`get` lends the
    /// memo to the computation instead).
    pub fn lookup<S: Space>(&self, a: &Sub<S>) -> Option<T> {
        if Arc::strong_count(a) == 1 {
            return None;
        }
        self.done.get(&(Arc::as_ptr(a) as usize)).cloned()
    }

    /// Stores the result for operand `a` (only if it is shared, as [`Memo::get`] does).
    pub fn store<S: Space>(&mut self, a: &Sub<S>, v: &T) {
        if Arc::strong_count(a) > 1 {
            self.done.insert(Arc::as_ptr(a) as usize, v.clone());
        }
    }
}

impl<S: Space> Expr<S> {
    /// A node without a source span.
    pub fn new(kind: ExprKind<S>, ty: Type) -> Self {
        Expr {
            kind,
            ty,
            span: Span::default(),
        }
    }

    /// The constant value, if this is a literal.
    pub fn constant(&self) -> Option<Value> {
        match self.kind {
            ExprKind::Int(v) => Some(Value::Int(v)),
            ExprKind::Real(v) => Some(Value::Real(v)),
            ExprKind::Bool(v) => Some(Value::Bool(v)),
            _ => None,
        }
    }

    /// Visits every node of the expression's DAG once, parents before their children (a
    /// shared node is visited where it is first reached).
    pub fn visit(&self, f: &mut impl FnMut(&Expr<S>)) {
        self.visit_in(f, &mut Memo::new());
    }

    fn visit_in(&self, f: &mut impl FnMut(&Expr<S>), seen: &mut Memo<()>) {
        f(self);
        for a in self.kind.children() {
            seen.get(a, |seen, a| a.visit_in(f, seen));
        }
    }

    /// The number of nodes of the expression's DAG (a shared node counted once).
    pub fn dag_size(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |_| n += 1);
        n
    }

    /// The number of nodes the expression would have as a tree, each use of a shared node
    /// counted again, saturating at `u64::MAX`: the size of its inline text.
    pub fn tree_size(&self) -> u64 {
        tree_size_in(self, &mut Memo::new())
    }

    /// True when the expression reads any control.
    pub fn uses_control(&self) -> bool {
        let mut found = false;
        self.visit(&mut |e| found |= matches!(e.kind, ExprKind::Control(_)));
        found
    }

    /// Rebuilds the expression bottom-up: `leaf` may replace any node (it is offered every
    /// node before its children; `Some` replaces the whole subtree). `leaf` must depend on the
    /// node alone: a shared node is rebuilt once, into one shared node.
    pub fn rewrite(&self, leaf: &mut dyn FnMut(&Expr<S>) -> Option<Expr<S>>) -> Expr<S> {
        self.rewrite_in(leaf, &mut Memo::new())
    }

    fn rewrite_in(
        &self,
        leaf: &mut dyn FnMut(&Expr<S>) -> Option<Expr<S>>,
        memo: &mut Memo<Sub<S>>,
    ) -> Expr<S> {
        if let Some(r) = leaf(self) {
            return r;
        }
        let mut rec = |x: &Sub<S>| memo.get(x, |memo, x| Arc::new(x.rewrite_in(leaf, memo)));
        let kind = self.kind.map_children(&mut rec);
        Expr {
            kind,
            ty: self.ty,
            span: self.span,
        }
    }
}

impl<S: Space> ExprKind<S> {
    /// The node with each operand replaced by `f(operand)`, in order; a leaf as it is.
    pub fn map_children(&self, f: &mut dyn FnMut(&Sub<S>) -> Sub<S>) -> ExprKind<S> {
        match self {
            ExprKind::ToReal(a) => ExprKind::ToReal(f(a)),
            ExprKind::Unary(op, a) => ExprKind::Unary(*op, f(a)),
            ExprKind::Binary(op, a, b) => {
                let a = f(a);
                ExprKind::Binary(*op, a, f(b))
            }
            ExprKind::If(c, a, b) => {
                let c = f(c);
                let a = f(a);
                ExprKind::If(c, a, f(b))
            }
            ExprKind::Call(g, args) => ExprKind::Call(*g, args.iter().map(f).collect()),
            other => other.clone(),
        }
    }
}

/// A value-space expression in grid space: every state-variable node replaced by `state(i)`
/// (for an int variable its coordinate, for a real one its grid point computed from the
/// index), every control `j` with `controls[j] = Some(v)` by the constant `v`, the rest kept.
pub fn to_grid(e: &TExpr, state: &dyn Fn(usize) -> GExpr, controls: &[Option<f64>]) -> GExpr {
    to_grid_in(e, state, controls, &mut Memo::new())
}

fn to_grid_in(
    e: &TExpr,
    state: &dyn Fn(usize) -> GExpr,
    controls: &[Option<f64>],
    memo: &mut Memo<Sub<GridSpace>>,
) -> GExpr {
    let mut rec =
        |x: &Sub<ValueSpace>| memo.get(x, |memo, x| Arc::new(to_grid_in(x, state, controls, memo)));
    let kind = match &e.kind {
        ExprKind::State(i) => return state(*i),
        ExprKind::Control(j) => match controls.get(*j) {
            Some(Some(v)) => ExprKind::Real(*v),
            _ => ExprKind::Control(*j),
        },
        ExprKind::Int(v) => ExprKind::Int(*v),
        ExprKind::Real(v) => ExprKind::Real(*v),
        ExprKind::Bool(v) => ExprKind::Bool(*v),
        ExprKind::ToReal(a) => ExprKind::ToReal(rec(a)),
        ExprKind::Unary(op, a) => ExprKind::Unary(*op, rec(a)),
        ExprKind::Binary(op, a, b) => {
            let a = rec(a);
            ExprKind::Binary(*op, a, rec(b))
        }
        ExprKind::If(c, a, b) => {
            let c = rec(c);
            let a = rec(a);
            ExprKind::If(c, a, rec(b))
        }
        ExprKind::Call(f, args) => ExprKind::Call(*f, args.iter().map(rec).collect()),
        ExprKind::Blocked => ExprKind::Blocked,
        ExprKind::Jumped => ExprKind::Jumped,
        ExprKind::Steps => ExprKind::Steps,
        ExprKind::Time => ExprKind::Time,
        ExprKind::InMode(m) => ExprKind::InMode(*m),
    };
    Expr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// A constant value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// An int.
    Int(i64),
    /// A real.
    Real(f64),
    /// A bool.
    Bool(bool),
}

impl Value {
    /// As a real (ints converted; bools are 0 or 1).
    pub fn as_f64(self) -> f64 {
        match self {
            Value::Int(v) => v as f64,
            Value::Real(v) => v,
            Value::Bool(b) => f64::from(u8::from(b)),
        }
    }

    /// The value's type.
    pub fn ty(self) -> Type {
        match self {
            Value::Int(_) => Type::Int,
            Value::Real(_) => Type::Real,
            Value::Bool(_) => Type::Bool,
        }
    }

    /// Prints the value as the language would write it.
    pub fn show(self) -> String {
        match self {
            Value::Int(v) => v.to_string(),
            Value::Real(v) => format_real(v),
            Value::Bool(v) => v.to_string(),
        }
    }
}

/// The names an expression's indices refer to, for printing.
pub trait NameTable {
    /// State variable `i`'s name.
    fn state_name(&self, i: usize) -> &str;
    /// Control `i`'s name.
    fn control_name(&self, i: usize) -> &str;
    /// Mode `i`'s name.
    fn mode_name(&self, i: usize) -> &str;
}

/// A shared node reached more than once in one printed expression is printed once, as a
/// binding, from this many nodes (as a tree) on; a smaller one is repeated in place.
pub const MIN_BOUND_NODES: u64 = 16;

/// Prints an expression with names, conversions shown as `real(..)`. In grid space a real
/// variable's name stands for its grid index.
///
/// A shared node that the expression reaches more than once and that has at least
/// [`MIN_BOUND_NODES`] nodes is printed once, as a binding after the expression:
/// `((%1 * %1) - %1) where %1 = ((x + y) * (x - y))`, each binding referring only to those
/// before it. So the text is at most [`MIN_BOUND_NODES`] characters' worth per edge of the DAG,
/// however deep `let`s build on each other; an expression without such a node prints as a
/// tree, exactly as written.
pub fn print_expr<S: Space>(names: &(impl NameTable + ?Sized), e: &Expr<S>) -> String {
    let bound = bindings(e);
    let mut out = String::new();
    write_expr(&mut out, names, e, &bound.numbers);
    for (k, node) in bound.order.iter().enumerate() {
        out.push_str(if k == 0 { " where " } else { ", " });
        let _ = write!(out, "%{} = ", k + 1);
        write_node(&mut out, names, node, &bound.numbers);
    }
    out
}

/// The nodes of an expression printed as bindings, by address, with their numbers.
struct Bindings<'e, S: Space> {
    numbers: HashMap<usize, usize>,
    order: Vec<&'e Expr<S>>,
}

/// Chooses the bindings of [`print_expr`]: shared nodes reached twice or more, of at least
/// [`MIN_BOUND_NODES`] nodes, numbered children first.
fn bindings<S: Space>(e: &Expr<S>) -> Bindings<'_, S> {
    // Uses of each shared node by the parents of the DAG, each parent counted once.
    fn count<S: Space>(e: &Expr<S>, uses: &mut HashMap<usize, usize>) {
        for a in e.kind.children() {
            if Arc::strong_count(a) > 1 {
                let n = uses.entry(Arc::as_ptr(a) as usize).or_insert(0);
                *n += 1;
                if *n > 1 {
                    continue;
                }
            }
            count(a, uses);
        }
    }
    fn number<'e, S: Space>(
        e: &'e Expr<S>,
        uses: &HashMap<usize, usize>,
        sizes: &mut Memo<u64>,
        out: &mut Bindings<'e, S>,
        seen: &mut HashMap<usize, ()>,
    ) {
        for a in e.kind.children() {
            let key = Arc::as_ptr(a) as usize;
            if Arc::strong_count(a) > 1 && seen.insert(key, ()).is_some() {
                continue;
            }
            number(a, uses, sizes, out, seen);
            if uses.get(&key).copied().unwrap_or(0) > 1
                && sizes.get(a, |m, a| tree_size_in(a, m)) >= MIN_BOUND_NODES
            {
                out.order.push(a);
                out.numbers.insert(key, out.order.len());
            }
        }
    }
    let mut uses = HashMap::new();
    count(e, &mut uses);
    let mut out = Bindings {
        numbers: HashMap::new(),
        order: Vec::new(),
    };
    if uses.values().any(|n| *n > 1) {
        number(e, &uses, &mut Memo::new(), &mut out, &mut HashMap::new());
    }
    out
}

fn tree_size_in<S: Space>(e: &Expr<S>, memo: &mut Memo<u64>) -> u64 {
    e.kind.children().into_iter().fold(1, |n: u64, a| {
        n.saturating_add(memo.get(a, |memo, a| tree_size_in(a, memo)))
    })
}

/// Writes operand `e`: its binding's name if it has one, else the node.
fn write_expr<S: Space>(
    out: &mut String,
    m: &(impl NameTable + ?Sized),
    e: &Expr<S>,
    bound: &HashMap<usize, usize>,
) {
    if let Some(k) = bound.get(&(std::ptr::from_ref(e) as usize)) {
        let _ = write!(out, "%{k}");
        return;
    }
    write_node(out, m, e, bound);
}

fn write_node<S: Space>(
    out: &mut String,
    m: &(impl NameTable + ?Sized),
    e: &Expr<S>,
    bound: &HashMap<usize, usize>,
) {
    match &e.kind {
        ExprKind::Int(v) => {
            let _ = write!(out, "{v}");
        }
        ExprKind::Real(v) => out.push_str(&format_real(*v)),
        ExprKind::Bool(v) => {
            let _ = write!(out, "{v}");
        }
        ExprKind::State(i) => out.push_str(m.state_name(S::var(*i))),
        ExprKind::Control(i) => out.push_str(m.control_name(*i)),
        ExprKind::ToReal(a) => {
            out.push_str("real(");
            write_expr(out, m, a, bound);
            out.push(')');
        }
        ExprKind::Unary(op, a) => {
            out.push_str(if *op == UnOp::Neg { "(-" } else { "(!" });
            write_expr(out, m, a, bound);
            out.push(')');
        }
        ExprKind::Binary(op, a, b) => {
            out.push('(');
            write_expr(out, m, a, bound);
            let _ = write!(out, " {} ", op.symbol());
            write_expr(out, m, b, bound);
            out.push(')');
        }
        ExprKind::If(c, a, b) => {
            out.push_str("(if ");
            write_expr(out, m, c, bound);
            out.push_str(" then ");
            write_expr(out, m, a, bound);
            out.push_str(" else ");
            write_expr(out, m, b, bound);
            out.push(')');
        }
        ExprKind::Call(f, args) => {
            out.push_str(f.name());
            out.push('(');
            for (i, a) in args.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_expr(out, m, a, bound);
            }
            out.push(')');
        }
        ExprKind::Blocked => out.push_str("blocked"),
        ExprKind::Jumped => out.push_str("jumped"),
        ExprKind::Steps => out.push_str("steps"),
        ExprKind::Time => out.push_str("time"),
        ExprKind::InMode(i) => {
            let _ = write!(out, "(in {})", m.mode_name(*i));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::{add, binary, real};

    struct Names;
    impl NameTable for Names {
        fn state_name(&self, _: usize) -> &str {
            "x"
        }
        fn control_name(&self, _: usize) -> &str {
            "u"
        }
        fn mode_name(&self, _: usize) -> &str {
            "m"
        }
    }

    /// `a{i} = (a{i-1} + a{i-1}) / 2` from `a0 = real(x)`, sharing `a{i-1}` the way a use of a
    /// `let` does: each use a new node for its span over the shared operands.
    fn chain(n: usize) -> GExpr {
        let mut a: GExpr = crate::build::to_real(Expr::new(ExprKind::State(Coord(0)), Type::Int));
        for _ in 0..n {
            let sum = add(a.clone(), a.clone());
            a = binary(BinOp::Div, sum, real(2.0), Type::Real);
        }
        a
    }

    #[test]
    fn a_chain_of_shared_values_is_as_large_as_its_text() {
        let e = chain(200);
        // Counted by hand: each level adds its `+`, its `/`, the constant 2 and a second node
        // for the level below (each use is a node of its own over the shared operands).
        assert_eq!(e.dag_size(), 2 + 4 * 200);
        // As a tree, level i has 2 t(i-1) + 3 nodes and t(0) = 2: t(n) = 5 * 2^n - 3, which
        // saturates.
        assert_eq!(chain(10).tree_size(), 5 * 1024 - 3);
        assert_eq!(e.tree_size(), u64::MAX);
        // The value is x (doubling and halving are exact), evaluated once per shared node.
        assert_eq!(
            crate::interp::eval_expr(&e, &[3]).ok(),
            Some(Value::Real(3.0))
        );
    }

    #[test]
    fn a_shared_value_reached_twice_is_printed_once_as_a_binding() {
        let small = chain(2);
        // Small shared parts are repeated in place: the text is the tree.
        assert_eq!(
            print_expr(&Names, &small),
            "((((real(x) + real(x)) / 2.0) + ((real(x) + real(x)) / 2.0)) / 2.0)"
        );
        let text = print_expr(&Names, &chain(200));
        let long = print_expr(&Names, &chain(400));
        // Linear: twice the levels, about twice the text (the binding numbers get a digit
        // longer); a tree would be 2^200 times longer.
        assert!(long.len() < 3 * text.len(), "{} {}", text.len(), long.len());
        assert!(text.contains(" where %1 = "), "{text}");
        // Every binding refers only to those before it.
        for (k, part) in text.split(", %").enumerate().skip(1) {
            let refs = part.split('%').skip(1).map(|r| {
                r.chars()
                    .take_while(char::is_ascii_digit)
                    .collect::<String>()
            });
            for r in refs {
                assert!(r.parse::<usize>().unwrap() <= k, "{part}");
            }
        }
    }
}
