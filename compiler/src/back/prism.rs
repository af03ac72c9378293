//! Export of the discretized model in the PRISM language, for cross-checking with Storm or
//! PRISM: discrete models as they are, gridded ones with each real variable as its grid index
//! (a comment line per real axis says how to map an index back to its point) and the
//! interpolation weights of flow steps and resets as the branch probabilities.
//!
//! Input: a [`KernelIr`] (and the precision of the comment lines' numbers). Output: the text
//! of a PRISM `mdp` and of its properties file, or a message naming what PRISM cannot
//! express.
//! Invariants: the variables keep the model's names (plus `mode` when there are several modes
//! and the Boolean sink `hyb_done`); every state is initial, so a model checker reports every
//! state; a branch that would leave a variable's range or land in a state that does not exist
//! is blocked (stays put), encoded by splitting each choice into one command per pattern of
//! blocked branches; a target state's only transition goes to the sink `hyb_done` and earns
//! the terminal term, so the value of the first property equals hybridc's value function
//! wherever an interpolated step's corners are all feasible (the export writes the weights
//! as they are; hybridc's solve renormalizes them over the feasible corners, see
//! `docs/language.md`, "State constraints").

use crate::ast::{BinOp, Sense, UnOp};
use hybridc_ir::expr::{Coord, Func, GExpr, GExprKind, GridSpace, Memo, Sub, Type};
use hybridc_ir::kernel::{ChoiceIr, KernelIr};
use hybridc_ir::num::Precision;
use std::fmt::Write;
use std::sync::Arc;

/// Most branches of one choice the export splits by blocked pattern (2^branches commands).
pub const MAX_SPLIT_BRANCHES: usize = 10;

fn num(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e15 {
        format!("{v:.1}")
    } else {
        format!("{v:e}")
    }
}

/// Most nodes one expression may be written as: PRISM text has no shared values, so a `let`
/// used twice is written twice (and `abs`, `sign`, `round` repeat their argument); beyond this
/// the export is refused instead of writing text exponential in the model's.
pub const MAX_WRITTEN_NODES: u64 = 1_000_000;

/// How many times the PRISM text of a node writes each of its operands.
fn repeats(e: &GExpr) -> u64 {
    match &e.kind {
        GExprKind::Call(Func::Abs | Func::Sign, _) => 2,
        GExprKind::Call(Func::Round, args) if args[0].ty == Type::Real => 4,
        _ => 1,
    }
}

/// The nodes the PRISM text of `e` writes, saturating.
fn written_nodes(e: &GExpr, memo: &mut Memo<u64>) -> u64 {
    e.kind.children().into_iter().fold(1, |n: u64, a| {
        let each = memo.get(a, |m, a| written_nodes(a, m));
        n.saturating_add(each.saturating_mul(repeats(e)))
    })
}

/// Prints an expression in PRISM syntax with the variables replaced by `vars`, or says that
/// it would be too long.
fn expr(e: &GExpr, vars: &[String]) -> Result<String, String> {
    let n = written_nodes(e, &mut Memo::new());
    if n > MAX_WRITTEN_NODES {
        return Err(format!(
            "an expression would be written as {n} nodes of PRISM text, over the limit of \
             {MAX_WRITTEN_NODES} (PRISM has no shared values: each use of a `let` is written out)"
        ));
    }
    expr_in(e, vars, &mut Memo::new())
}

