//! The kernel IR as text (`hybridc emit kernel`), printed for review: a header comment on the
//! notation, the objective, what the planner chooses among, the layout, then per mode its
//! start, existence, target and terminal expressions and its choices, then the behaviors' own
//! steps and the behaviors.
//!
//! Input: a [`KernelIr`]. Output: stable text, for snapshots and for reading.
//!
//! Shared subexpressions are printed once, as let-bindings. The text is a sequence of
//! *blocks*: a mode's start/exists/target/terminal lines, one choice (its guard, cost and
//! branches), one behavior (its guard and termination condition). Bindings are per block, so
//! every choice reads on its own. The expressions of a block are hash-consed: each node is
//! keyed by its kind, type and its children's ids (a leaf by its exact `Debug` form; source
//! spans play no part), so equal subtrees are one node. A node gets a name `%N`, printed as a
//! line `%N = EXPR` at the top of its block, when
//! - it is used more than once in the block (by two distinct parents, twice by one, or as a
//!   line's expression and inside another), is at least [`MIN_SHARED`] characters wide inline,
//!   and is not simple (a leaf, `real(leaf)`, `-leaf`, `!leaf`, or a constant expression up
//!   to [`MAX_CONSTANT`] characters); or
//! - a parent would be printed wider than [`MAX_INLINE`] characters: its widest children are
//!   named until it fits; or a line would be wider than [`MAX_LINE`] (a branch line holds
//!   several expressions): its widest expressions are named until it fits.
//!
//! Every later line of the block writes `%N` for the named node. Numbering restarts at `%1`
//! in every block and follows first use: the block's lines are read top to bottom and each
//! expression inside-out (children before parents), so a binding refers only to bindings
//! above it.
//!
//! Invariants: the text is deterministic (ids and numbers come from traversal order; no hash
//! order reaches it); an expression with no named part prints exactly as [`print_expr`]
//! prints it, and replacing every `%N` by its binding gives back that text (tested on every
//! example in `tests/stages.rs`); expressions are in grid space: an int variable's name is its
//! value, a real variable's name its grid index, and its point appears as
//! `(lo + (step * real(x)))` (lowering leaves out `lo +` where `lo` is 0).

use crate::expr::{Coord, GExpr, GExprKind, GridSpace, NameTable, Sub, print_expr};
use crate::kernel::{ChoiceIr, KernelIr};
use crate::ops::{Sense, UnOp, format_real};
use std::collections::HashMap;
use std::fmt::Write;
use std::sync::Arc;

/// A subexpression used more than once is named only from this inline width on: shorter
/// ones (`(x + 1)`, `(z == 1)`) read better in place.
pub const MIN_SHARED: usize = 10;
/// The widest an expression is printed inline before its widest parts are named.
pub const MAX_INLINE: usize = 100;
/// The widest a line's expressions may make it before the widest are named.
pub const MAX_LINE: usize = 180;
/// A constant expression (no variable, control or condition term) up to this width stays
/// inline even where it is shared.
pub const MAX_CONSTANT: usize = 24;
/// What a name `%N` is assumed to take when widths are estimated.
const NAME_WIDTH: usize = 3;

const HEADER: &str = "\
// The kernel IR of `hybridc emit kernel`. Expressions are over grid coordinates: an int
// variable's name is its value, a real variable's name its grid index 0..points-1 (its point
// is (lo + (step * real(x)))). `%N = E` names a subexpression E used more than once in a
// block (a mode's start..terminal lines, one choice, one behavior) or split off a long line;
// the block's later lines write %N for E. Numbering restarts in each block.
// A branch `| p = P: x := E -> M` moves with probability P to the coordinates E (read on the
// old state; variables not named keep theirs) in mode M (no `->`: the same mode). It is
// blocked, and the state stays, unless the new state is in range and exists.
// The branches of a choice marked `(interpolated)` are the corners of an interpolation: a
// corner whose value is infeasible (inf) is dropped and the others renormalized (which states
// are feasible is found before the solve: docs/language.md, State constraints).
";

