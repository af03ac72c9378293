//! Rendering diagnostics as text with ariadne: the only module that touches ariadne.
//!
//! Input: diagnostics and the source they point into. Output: text in the form
//! `error[H0010]: ...` followed by `file:line:col`, the snippet with labels, notes and help.
//! Colour is used only when asked for (never in tests or when stdout is not a terminal).

use crate::diagnostic::{Diagnostic, Severity};
use ariadne::{Config, IndexType, Label, Report, ReportKind, Source};

/// Renders every diagnostic, in order, into one string.
pub fn render(diagnostics: &[Diagnostic], file_name: &str, source: &str, color: bool) -> String {
    let mut out = Vec::new();
    let cache = (file_name.to_string(), Source::from(source.to_string()));
    for diagnostic in diagnostics {
        let kind = match diagnostic.severity {
            Severity::Error => ReportKind::Error,
            Severity::Warning => ReportKind::Warning,
        };
        let clamp = |span: crate::span::Span| {
            let end = span.end.min(source.len());
            let start = span.start.min(end);
            start..end
        };
        let primary = clamp(diagnostic.span);
        let mut report = Report::build(kind, (file_name.to_string(), primary.clone()))
            .with_config(
                Config::default()
                    .with_color(color)
                    .with_index_type(IndexType::Byte),
            )
            .with_code(diagnostic.code)
            .with_message(&diagnostic.message);
        let text = if diagnostic.label.is_empty() {
            "here"
        } else {
            diagnostic.label.as_str()
        };
        // In source order: ariadne starts a new group (whose header repeats the report's
        // location) for a label that comes before the one added last.
        let mut labels: Vec<(std::ops::Range<usize>, &str)> = vec![(primary, text)];
        labels.extend(
            diagnostic
                .labels
                .iter()
                .map(|(span, text)| (clamp(*span), text.as_str())),
        );
        labels.sort_by_key(|(range, _)| range.start);
        for (range, text) in labels {
            report =
                report.with_label(Label::new((file_name.to_string(), range)).with_message(text));
        }
        for note in &diagnostic.notes {
            report = report.with_note(note);
        }
        if let Some(help) = &diagnostic.help {
            report = report.with_help(help);
        }
        // Writing into a Vec cannot fail; a failure here would be an ariadne bug.
        if report.finish().write(cache.clone(), &mut out).is_err() {
            out.extend_from_slice(diagnostic.message.as_bytes());
            out.push(b'\n');
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}