/// [`expr`] of a node, the text of each shared node made once.
fn expr_in(
    e: &GExpr,
    vars: &[String],
    memo: &mut Memo<Result<String, String>>,
) -> Result<String, String> {
    let mut expr = |a: &Sub<GridSpace>, _: &[String]| memo.get(a, |m, a| expr_in(a, vars, m));
    Ok(match &e.kind {
        GExprKind::Int(v) => {
            if *v < 0 {
                format!("({v})")
            } else {
                v.to_string()
            }
        }
        GExprKind::Real(v) if !v.is_finite() => {
            return Err(format!(
                "PRISM has no `{v}` (the model uses an infinite constant)"
            ));
        }
        GExprKind::Real(v) => {
            if *v < 0.0 {
                format!("({})", num(*v))
            } else {
                num(*v)
            }
        }
        GExprKind::Bool(b) => b.to_string(),
        GExprKind::State(Coord(i)) => vars[*i].clone(),
        GExprKind::ToReal(a) => expr(a, vars)?,
        GExprKind::Unary(UnOp::Neg, a) => format!("(-{})", expr(a, vars)?),
        GExprKind::Unary(UnOp::Not, a) => format!("(!{})", expr(a, vars)?),
        GExprKind::Binary(op, a, b) => {
            let (x, y) = (expr(a, vars)?, expr(b, vars)?);
            let sym = match op {
                BinOp::Or => "|",
                BinOp::And => "&",
                BinOp::Eq => "=",
                BinOp::Ne => "!=",
                BinOp::Pow => return Ok(format!("pow({x}, {y})")),
                other => other.symbol(),
            };
            format!("({x} {sym} {y})")
        }
        GExprKind::If(c, a, b) => format!(
            "({} ? {} : {})",
            expr(c, vars)?,
            expr(a, vars)?,
            expr(b, vars)?
        ),
        GExprKind::Call(f, args) => {
            let a: Vec<String> = args
                .iter()
                .map(|x| expr(x, vars))
                .collect::<Result<_, _>>()?;
            match f {
                Func::Abs => format!("max({0}, -{0})", a[0]),
                Func::Min => format!("min({}, {})", a[0], a[1]),
                Func::Max => format!("max({}, {})", a[0], a[1]),
                Func::Clamp => format!("min(max({}, {}), {})", a[0], a[1], a[2]),
                Func::Floor if args[0].ty == Type::Real => format!("floor({})", a[0]),
                Func::Ceil if args[0].ty == Type::Real => format!("ceil({})", a[0]),
                Func::Round if args[0].ty == Type::Real => {
                    format!("({0} >= 0 ? floor({0} + 0.5) : ceil({0} - 0.5))", a[0])
                }
                Func::Floor | Func::Ceil | Func::Round => a[0].clone(),
                Func::Sqrt => format!("pow({}, 0.5)", a[0]),
                Func::Sign => format!("({0} > 0 ? 1 : ({0} < 0 ? -1 : 0))", a[0]),
                other => return Err(format!("PRISM has no `{}` function", other.name())),
            }
        }
        _ => return Err("behavior condition terms cannot be exported".into()),
    })
}

/// A PRISM action label for choice `ci`: its name with every character that is not a letter,
/// a digit or `_` replaced by `_`, after `cN_` so that labels stay distinct (`u=0.5` of choice
/// 3 is `c3_u_0_5`).
fn label(ci: usize, name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("c{ci}_{clean}")
}

/// The guard with its run-time finiteness tests (`!(abs(x) < inf)`, which keep a flow step
/// that yields NaN allowed so that the solver reports it) replaced by `false`: PRISM has no
/// infinity, and a model whose flows are finite does not need them.
fn finite_only(e: &GExpr) -> GExpr {
    finite_only_in(e, &mut Memo::new())
}

fn finite_only_in(e: &GExpr, memo: &mut Memo<Sub<GridSpace>>) -> GExpr {
    let mut rec = |x: &Sub<GridSpace>| memo.get(x, |m, x| Arc::new(finite_only_in(x, m)));
    let kind = match &e.kind {
        GExprKind::Unary(UnOp::Not, a) if is_finiteness_test(a) => GExprKind::Bool(false),
        GExprKind::Unary(op, a) => GExprKind::Unary(*op, rec(a)),
        GExprKind::Binary(op @ (BinOp::And | BinOp::Or), a, b) => {
            let a = rec(a);
            GExprKind::Binary(*op, a, rec(b))
        }
        other => other.clone(),
    };
    GExpr {
        kind,
        ty: e.ty,
        span: e.span,
    }
}

/// `abs(x) < inf`.
fn is_finiteness_test(e: &GExpr) -> bool {
    matches!(&e.kind, GExprKind::Binary(BinOp::Lt, a, b)
        if matches!(a.kind, GExprKind::Call(Func::Abs, _))
            && matches!(b.kind, GExprKind::Real(v) if v == f64::INFINITY))
}

/// The exported model and its properties.
pub struct PrismExport {
    /// The `.prism` text.
    pub model: String,
    /// The `.props` text; its first line computes the value function.
    pub properties: String,
}

/// Exports the IR, the comment lines' numbers in readable precision.
pub fn export(ir: &KernelIr) -> Result<PrismExport, String> {
    export_with(ir, Precision::Readable)
}

