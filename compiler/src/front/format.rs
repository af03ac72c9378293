//! `hybridc fmt`: the canonical layout of a `.hyb` text.
//!
//! Input: a source text that parses. Output: the same declarations in the canonical layout —
//! two spaces of indentation per open `{` (four more on a line that continues inside `( )` or
//! `[ ]`), one space around binary operators, `=`, `:=` and `->`, none inside brackets, before
//! `,` `;` `:` `'` or around `..` and `^`, at most one blank line in a row, no trailing
//! whitespace, one final newline — or why it cannot be given.
//!
//! Invariants:
//! - Nothing the user wrote is lost or changed in meaning: the formatter moves only spaces and
//!   blank lines (newlines separate declarations in this language, so the line structure is
//!   kept), every comment is kept verbatim (a trailing comment keeps the spaces before it, so
//!   aligned comments stay aligned), and [`format()`] checks before it returns that the text
//!   parses to the same syntax tree (spans aside) with the same comments in the same order.
//! - Formatting is idempotent: `format(format(s)) == format(s)`.

use crate::front::parser;

/// One token of the layout: what the formatter needs to know of the text.
#[derive(Clone, Debug, PartialEq)]
enum Token<'a> {
    /// A word: an identifier, a keyword or a number.
    Word(&'a str),
    /// Punctuation or an operator (multi-character ones as one token).
    Punct(&'a str),
    /// A `//` or `/* */` comment, verbatim, with the spaces that preceded it.
    Comment { text: &'a str, gap: &'a str },
    /// A line break.
    Newline,
}

/// Why a text cannot be formatted.
#[derive(Clone, Debug, PartialEq)]
pub enum FormatError {
    /// The text does not parse: its diagnostics (rendered by the caller).
    Syntax(Vec<crate::diagnostic::Diagnostic>),
    /// The layout would change the syntax tree or the comments (a bug of the formatter; the
    /// text is left as it was).
    Unsafe(String),
}

/// The canonical layout of `source`; see the module docs.
///
/// # Errors
///
/// [`FormatError::Syntax`] when `source` does not parse, [`FormatError::Unsafe`] when the
/// layout would not keep its syntax tree and comments.
pub fn format(source: &str) -> Result<String, FormatError> {
    let (before, diagnostics) = parser::parse(source);
    let Some(before) = before else {
        return Err(FormatError::Syntax(diagnostics));
    };
    let tokens = tokenize(source);
    let out = layout(&tokens);
    let (after, _) = parser::parse(&out);
    let same_tree = after.is_some_and(|a| without_spans(&a) == without_spans(&before));
    let same_comments = comments(&tokens) == comments(&tokenize(&out));
    if !same_tree || !same_comments {
        let what = if same_tree {
            "its comments"
        } else {
            "its syntax tree"
        };
        return Err(FormatError::Unsafe(format!(
            "the canonical layout of this file would change {what}; it is left as it is \
             (please report this)"
        )));
    }
    Ok(out)
}

/// The comments of a token list, in order.
fn comments<'a>(tokens: &[Token<'a>]) -> Vec<&'a str> {
    tokens
        .iter()
        .filter_map(|t| match t {
            Token::Comment { text, .. } => Some(*text),
            _ => None,
        })
        .collect()
}

/// The syntax tree's debug text with every span removed, so that two trees that differ only
/// in where their nodes are compare equal.
fn without_spans(file: &crate::ast::File) -> String {
    let text = format!("{file:?}");
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(i) = rest.find("Span {") {
        out.push_str(&rest[..i]);
        rest = rest[i..].find('}').map_or("", |j| &rest[i + j + 1..]);
    }
    out.push_str(rest);
    out
}

/// Operators and punctuation of more than one character, longest first.
const LONG_PUNCT: [&str; 9] = [":=", "->", "..", "==", "!=", "<=", ">=", "&&", "||"];

/// Splits `source` into layout tokens (whitespace other than newlines is dropped, except the
/// gap before a comment).
fn tokenize(source: &str) -> Vec<Token<'_>> {
    let bytes = source.as_bytes();
    let (mut tokens, mut i, mut gap_start) = (Vec::new(), 0, 0);
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        if c == b' ' || c == b'\t' || c == b'\r' {
            i += 1;
            continue;
        }
        if c == b'\n' {
            tokens.push(Token::Newline);
            i += 1;
        } else if source[i..].starts_with("//") {
            i = source[i..].find('\n').map_or(bytes.len(), |j| i + j);
            let gap = &source[gap_start..start];
            tokens.push(Token::Comment {
                text: &source[start..i],
                gap,
            });
        } else if source[i..].starts_with("/*") {
            i = source[i + 2..]
                .find("*/")
                .map_or(bytes.len(), |j| i + 2 + j + 2);
            let gap = &source[gap_start..start];
            tokens.push(Token::Comment {
                text: &source[start..i],
                gap,
            });
        } else if c.is_ascii_digit()
            || (c == b'.' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            i = number_end(bytes, i);
            tokens.push(Token::Word(&source[start..i]));
        } else if c.is_ascii_alphabetic() || c == b'_' {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            tokens.push(Token::Word(&source[start..i]));
        } else {
            let long = LONG_PUNCT.iter().find(|p| source[i..].starts_with(**p));
            i += long.map_or_else(
                || source[i..].chars().next().map_or(1, char::len_utf8),
                |p| p.len(),
            );
            tokens.push(Token::Punct(&source[start..i]));
        }
        gap_start = i;
    }
    tokens
}