/// Prints the kernel IR (`hybridc emit kernel`).
pub fn print_kernel(ir: &KernelIr) -> String {
    let m = &ir.names;
    let mut o = String::from(HEADER);
    let _ = writeln!(
        o,
        "kernel {} ({})",
        ir.name,
        if ir.sense == Sense::Minimize {
            "minimize"
        } else {
            "maximize"
        }
    );
    let over = match (ir.primitives, ir.behaviors.is_empty()) {
        (true, true) => "the primitive choices",
        (true, false) => "the primitive choices and the behaviors",
        (false, _) => "the behaviors only (not the primitive choices)",
    };
    let _ = writeln!(o, "planning over {over}");
    let l = &ir.layout;
    let _ = writeln!(
        o,
        "layout: {} states = {} modes x {} per mode",
        l.num_states,
        l.modes.len(),
        l.per_mode
    );
    for a in &l.axes {
        // A `clamp` or `periodic` real axis says so (with its period: the point after the
        // last is point 0 again); a constrained one prints as it always did.
        let modifier = match a.real {
            Some(r) if r.boundary == crate::kernel::Boundary::Periodic => format!(
                ", periodic: lo {} step {} period {}",
                format_real(r.lo),
                format_real(r.step),
                format_real(r.step * r.points as f64)
            ),
            Some(r) if r.boundary == crate::kernel::Boundary::Clamp => ", clamp".to_string(),
            _ => String::new(),
        };
        let _ = writeln!(
            o,
            "  axis {}: {}..{} ({} values, stride {}{modifier})",
            a.name,
            a.lo,
            a.lo + a.count as i64 - 1,
            a.count,
            a.stride
        );
    }
    for (mi, mode) in ir.modes.iter().enumerate() {
        let _ = writeln!(
            o,
            "mode #{mi} {} (states {}..{})",
            l.modes[mi],
            mi as u64 * l.per_mode,
            (mi as u64 + 1) * l.per_mode
        );
        let mut b = Block::new(m);
        for (label, e) in [
            ("start: ", &mode.start),
            ("exists: ", &mode.exists),
            ("target: ", &mode.target),
            ("terminal: ", &mode.terminal),
        ] {
            b.line(vec![Part::Text(label.into()), Part::Expr(e)]);
        }
        b.write(&mut o, "  ");
        for ci in mode.choices.clone() {
            print_choice(&mut o, ir, ci, &ir.choices[ci]);
        }
    }
    for (i, c) in ir.behavior_steps.iter().enumerate() {
        print_choice(&mut o, ir, ir.choices.len() + i, c);
    }
    for beh in &ir.behaviors {
        let steps: Vec<String> = beh
            .steps
            .iter()
            .enumerate()
            .map(|(mi, ids)| {
                let ids: Vec<String> = ids.iter().map(|c| format!("#{c}")).collect();
                let ids = if ids.is_empty() {
                    "-".to_string()
                } else {
                    ids.join(" ")
                };
                format!("{}: {ids}", l.modes[mi])
            })
            .collect();
        let _ = writeln!(o, "behavior {}", beh.name);
        let mut b = Block::new(m);
        b.line(vec![Part::Text("when ".into()), Part::Expr(&beh.guard)]);
        b.line(vec![Part::Text(format!(
            "steps with [{}] (the first allowed), {} time per step",
            steps.join(", "),
            format_real(beh.step_time)
        ))]);
        b.line(vec![
            Part::Text("until ".into()),
            Part::Expr(&beh.until),
            Part::Text(" (or a target is reached)".into()),
        ]);
        b.line(vec![Part::Text(
            "macro-step: accumulated discounted cost, discount of its duration, end distribution"
                .into(),
        )]);
        b.write(&mut o, "  ");
    }
    o
}