/// Exports the IR, the comment lines' numbers (each real axis's `lo` and `step`) written in
/// `precision`; the numbers of the model itself are always exact.
pub fn export_with(ir: &KernelIr, precision: Precision) -> Result<PrismExport, String> {
    let names: Vec<String> = ir.layout.axes.iter().map(|a| a.name.clone()).collect();
    let mut o = String::new();
    header(&mut o, ir, precision);
    declarations(&mut o, ir);
    let mut rewards = String::new();
    let beta = uniform_discount(ir)?;
    for mi in 0..ir.modes.len() {
        mode_commands(&mut o, &mut rewards, ir, mi, &names)?;
    }
    o.push_str("  [hyb_sink] hyb_done -> true;\nendmodule\n\n");
    o.push_str("init true endinit\n\n");
    let _ = writeln!(o, "label \"goal\" = hyb_done;\n");
    o.push_str("rewards \"value\"\n");
    o.push_str(&rewards);
    o.push_str("endrewards\n");
    Ok(PrismExport {
        model: o,
        properties: properties(ir, beta),
    })
}

/// The comment lines: the title, the modes' numbers and how to map each real axis's grid
/// index back to its point.
fn header(o: &mut String, ir: &KernelIr, precision: Precision) {
    let l = &ir.layout;
    let multi = l.modes.len() > 1;
    let _ = writeln!(
        o,
        "// {} exported by hybridc: the discretized model, every state initial.",
        ir.name
    );
    for (mi, m) in l.modes.iter().enumerate() {
        if multi {
            let _ = writeln!(o, "// mode {mi} = {m}");
        }
    }
    for a in &l.axes {
        if let Some(r) = a.real {
            // A real variable is its grid index here; the line says how to map it back.
            let _ = writeln!(
                o,
                "// grid {} lo={} step={} points={}: the variable is the grid index i of the point lo + step * i",
                a.name,
                precision.show(r.lo),
                precision.show(r.step),
                r.points
            );
            if r.boundary != hybridc_ir::kernel::Boundary::Constrained {
                // The wrap or the clamp is already in the update expressions.
                let _ = writeln!(
                    o,
                    "// grid {} is {}: steps leaving it are {} in the updates below",
                    a.name,
                    r.boundary.word(),
                    if r.boundary == hybridc_ir::kernel::Boundary::Periodic {
                        "wrapped (the point after i = points - 1 is i = 0)"
                    } else {
                        "clamped onto its ends"
                    }
                );
            }
        }
    }
}

/// `mdp`, the module's start and its variables: `mode` (with several modes), the axes and
/// the sink `hyb_done`.
fn declarations(o: &mut String, ir: &KernelIr) {
    let l = &ir.layout;
    o.push_str("mdp\n\nmodule main\n");
    if l.modes.len() > 1 {
        let _ = writeln!(o, "  mode : [0..{}];", l.modes.len() - 1);
    }
    for a in &l.axes {
        let _ = writeln!(
            o,
            "  {} : [{}..{}];",
            a.name,
            a.lo,
            a.lo + a.count as i64 - 1
        );
    }
    o.push_str("  hyb_done : bool;\n\n");
}

/// The one discount of every choice (1 without choices); an error when they differ.
fn uniform_discount(ir: &KernelIr) -> Result<f64, String> {
    let discounts: Vec<f64> = ir.choices.iter().map(|c| c.discount).collect();
    let beta = discounts.first().copied().unwrap_or(1.0);
    if discounts.iter().any(|d| *d != beta) {
        return Err(
            "the choices have different discounts; PRISM properties discount uniformly".into(),
        );
    }
    Ok(beta)
}

/// Mode `mi`'s commands into `o` and their rewards into `rewards`: the stop at a target, the
/// sink of the states that do not exist, and every choice's commands.
fn mode_commands(
    o: &mut String,
    rewards: &mut String,
    ir: &KernelIr,
    mi: usize,
    names: &[String],
) -> Result<(), String> {
    let mode = &ir.modes[mi];
    let in_mode = if ir.layout.modes.len() > 1 {
        format!("mode = {mi} & ")
    } else {
        String::new()
    };
    let exists = expr(&mode.exists, names)?;
    let target = expr(&mode.target, names)?;
    let live = format!("!hyb_done & {in_mode}{exists} & !{target}");
    let _ = writeln!(
        o,
        "  [hyb_stop] !hyb_done & {in_mode}{exists} & {target} -> (hyb_done' = true);"
    );
    // States that do not exist (forbidden, outside the invariant) are never entered; they
    // get a transition to the sink so that the model has no deadlocks.
    let _ = writeln!(
        o,
        "  [hyb_none] !hyb_done & {in_mode}!{exists} -> (hyb_done' = true);"
    );
    let _ = writeln!(
        rewards,
        "  [hyb_stop] !hyb_done & {in_mode}{exists} & {target} : {};",
        expr(&mode.terminal, names)?
    );
    for ci in mode.choices.clone() {
        choice_commands(o, rewards, ir, mi, ci, names, &live)?;
    }
    Ok(())
}

