//! `--report DIR`: one self-contained `report.html` of a command's result: its summary, its
//! warnings and diagnostics, its figures as inline SVG (drawn by the same code as `hybridc
//! plot`) and, for a two-variable discrete model, the seed's tables.
//!
//! Input: a [`Report`] (texts and the [`View`] of the values to show). Output: the HTML file.
//! Invariants: the page loads nothing (no script, no link, no image file, no font file: the
//! styles are inline and the SVG texts name the `sans-serif` family), so it reads without a
//! network or a server; every text from the model is HTML-escaped; a model of more than two
//! state variables is shown at the middle grid point of the others, as each figure's title
//! says.

use super::draw::{self, Figure};
use super::grid::{self, ViewSpec};
use super::solved::View;
use super::table::{self, Show, html_escape};
use super::{Extras, figures};
use crate::failure::Failure;
use std::path::{Path, PathBuf};

/// What a report shows.
pub struct Report<'a> {
    /// The command line it reports (`hybridc run examples/peg_in_hole.hyb`).
    pub command: String,
    /// The summary the command printed.
    pub summary: String,
    /// The command's warnings (and why a solve stopped early).
    pub warnings: Vec<String>,
    /// The diagnostics of the model, rendered without colour.
    pub diagnostics: String,
    /// The values to draw.
    pub view: View<'a>,
    /// A trajectory and learning curves to draw beside them.
    pub extras: Extras,
}

/// Most columns of a table in the report (a wider grid is shown by its figures only).
const MAX_TABLE_COLUMNS: usize = 30;

/// The tables of the report: for a two-variable discrete model, the values and the policy of
/// each mode in the seed's layout.
fn tables(view: &View) -> Result<Vec<(String, table::Texts)>, Failure> {
    let axes = &view.ir.layout.axes;
    let discrete = axes.len() == 2 && axes.iter().all(|a| a.real.is_none());
    if !discrete || axes[0].count as usize > MAX_TABLE_COLUMNS {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for mode in &view.ir.layout.modes {
        let spec = ViewSpec {
            mode: Some(mode.clone()),
            ..ViewSpec::default()
        };
        let g = grid::grid(view, &spec)?;
        let in_mode = if view.ir.layout.modes.len() > 1 {
            format!(" in mode {mode}")
        } else {
            String::new()
        };
        for (show, what) in [(Show::Value, "Values"), (Show::Policy, "Policy")] {
            let texts = table::texts(&g, show, &|c| view.planner.choice_name(c));
            out.push((format!("{what}{in_mode}"), texts));
        }
    }
    Ok(out)
}

/// An SVG figure made to scale with the page: its fixed size gives way to the page's width
/// (its view box keeps the proportions).
fn inline_svg(figure: &Figure) -> Result<String, Failure> {
    let svg = draw::svg(figure).map_err(|e| Failure::Io(format!("cannot draw a figure: {e}")))?;
    let (w, h) = draw::SIZE;
    let fixed = format!("width=\"{w}\" height=\"{h}\"");
    Ok(svg.replacen(&fixed, "width=\"100%\" role=\"img\"", 1))
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1000px;color:#111;\
background:#fff}h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid \
#ccc}pre{background:#f4f4f4;padding:.8em;overflow-x:auto}table{border-collapse:collapse;\
margin:.5em 0}th,td{border:1px solid #bbb;padding:.2em .6em;text-align:right}th{background:\
#eee}ul.warnings li{color:#8a4b00}figure{margin:1em 0}figcaption{color:#555}";

/// The report as HTML text.
pub fn html(report: &Report) -> Result<String, Failure> {
    let view = &report.view;
    let spec = ViewSpec {
        middle: true,
        ..ViewSpec::default()
    };
    let figures = figures(view, &spec, &report.extras)?;
    let title = format!("hybridc report: {}", html_escape(view.name));
    let mut h = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{title}</h1>\n\
         <p><code>{}</code></p>\n<h2>Summary</h2>\n<pre>{}</pre>\n<h2>Warnings</h2>\n",
        html_escape(&report.command),
        html_escape(&report.summary)
    );
    if report.warnings.is_empty() && report.diagnostics.trim().is_empty() {
        h.push_str("<p>None.</p>\n");
    }
    if !report.warnings.is_empty() {
        h.push_str("<ul class=\"warnings\">\n");
        for w in &report.warnings {
            h.push_str(&format!("<li>{}</li>\n", html_escape(w)));
        }
        h.push_str("</ul>\n");
    }
    if !report.diagnostics.trim().is_empty() {
        h.push_str(&format!(
            "<pre>{}</pre>\n",
            html_escape(&report.diagnostics)
        ));
    }
    h.push_str("<h2>Figures</h2>\n");
    for (stem, figure) in &figures {
        h.push_str(&format!(
            "<figure id=\"{stem}\">\n{}\n<figcaption>{stem}</figcaption>\n</figure>\n",
            inline_svg(figure)?
        ));
    }
    let tables = tables(view)?;
    if !tables.is_empty() {
        h.push_str(&format!(
            "<h2>Tables</h2>\n<p>Rows from the highest value of the second variable down; \
             <code>{}</code> forbidden, <code>{}</code> target.</p>\n",
            table::FORBIDDEN,
            table::TARGET
        ));
        for (caption, texts) in &tables {
            h.push_str(&format!(
                "<h3>{}</h3>\n{}",
                html_escape(caption),
                table::html(texts)
            ));
        }
    }
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

/// Writes `DIR/report.html` (the directory created when missing) and returns its path.
pub fn write(dir: &Path, report: &Report) -> Result<PathBuf, Failure> {
    let text = html(report)?;
    let path = dir.join("report.html");
    std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&path, text))
        .map_err(|e| Failure::Io(format!("cannot write {}: {e}", path.display())))?;
    Ok(path)
}