/// Prints one choice of `emit kernel`: its header, bindings, guard, cost, discount and
/// branches.
fn print_choice(o: &mut String, ir: &KernelIr, ci: usize, c: &ChoiceIr) {
    let (m, l) = (&ir.names, &ir.layout);
    let hidden = if ci >= ir.choices.len() {
        format!(" (a step of a behavior, in mode {})", l.modes[c.mode])
    } else {
        String::new()
    };
    let interpolated = if c.renormalized && c.branches.len() > 1 {
        " (interpolated)"
    } else {
        ""
    };
    let _ = writeln!(o, "  choice #{ci} {}{interpolated}{hidden}", c.name);
    let mut b = Block::new(m);
    b.line(vec![Part::Text("when ".into()), Part::Expr(&c.guard)]);
    b.line(vec![
        Part::Text("cost ".into()),
        Part::Expr(&c.cost),
        Part::Text(format!(" discount {}", format_real(c.discount))),
    ]);
    for br in &c.branches {
        let mut parts = vec![Part::Text("| p = ".into()), Part::Expr(&br.probability)];
        let mut first = true;
        for (i, e) in br.updates.iter().enumerate() {
            if matches!(e.kind, GExprKind::State(Coord(j)) if j == i) {
                continue;
            }
            let sep = if first { ": " } else { "; " };
            first = false;
            parts.push(Part::Text(format!("{sep}{} := ", m.states[i])));
            parts.push(Part::Expr(e));
        }
        if first {
            parts.push(Part::Text(": stay".into()));
        }
        let to = if br.to_mode == c.mode {
            String::new()
        } else {
            format!(" -> {}", l.modes[br.to_mode])
        };
        parts.push(Part::Text(to));
        b.line(parts);
    }
    b.write(o, "    ");
}

/// A piece of a printed line: fixed text or an expression of the block.
enum Part<'e> {
    Text(String),
    Expr(&'e GExpr),
}

/// A line of a block, its expressions replaced by their ids in the block's table.
enum Piece {
    Text(String),
    Node(usize),
}

/// A node of a block's hash-consed table.
struct Node {
    /// How it prints, with its children as ids.
    shape: Shape,
    /// References to it: from parents (once per child slot of each distinct parent) and from
    /// the block's lines.
    uses: usize,
    /// Its width printed inline, its named children counted as [`NAME_WIDTH`].
    width: usize,
    /// Whether it is printed as a binding `%N = ...`.
    named: bool,
    /// Whether it reads only literals.
    constant: bool,
    /// Its number, once the printing order gives it one.
    number: Option<usize>,
}

/// A node's kind with its children as ids into the table.
enum Shape {
    /// A leaf, already printed (constants, variables, controls, condition terms, `in MODE`).
    Leaf(String),
    /// `real(a)`.
    ToReal(usize),
    /// `(-a)` or `(!a)`.
    Unary(UnOp, usize),
    /// `(a op b)`.
    Binary(&'static str, usize, usize),
    /// `(if c then a else b)`.
    If(usize, usize, usize),
    /// `f(args)`.
    Call(&'static str, Vec<usize>),
}

impl Shape {
    /// The part of the table key that tells shapes apart (their children are the rest).
    fn tag(&self) -> String {
        match self {
            Shape::Leaf(s) => format!("leaf {s}"),
            Shape::ToReal(_) => "real".into(),
            Shape::Unary(op, _) => format!("unary {op:?}"),
            Shape::Binary(op, ..) => format!("binary {op}"),
            Shape::If(..) => "if".into(),
            Shape::Call(f, _) => format!("call {f}"),
        }
    }

    fn children(&self) -> Vec<usize> {
        match self {
            Shape::Leaf(_) => vec![],
            Shape::ToReal(a) | Shape::Unary(_, a) => vec![*a],
            Shape::Binary(_, a, b) => vec![*a, *b],
            Shape::If(c, a, b) => vec![*c, *a, *b],
            Shape::Call(_, args) => args.clone(),
        }
    }

    /// The characters it prints besides its children.
    fn overhead(&self) -> usize {
        match self {
            Shape::Leaf(s) => s.len(),
            Shape::ToReal(_) => "real()".len(),
            Shape::Unary(..) => "(-)".len(),
            Shape::Binary(op, ..) => "(  )".len() + op.len(),
            Shape::If(..) => "(if  then  else )".len(),
            Shape::Call(f, args) => f.len() + 2 + 2 * args.len().saturating_sub(1),
        }
    }
}

/// One block of the printout: its lines and the table of their expressions.
struct Block<'a> {
    names: &'a dyn NameTable,
    index: HashMap<String, usize>,
    /// The ids of the shared nodes interned so far, by address (the block's expressions are
    /// borrowed while it lives).
    by_node: HashMap<usize, usize>,
    nodes: Vec<Node>,
    lines: Vec<Vec<Piece>>,
}

impl<'a> Block<'a> {
    fn new(names: &'a dyn NameTable) -> Self {
        Block {
            names,
            index: HashMap::new(),
            by_node: HashMap::new(),
            nodes: Vec::new(),
            lines: Vec::new(),
        }
    }

