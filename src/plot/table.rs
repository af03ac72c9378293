//! A two-dimensional view as the seed's tables (Tables 2 and 3 of the peg-in-hole problem):
//! one row per value of the second variable, from the highest down, one column per value of
//! the first; `*` for a forbidden cell (a state that does not exist, or whose value is
//! infinite), `G` for a target.
//!
//! Input: a [`Grid`] of two axes and what each cell shows (its value or the policy's choice).
//! Output: the table as aligned text, as Markdown, or as an HTML `<table>` (the report). Invariant: values
//! are written through [`crate::results::fmt_value`], like every other output.

use super::grid::{Cell, Grid};
use crate::results::fmt_value;

/// The mark of a forbidden cell.
pub const FORBIDDEN: &str = "*";
/// The mark of a target cell.
pub const TARGET: &str = "G";

/// What a table's cells show.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Show {
    /// The value.
    Value,
    /// The name of the policy's choice.
    Policy,
}

/// The texts of a table: the corner, the column heads, and each row's head and cells, rows
/// from the highest value of the second axis down.
pub struct Texts {
    /// `z \ x`: the second variable's name over its column of heads, then the first's.
    pub corner: String,
    /// The first variable's values.
    pub columns: Vec<String>,
    /// Each row: the second variable's value and the cells.
    pub rows: Vec<(String, Vec<String>)>,
}

/// The texts of every cell of a two-axis grid; `name` names a choice index.
pub fn texts(grid: &Grid, show: Show, name: &dyn Fn(u32) -> String) -> Texts {
    let y = grid.y.as_ref();
    let corner = match y {
        Some(y) => format!("{} \\ {}", y.name, grid.x.name),
        None => grid.x.name.clone(),
    };
    let rows = (0..grid.height())
        .rev()
        .map(|j| {
            let head = y.map_or(String::new(), |y| y.labels[j].clone());
            let cells = (0..grid.width())
                .map(|i| {
                    let k = j * grid.width() + i;
                    match (grid.cells[k], show) {
                        (Cell::Missing | Cell::Infinite(_), _) => FORBIDDEN.to_string(),
                        (Cell::Target(_), _) => TARGET.to_string(),
                        (Cell::Value(v), Show::Value) => fmt_value(v),
                        (Cell::Value(_), Show::Policy) => {
                            grid.choices[k].map_or(FORBIDDEN.to_string(), name)
                        }
                    }
                })
                .collect();
            (head, cells)
        })
        .collect();
    Texts {
        corner,
        columns: grid.x.labels.clone(),
        rows,
    }
}

/// The table as aligned text: every column right-aligned to its widest entry, two spaces
/// between columns.
pub fn text(t: &Texts) -> String {
    let n = t.columns.len();
    let mut widths = vec![0usize; n + 1];
    widths[0] = t
        .rows
        .iter()
        .map(|(h, _)| h.len())
        .fold(t.corner.len(), usize::max);
    for c in 0..n {
        widths[c + 1] = t
            .rows
            .iter()
            .map(|(_, r)| r[c].len())
            .fold(t.columns[c].len(), usize::max);
    }
    let line = |first: &str, rest: &[String]| {
        let mut s = format!("{first:<w$}", w = widths[0]);
        for (c, cell) in rest.iter().enumerate() {
            s.push_str(&format!("  {cell:>w$}", w = widths[c + 1]));
        }
        s.push('\n');
        s
    };
    let mut out = line(&t.corner, &t.columns);
    for (head, cells) in &t.rows {
        out.push_str(&line(head, cells));
    }
    out
}

/// The table as Markdown (GitHub's pipe tables), numbers right-aligned; `\`, `|`, `*` and `_`
/// in a text are escaped (so `*` is a forbidden cell, not emphasis).
pub fn markdown(t: &Texts) -> String {
    let esc = |s: &str| {
        s.replace('\\', "\\\\")
            .replace('|', "\\|")
            .replace('*', "\\*")
            .replace('_', "\\_")
    };
    let mut out = format!("| {} |", esc(&t.corner));
    for c in &t.columns {
        out.push_str(&format!(" {} |", esc(c)));
    }
    out.push_str("\n|---|");
    for _ in &t.columns {
        out.push_str("---:|");
    }
    out.push('\n');
    for (head, cells) in &t.rows {
        out.push_str(&format!("| **{}** |", esc(head)));
        for c in cells {
            out.push_str(&format!(" {} |", esc(c)));
        }
        out.push('\n');
    }
    out
}

/// Escapes text for HTML.
pub fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The table as an HTML `<table>`, the row and column heads as `<th>`.
pub fn html(t: &Texts) -> String {
    let mut out = String::from("<table>\n<tr>");
    out.push_str(&format!("<th>{}</th>", html_escape(&t.corner)));
    for c in &t.columns {
        out.push_str(&format!("<th>{}</th>", html_escape(c)));
    }
    out.push_str("</tr>\n");
    for (head, cells) in &t.rows {
        out.push_str(&format!("<tr><th>{}</th>", html_escape(head)));
        for c in cells {
            out.push_str(&format!("<td>{}</td>", html_escape(c)));
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n");
    out
}
