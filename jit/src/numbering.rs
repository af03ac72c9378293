//! Value numbering of the expressions of one state's code: each distinct subexpression is
//! computed once where its value dominates its uses.
//!
//! Input: expression nodes as the code generator meets them, each described by its operator
//! and the cranelift values of its operands ([`NodeKey`]). Output: the value already computed
//! for the same operator on the same operands, if any. Invariants: a key names a pure
//! computation (every operator of the kernel IR is pure: no traps, no memory, and the math
//! library's functions depend on their arguments only), so one value serves every node with
//! that key; a value made where it dominates the rest of the state's code (the chain of guard
//! tests, and choices allowed everywhere) is kept in `shared` for every later choice, one made
//! inside a guarded choice's body in `local`, which is forgotten when that choice ends.

use cranelift_codegen::ir::Value;
use hybridc_ir::expr::{GExpr, GExprKind};
use std::collections::HashMap;

/// An expression node by its operator and its operands' values.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(crate) struct NodeKey {
    /// The node's kind and payload (operator, function, constant bits, the operand type a
    /// comparison reads), and its type.
    op: (u8, u64, u8),
    /// The operands' values.
    args: Vec<Value>,
}

impl NodeKey {
    /// The key of node `e` whose operands (in order) have the values `args`; `None` for a
    /// node that is no computation of its own (a state variable, a condition term).
    pub(crate) fn of(e: &GExpr, args: &[Value]) -> Option<NodeKey> {
        // What a comparison, an absolute value or a minimum compiles to depends on the type
        // of its first operand.
        let first = match &e.kind {
            GExprKind::Binary(_, a, _) => a.ty as u64,
            GExprKind::Call(_, args) => args.first().map_or(0, |a| a.ty as u64),
            _ => 0,
        };
        let (tag, payload) = match &e.kind {
            GExprKind::Int(v) => (0, *v as u64),
            GExprKind::Real(v) => (1, v.to_bits()),
            GExprKind::Bool(v) => (2, u64::from(*v)),
            GExprKind::ToReal(_) => (3, 0),
            GExprKind::Unary(op, a) => (4, (*op as u64) << 8 | a.ty as u64),
            GExprKind::Binary(op, _, _) => (5, (*op as u64) << 8 | first),
            GExprKind::If(..) => (6, 0),
            GExprKind::Call(f, _) => (7, (*f as u64) << 8 | first),
            GExprKind::Control(j) => (8, *j as u64),
            GExprKind::State(_)
            | GExprKind::Blocked
            | GExprKind::Jumped
            | GExprKind::Steps
            | GExprKind::Time
            | GExprKind::InMode(_) => return None,
        };
        Some(NodeKey {
            op: (tag, payload, e.ty as u8),
            args: args.to_vec(),
        })
    }
}

/// The values computed so far in one state's code (or one choice's, in the successor
/// functions).
#[derive(Default)]
pub(crate) struct Numbering {
    /// Values that dominate the rest of the state's code.
    shared: HashMap<NodeKey, Value>,
    /// Values made in the body of the guarded choice now being compiled.
    local: HashMap<NodeKey, Value>,
    /// Values of shared nodes (by address and the variable values they were compiled on)
    /// that dominate the rest of the state's code, so that a `let` used many times is
    /// compiled once without walking it again.
    shared_nodes: HashMap<(usize, Vec<Value>), Value>,
    /// Values of shared nodes made in the body of the guarded choice now being compiled.
    local_nodes: HashMap<(usize, Vec<Value>), Value>,
    /// Whether the code now being generated is a guarded choice's body.
    in_body: bool,
}

impl Numbering {
    /// The value already computed for `key` where it dominates the code now generated.
    pub(crate) fn get(&self, key: &NodeKey) -> Option<Value> {
        self.shared
            .get(key)
            .or_else(|| {
                if self.in_body {
                    self.local.get(key)
                } else {
                    None
                }
            })
            .copied()
    }

    /// Records `v` as the value of `key` in the current scope.
    pub(crate) fn insert(&mut self, key: NodeKey, v: Value) {
        if self.in_body {
            self.local.insert(key, v);
        } else {
            self.shared.insert(key, v);
        }
    }

    /// The value compiled for shared node `key` where it dominates the code now generated.
    pub(crate) fn get_node(&self, key: &(usize, Vec<Value>)) -> Option<Value> {
        self.shared_nodes
            .get(key)
            .or_else(|| {
                if self.in_body {
                    self.local_nodes.get(key)
                } else {
                    None
                }
            })
            .copied()
    }

    /// Records `v` as the value of shared node `key` in the current scope.
    pub(crate) fn insert_node(&mut self, key: (usize, Vec<Value>), v: Value) {
        if self.in_body {
            self.local_nodes.insert(key, v);
        } else {
            self.shared_nodes.insert(key, v);
        }
    }

    /// Enters a guarded choice's body (`true`) or leaves it (`false`, forgetting its values).
    pub(crate) fn set_body(&mut self, in_body: bool) {
        if !in_body {
            self.local.clear();
            self.local_nodes.clear();
        }
        self.in_body = in_body;
    }
}