    /// Adds a line; its expressions enter the table.
    fn line(&mut self, parts: Vec<Part<'_>>) {
        let pieces = parts
            .into_iter()
            .map(|p| match p {
                Part::Text(t) => Piece::Text(t),
                Part::Expr(e) => {
                    let id = self.intern(e);
                    self.nodes[id].uses += 1;
                    Piece::Node(id)
                }
            })
            .collect();
        self.lines.push(pieces);
    }

    /// The id of operand `a`: a shared node is interned once, however often it is reached.
    fn intern_sub(&mut self, a: &Sub<GridSpace>) -> usize {
        if Arc::strong_count(a) == 1 {
            return self.intern(a);
        }
        let key = Arc::as_ptr(a) as usize;
        if let Some(&id) = self.by_node.get(&key) {
            return id;
        }
        let id = self.intern(a);
        self.by_node.insert(key, id);
        id
    }

    /// The id of `e` in the table, adding it (and its children) when new. Children get
    /// smaller ids than their parents.
    fn intern(&mut self, e: &GExpr) -> usize {
        let mut rec = |x: &Sub<GridSpace>| self.intern_sub(x);
        let shape = match &e.kind {
            GExprKind::ToReal(a) => Shape::ToReal(rec(a)),
            GExprKind::Unary(op, a) => Shape::Unary(*op, rec(a)),
            GExprKind::Binary(op, a, b) => {
                let a = rec(a);
                Shape::Binary(op.symbol(), a, rec(b))
            }
            GExprKind::If(c, a, b) => {
                let c = rec(c);
                let a = rec(a);
                Shape::If(c, a, rec(b))
            }
            GExprKind::Call(f, args) => Shape::Call(f.name(), args.iter().map(rec).collect()),
            _ => Shape::Leaf(print_expr(self.names, e)),
        };
        let key = match &shape {
            // Debug of a leaf's kind is exact (`Real(0.1)`, `State(Coord(2))`).
            Shape::Leaf(_) => format!("{:?}:{:?}", e.kind, e.ty),
            other => format!("{}:{:?}:{:?}", other.tag(), e.ty, other.children()),
        };
        if let Some(&id) = self.index.get(&key) {
            return id;
        }
        let constant = match &shape {
            Shape::Leaf(_) => e.constant().is_some(),
            other => other.children().iter().all(|c| self.nodes[*c].constant),
        };
        for c in shape.children() {
            self.nodes[c].uses += 1;
        }
        let id = self.nodes.len();
        self.nodes.push(Node {
            shape,
            uses: 0,
            width: 0,
            named: false,
            constant,
            number: None,
        });
        self.index.insert(key, id);
        id
    }