/// Choice `ci`'s commands (one per pattern of blocked branches) in the states `live`, and its
/// reward.
fn choice_commands(
    o: &mut String,
    rewards: &mut String,
    ir: &KernelIr,
    mi: usize,
    ci: usize,
    names: &[String],
    live: &str,
) -> Result<(), String> {
    let c = &ir.choices[ci];
    let label = label(ci, &c.name);
    let guard = expr(&finite_only(&c.guard), names)?;
    let b = c.branches.len();
    if b > MAX_SPLIT_BRANCHES {
        return Err(format!(
            "`{}` has {b} branches; the export splits at most {MAX_SPLIT_BRANCHES}",
            c.name
        ));
    }
    let branches = branch_encodings(ir, mi, c, names)?;
    for pattern in 0..(1usize << b) {
        let cond: Vec<String> = (0..b)
            .map(|i| {
                if pattern >> i & 1 == 1 {
                    branches[i].ok.clone()
                } else {
                    format!("!{}", branches[i].ok)
                }
            })
            .collect();
        let ups: Vec<String> = branches
            .iter()
            .enumerate()
            .map(|(i, br)| {
                if pattern >> i & 1 == 1 {
                    format!("{} : {}", br.probability, br.update)
                } else {
                    format!("{} : true", br.probability)
                }
            })
            .collect();
        let _ = writeln!(
            o,
            "  [{label}] {live} & {guard} & {} -> {};",
            cond.join(" & "),
            ups.join(" + ")
        );
    }
    let _ = writeln!(
        rewards,
        "  [{label}] {live} & {guard} : {};",
        expr(&c.cost, names)?
    );
    Ok(())
}

/// A branch in PRISM syntax.
struct BranchCode {
    /// The condition under which it is not blocked (in range, landing in a state that
    /// exists).
    ok: String,
    /// Its probability.
    probability: String,
    /// Its update (`true` when it changes nothing).
    update: String,
}

/// Each branch of choice `c` (of mode `mi`) in PRISM syntax.
fn branch_encodings(
    ir: &KernelIr,
    mi: usize,
    c: &ChoiceIr,
    names: &[String],
) -> Result<Vec<BranchCode>, String> {
    let l = &ir.layout;
    let mut out = Vec::new();
    for br in &c.branches {
        let new: Vec<String> = br
            .updates
            .iter()
            .map(|u| expr(u, names))
            .collect::<Result<_, _>>()?;
        let mut conds = Vec::new();
        for (a, v) in l.axes.iter().zip(&new) {
            conds.push(format!("{v} >= {}", a.lo));
            conds.push(format!("{v} <= {}", a.lo + a.count as i64 - 1));
        }
        conds.push(expr(&ir.modes[br.to_mode].exists, &new)?);
        let ok = format!("({})", conds.join(" & "));
        let mut assign: Vec<String> = l
            .axes
            .iter()
            .zip(&new)
            .filter(|(a, v)| **v != a.name)
            .map(|(a, v)| format!("({}' = {v})", a.name))
            .collect();
        if br.to_mode != mi {
            assign.push(format!("(mode' = {})", br.to_mode));
        }
        out.push(BranchCode {
            ok,
            probability: expr(&br.probability, names)?,
            update: if assign.is_empty() {
                "true".to_string()
            } else {
                assign.join(" & ")
            },
        });
    }
    Ok(out)
}

/// The properties file: the value function's property, discounted with `beta` below 1.
fn properties(ir: &KernelIr, beta: f64) -> String {
    let sense = if ir.sense == Sense::Minimize {
        "min"
    } else {
        "max"
    };
    if beta < 1.0 {
        format!("R{{\"value\"}}{sense}=? [ Cdiscount={beta} ]\n")
    } else {
        format!("R{{\"value\"}}{sense}=? [ F hyb_done ]\n")
    }
}