/// The end of the number that starts at `i`: digits, a fraction (not the `..` of a range) and
/// an exponent.
fn number_end(bytes: &[u8], mut i: usize) -> usize {
    let digits = |mut i: usize| {
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    i = digits(i);
    if bytes.get(i) == Some(&b'.') && bytes.get(i + 1) != Some(&b'.') {
        i = digits(i + 1);
    }
    if matches!(bytes.get(i), Some(b'e' | b'E')) {
        let sign = usize::from(matches!(bytes.get(i + 1), Some(b'+' | b'-')));
        if bytes.get(i + 1 + sign).is_some_and(u8::is_ascii_digit) {
            i = digits(i + 1 + sign);
        }
    }
    i
}

/// Words after which an expression starts (so a `-` or `+` after them is a sign).
const EXPRESSION_STARTERS: [&str; 16] = [
    "in",
    "when",
    "if",
    "then",
    "else",
    "until",
    "where",
    "cost",
    "reward",
    "target",
    "start",
    "forbid",
    "invariant",
    "discount",
    "rate",
    "hold",
];

/// Whether the token before an operator ends an operand (so the operator is binary).
fn ends_operand(prev: Option<&Token<'_>>) -> bool {
    match prev {
        Some(Token::Word(w)) => !EXPRESSION_STARTERS.contains(w),
        Some(Token::Punct(p)) => matches!(*p, ")" | "]" | "'"),
        _ => false,
    }
}

/// Lays the tokens out; see the module docs.
fn layout(tokens: &[Token<'_>]) -> String {
    let mut out = String::new();
    let (mut braces, mut parens) = (0usize, 0usize);
    let mut blank_run = 0usize;
    for line in tokens.split(|t| *t == Token::Newline) {
        if line.is_empty() {
            blank_run += 1;
            continue;
        }
        if !out.is_empty() && blank_run > 0 {
            out.push('\n');
        }
        blank_run = 0;
        let closes_first = matches!(line[0], Token::Punct("}"));
        let depth = braces.saturating_sub(usize::from(closes_first));
        out.push_str(&"  ".repeat(depth));
        if parens > 0 {
            out.push_str("    ");
        }
        lay_line(line, &mut out);
        out.push('\n');
        for t in line {
            match t {
                Token::Punct("{") => braces += 1,
                Token::Punct("}") => braces = braces.saturating_sub(1),
                Token::Punct("(" | "[") => parens += 1,
                Token::Punct(")" | "]") => parens = parens.saturating_sub(1),
                _ => {}
            }
        }
    }
    out
}

/// Writes one line's tokens with the canonical spaces between them.
fn lay_line(line: &[Token<'_>], out: &mut String) {
    let mut prev: Option<&Token<'_>> = None;
    let mut prefix_op = false;
    for t in line {
        let space = match (prev, t) {
            (None, _) => false,
            (Some(_), Token::Comment { gap, .. }) => {
                out.push_str(if gap.is_empty() { " " } else { gap });
                prev = Some(t);
                out.push_str(comment_text(t));
                continue;
            }
            (Some(p), _) => space_between(p, t, prefix_op),
        };
        if space {
            out.push(' ');
        }
        prefix_op = matches!(t, Token::Punct("-" | "+" | "!")) && !ends_operand(prev);
        out.push_str(match t {
            Token::Word(w) | Token::Punct(w) => w,
            Token::Comment { text, .. } => text,
            Token::Newline => "",
        });
        prev = Some(t);
    }
}

/// The text of a comment token.
fn comment_text<'a>(t: &Token<'a>) -> &'a str {
    match t {
        Token::Comment { text, .. } => text,
        _ => "",
    }
}

/// Whether one space goes between `prev` and `next` (`after_prefix`: `prev` is a sign or `!`).
fn space_between(prev: &Token<'_>, next: &Token<'_>, after_prefix: bool) -> bool {
    use Token::{Punct, Word};
    if after_prefix {
        return false;
    }
    match (prev, next) {
        (Punct("(" | "["), _) | (_, Punct(")" | "]" | "," | ";" | ":" | "'")) => false,
        (Punct(".." | "^"), _) | (_, Punct(".." | "^")) => false,
        // `lqr(...) at (x = 0)`: `at` is a keyword there, not a call.
        (Word(w), Punct("(")) => EXPRESSION_STARTERS.contains(w) || *w == "at",
        (Punct(")"), Punct("(")) => false,
        _ => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spaces_are_canonical_and_signs_stay_attached() {
        let messy = "system  s\nstate x :real in[ -1 ,1 ]\ncontrol u: real in [-1,1]\n\n\n\nmode m {\n      flow { x' =u*2-1 }\ncost x^2+ abs( -x )   // aligned\n}\ntarget x>=0.5\n";
        let tidy = format(messy).unwrap();
        assert_eq!(
            tidy,
            "system s\nstate x: real in [-1, 1]\ncontrol u: real in [-1, 1]\n\nmode m {\n  flow { x' = u * 2 - 1 }\n  cost x^2 + abs(-x)   // aligned\n}\ntarget x >= 0.5\n"
        );
        assert_eq!(format(&tidy).unwrap(), tidy);
    }

    #[test]
    fn ranges_exponents_and_block_comments_are_kept() {
        let src = "/* a\n   block */\nsystem s\nstate n: int in 0..3 // the count\nconst E = 1.5e-3\ntarget n == 3\naction up { n := n + 1 } cost E\n";
        assert_eq!(format(src).unwrap(), src);
    }

    #[test]
    fn a_text_that_does_not_parse_is_refused() {
        assert!(matches!(format("system\n"), Err(FormatError::Syntax(_))));
    }
}