    /// True for the nodes never named: leaves, `real(leaf)`, `-leaf`, `!leaf`, and short
    /// constant expressions (`(0.5 * 4.0)`: up to [`MAX_CONSTANT`] characters, no variable).
    fn simple(&self, id: usize) -> bool {
        let n = &self.nodes[id];
        match &n.shape {
            Shape::Leaf(_) => true,
            Shape::ToReal(a) | Shape::Unary(_, a)
                if matches!(self.nodes[*a].shape, Shape::Leaf(_)) =>
            {
                true
            }
            _ => n.constant && n.width <= MAX_CONSTANT,
        }
    }

    fn contribution(&self, id: usize) -> usize {
        if self.nodes[id].named {
            NAME_WIDTH
        } else {
            self.nodes[id].width
        }
    }

    fn recompute_width(&mut self, id: usize) {
        let s = &self.nodes[id].shape;
        let w = s.overhead()
            + s.children()
                .iter()
                .map(|c| self.contribution(*c))
                .sum::<usize>();
        self.nodes[id].width = w;
    }

    /// The widest child of `ids` that may be named and is not yet.
    fn widest_unnamed(&self, ids: &[usize]) -> Option<usize> {
        ids.iter()
            .copied()
            .filter(|c| !self.nodes[*c].named && !self.simple(*c))
            .max_by_key(|c| (self.nodes[*c].width, std::cmp::Reverse(*c)))
    }

    /// Decides which nodes are named: children before parents (ids ascending), then lines.
    fn choose_names(&mut self) {
        for id in 0..self.nodes.len() {
            self.recompute_width(id);
            let children = self.nodes[id].shape.children();
            while self.nodes[id].width > MAX_INLINE {
                let Some(c) = self.widest_unnamed(&children) else {
                    break;
                };
                self.nodes[c].named = true;
                self.recompute_width(id);
            }
            if self.nodes[id].uses > 1 && !self.simple(id) && self.nodes[id].width >= MIN_SHARED {
                self.nodes[id].named = true;
            }
        }
        for li in 0..self.lines.len() {
            let roots: Vec<usize> = self.lines[li]
                .iter()
                .filter_map(|p| match p {
                    Piece::Node(id) => Some(*id),
                    Piece::Text(_) => None,
                })
                .collect();
            loop {
                let width: usize = self.lines[li]
                    .iter()
                    .map(|p| match p {
                        Piece::Text(t) => t.len(),
                        Piece::Node(id) => self.contribution(*id),
                    })
                    .sum();
                if width <= MAX_LINE {
                    break;
                }
                let Some(r) = self.widest_unnamed(&roots) else {
                    break;
                };
                self.nodes[r].named = true;
            }
        }
    }

    /// Numbers the named nodes under `id` (and `id`), inside-out, in first-use order.
    fn number(&mut self, id: usize, next: &mut usize, order: &mut Vec<usize>) {
        if self.nodes[id].number.is_some() {
            return;
        }
        for c in self.nodes[id].shape.children() {
            self.number(c, next, order);
        }
        if self.nodes[id].named {
            self.nodes[id].number = Some(*next);
            *next += 1;
            order.push(id);
        }
    }

