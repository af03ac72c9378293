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

use crate::ops::{BinOp, UnOp, format_real};
use crate::span::Span;
use std::fmt::{Debug, Write};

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
#[derive(Clone, Debug, PartialEq)]
pub struct Expr<S: Space> {
    /// What it computes.
    pub kind: ExprKind<S>,
    /// Its type.
    pub ty: Type,
    /// The source text it came from (for a `let`, the use site; default for built nodes).
    pub span: Span,
}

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
    ToReal(Box<Expr<S>>),
    /// Unary operation (`-` keeps the operand's type, `!` is bool).
    Unary(UnOp, Box<Expr<S>>),
    /// Binary operation; arithmetic operands have the result's type, comparison operands
    /// have one common numeric type.
    Binary(BinOp, Box<Expr<S>>, Box<Expr<S>>),
    /// `if c then a else b` (a and b of the result's type).
    If(Box<Expr<S>>, Box<Expr<S>>, Box<Expr<S>>),
    /// Built-in function call.
    Call(Func, Vec<Expr<S>>),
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

    /// Visits this expression and all sub-expressions, parents first.
    pub fn visit(&self, f: &mut impl FnMut(&Expr<S>)) {
        f(self);
        match &self.kind {
            ExprKind::ToReal(a) | ExprKind::Unary(_, a) => a.visit(f),
            ExprKind::Binary(_, a, b) => {
                a.visit(f);
                b.visit(f);
            }
            ExprKind::If(c, a, b) => {
                c.visit(f);
                a.visit(f);
                b.visit(f);
            }
            ExprKind::Call(_, args) => args.iter().for_each(|a| a.visit(f)),
            _ => {}
        }
    }

    /// True when the expression reads any control.
    pub fn uses_control(&self) -> bool {
        let mut found = false;
        self.visit(&mut |e| found |= matches!(e.kind, ExprKind::Control(_)));
        found
    }

    /// Rebuilds the expression bottom-up: `leaf` may replace any node (it is offered every
    /// node before its children; `Some` replaces the whole subtree).
    pub fn rewrite(&self, leaf: &mut dyn FnMut(&Expr<S>) -> Option<Expr<S>>) -> Expr<S> {
        if let Some(r) = leaf(self) {
            return r;
        }
        let mut rec = |x: &Expr<S>| Box::new(x.rewrite(leaf));
        let kind = match &self.kind {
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
            ExprKind::Call(f, args) => {
                ExprKind::Call(*f, args.iter().map(|x| x.rewrite(leaf)).collect())
            }
            other => other.clone(),
        };
        Expr {
            kind,
            ty: self.ty,
            span: self.span,
        }
    }
}

/// A value-space expression in grid space: every state-variable node replaced by `state(i)`
/// (for an int variable its coordinate, for a real one its grid point computed from the
/// index), every control `j` with `controls[j] = Some(v)` by the constant `v`, the rest kept.
pub fn to_grid(e: &TExpr, state: &dyn Fn(usize) -> GExpr, controls: &[Option<f64>]) -> GExpr {
    let rec = |x: &TExpr| Box::new(to_grid(x, state, controls));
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
        ExprKind::Binary(op, a, b) => ExprKind::Binary(*op, rec(a), rec(b)),
        ExprKind::If(c, a, b) => ExprKind::If(rec(c), rec(a), rec(b)),
        ExprKind::Call(f, args) => ExprKind::Call(
            *f,
            args.iter().map(|x| to_grid(x, state, controls)).collect(),
        ),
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

/// Prints an expression with names, conversions shown as `real(..)`. In grid space a real
/// variable's name stands for its grid index.
pub fn print_expr<S: Space>(names: &(impl NameTable + ?Sized), e: &Expr<S>) -> String {
    let mut out = String::new();
    write_expr(&mut out, names, e);
    out
}

fn write_expr<S: Space>(out: &mut String, m: &(impl NameTable + ?Sized), e: &Expr<S>) {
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
            write_expr(out, m, a);
            out.push(')');
        }
        ExprKind::Unary(op, a) => {
            out.push_str(if *op == UnOp::Neg { "(-" } else { "(!" });
            write_expr(out, m, a);
            out.push(')');
        }
        ExprKind::Binary(op, a, b) => {
            out.push('(');
            write_expr(out, m, a);
            let _ = write!(out, " {} ", op.symbol());
            write_expr(out, m, b);
            out.push(')');
        }
        ExprKind::If(c, a, b) => {
            out.push_str("(if ");
            write_expr(out, m, c);
            out.push_str(" then ");
            write_expr(out, m, a);
            out.push_str(" else ");
            write_expr(out, m, b);
            out.push(')');
        }
        ExprKind::Call(f, args) => {
            out.push_str(f.name());
            out.push('(');
            for (i, a) in args.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                write_expr(out, m, a);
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
