//! The kernel IR as text (`hybridc emit kernel`): the layout, then per mode its start,
//! existence, target and terminal expressions and its choices, then the behaviors.
//!
//! Input: a [`KernelIr`]. Output: stable text for snapshots and for reading.
//! Invariant: expressions are printed in grid space: a real variable's name stands for its
//! grid index, and its point appears as `(lo + (step * real(x)))`.

use crate::expr::{Coord, GExprKind, print_expr};
use crate::kernel::{ChoiceIr, KernelIr};
use crate::ops::{Sense, format_real};
use std::fmt::Write;

/// Prints the kernel IR (`hybridc emit kernel`).
pub fn print_kernel(ir: &KernelIr) -> String {
    let m = &ir.names;
    let mut o = String::new();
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
    let l = &ir.layout;
    let _ = writeln!(
        o,
        "layout: {} states = {} modes x {} per mode",
        l.num_states,
        l.modes.len(),
        l.per_mode
    );
    for a in &l.axes {
        let _ = writeln!(
            o,
            "  axis {}: {}..{} ({} values, stride {})",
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
        let _ = writeln!(o, "  start: {}", print_expr(m, &mode.start));
        let _ = writeln!(o, "  exists: {}", print_expr(m, &mode.exists));
        let _ = writeln!(o, "  target: {}", print_expr(m, &mode.target));
        let _ = writeln!(o, "  terminal: {}", print_expr(m, &mode.terminal));
        for ci in mode.choices.clone() {
            print_choice(&mut o, ir, ci, &ir.choices[ci]);
        }
    }
    for (i, c) in ir.behavior_steps.iter().enumerate() {
        print_choice(&mut o, ir, ir.choices.len() + i, c);
    }
    for b in &ir.behaviors {
        let steps: Vec<String> = b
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
        let _ = writeln!(o, "behavior {} when {}", b.name, print_expr(m, &b.guard));
        let _ = writeln!(
            o,
            "  steps with [{}] (the first allowed), {} time per step",
            steps.join(", "),
            format_real(b.step_time)
        );
        let _ = writeln!(
            o,
            "  until {} (or a target is reached)",
            print_expr(m, &b.until)
        );
        o.push_str("  macro-step: accumulated discounted cost, discount of its duration, end distribution\n");
    }
    o
}

/// Prints one choice of `emit kernel`: its guard, cost, discount and branches.
fn print_choice(o: &mut String, ir: &KernelIr, ci: usize, c: &ChoiceIr) {
    let (m, l) = (&ir.names, &ir.layout);
    let hidden = if ci >= ir.choices.len() {
        format!(" (a step of a behavior, in mode {})", l.modes[c.mode])
    } else {
        String::new()
    };
    let _ = writeln!(
        o,
        "  choice #{ci} {}{hidden} when {}",
        c.name,
        print_expr(m, &c.guard)
    );
    let _ = writeln!(
        o,
        "    cost {} discount {}",
        print_expr(m, &c.cost),
        format_real(c.discount)
    );
    for b in &c.branches {
        let ups: Vec<String> = b
            .updates
            .iter()
            .enumerate()
            .filter(|(i, e)| !matches!(e.kind, GExprKind::State(Coord(j)) if j == *i))
            .map(|(i, e)| format!("{} := {}", m.states[i], print_expr(m, e)))
            .collect();
        let to = if b.to_mode == c.mode {
            String::new()
        } else {
            format!(" -> {}", l.modes[b.to_mode])
        };
        let ups = if ups.is_empty() {
            "stay".to_string()
        } else {
            ups.join("; ")
        };
        let _ = writeln!(
            o,
            "    | p = {}: {ups}{to} (blocked unless in range and existing)",
            print_expr(m, &b.probability)
        );
    }
}