    /// The node printed: a name for a named child, its text otherwise.
    fn text(&self, out: &mut String, id: usize, top: bool) {
        let n = &self.nodes[id];
        if !top && let Some(k) = n.number {
            let _ = write!(out, "%{k}");
            return;
        }
        match &n.shape {
            Shape::Leaf(s) => out.push_str(s),
            Shape::ToReal(a) => {
                out.push_str("real(");
                self.text(out, *a, false);
                out.push(')');
            }
            Shape::Unary(op, a) => {
                out.push_str(if *op == UnOp::Neg { "(-" } else { "(!" });
                self.text(out, *a, false);
                out.push(')');
            }
            Shape::Binary(op, a, b) => {
                out.push('(');
                self.text(out, *a, false);
                let _ = write!(out, " {op} ");
                self.text(out, *b, false);
                out.push(')');
            }
            Shape::If(c, a, b) => {
                out.push_str("(if ");
                self.text(out, *c, false);
                out.push_str(" then ");
                self.text(out, *a, false);
                out.push_str(" else ");
                self.text(out, *b, false);
                out.push(')');
            }
            Shape::Call(f, args) => {
                out.push_str(f);
                out.push('(');
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        out.push_str(", ");
                    }
                    self.text(out, *a, false);
                }
                out.push(')');
            }
        }
    }

    /// Writes the bindings, then the lines, each with `indent`.
    fn write(mut self, o: &mut String, indent: &str) {
        self.choose_names();
        let (mut next, mut order) = (1, Vec::new());
        let roots: Vec<usize> = self
            .lines
            .iter()
            .flatten()
            .filter_map(|p| match p {
                Piece::Node(id) => Some(*id),
                Piece::Text(_) => None,
            })
            .collect();
        for r in roots {
            self.number(r, &mut next, &mut order);
        }
        for id in order {
            let _ = write!(o, "{indent}%{} = ", self.nodes[id].number.unwrap_or(0));
            self.text(o, id, true);
            o.push('\n');
        }
        for line in &self.lines {
            o.push_str(indent);
            for p in line {
                match p {
                    Piece::Text(t) => o.push_str(t),
                    Piece::Node(id) => self.text(o, *id, false),
                }
            }
            o.push('\n');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build;
    use crate::expr::{Expr, ExprKind, Type};
    use crate::kernel::Names;
    use crate::ops::BinOp;

    fn names() -> Names {
        Names {
            states: vec!["x".into(), "v".into()],
            controls: vec![],
            modes: vec!["main".into()],
        }
    }

    fn var(i: usize) -> GExpr {
        Expr::new(ExprKind::State(Coord(i)), Type::Int)
    }

    fn point(i: usize) -> GExpr {
        build::binary(
            BinOp::Mul,
            build::real(0.5),
            Expr::new(ExprKind::to_real(var(i)), Type::Real),
            Type::Real,
        )
    }

    fn block_text(lines: &[&GExpr]) -> String {
        let n = names();
        let mut b = Block::new(&n);
        for e in lines {
            b.line(vec![Part::Text("e ".into()), Part::Expr(e)]);
        }
        let mut o = String::new();
        b.write(&mut o, "");
        o
    }

    #[test]
    fn a_subexpression_used_twice_is_named_once_and_simple_ones_stay_inline() {
        let p = point(0);
        let sq = build::binary(BinOp::Mul, p.clone(), p.clone(), Type::Real);
        let plus = build::binary(BinOp::Add, var(1), build::int(1), Type::Int);
        let a = build::binary(BinOp::Add, sq.clone(), build::real(1.0), Type::Real);
        let b = build::binary(BinOp::Lt, sq, build::real(2.0), Type::Bool);
        let text = block_text(&[&a, &b, &plus, &plus]);
        assert_eq!(
            text,
            "%1 = (0.5 * real(x))\n%2 = (%1 * %1)\ne (%2 + 1.0)\ne (%2 < 2.0)\ne (v + 1)\ne (v + 1)\n"
        );
    }

    #[test]
    fn without_sharing_the_text_is_print_expr_and_spans_do_not_matter() {
        let a = build::binary(BinOp::Add, point(0), point(1), Type::Real);
        assert_eq!(
            block_text(&[&a]),
            format!("e {}\n", print_expr(&names(), &a))
        );
        let mut moved = point(0);
        moved.span = crate::span::Span { start: 3, end: 9 };
        let b = build::binary(BinOp::Add, moved, point(0), Type::Real);
        assert_eq!(block_text(&[&b]), "%1 = (0.5 * real(x))\ne (%1 + %1)\n");
    }

    #[test]
    fn a_long_expression_is_split_into_lines_under_the_limit() {
        let mut e = point(0);
        for k in 0..40 {
            e = build::binary(BinOp::Add, e, build::real(k as f64 + 0.25), Type::Real);
        }
        let text = block_text(&[&e]);
        assert!(text.lines().count() >= 5, "{text}");
        for line in text.lines() {
            assert!(line.len() <= MAX_INLINE + 8, "{line}");
        }
    }
}
