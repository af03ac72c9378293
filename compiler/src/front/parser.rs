//! Parsing: source text to the AST, with every syntax error as a diagnostic.
//!
//! Input: the source text. Output: `(Option<ast::File>, Vec<Diagnostic>)`; the file is `None`
//! only when the text does not follow the grammar. Invariants: pest's `Rule` and `Pair` types
//! never leave this module; parse errors name what was expected in the language's words; the
//! pre-scan bounds nesting depth and expression length before pest runs, so no input can
//! overflow the stack or take more than linear work per token.

use crate::ast::*;
use crate::diagnostic::{Diagnostic, codes};
use crate::span::Span;
use pest::Parser as _;
use pest::iterators::Pair;
use pest::pratt_parser::{Assoc, Op, PrattParser};
use std::cell::RefCell;
use std::sync::LazyLock;

mod grammar {
    #![allow(missing_docs)]
    #[derive(pest_derive::Parser)]
    #[grammar = "../grammar/hyb.pest"]
    pub(super) struct HybParser;
}
use grammar::{HybParser, Rule};

/// Deepest nesting of brackets accepted.
pub const MAX_NESTING: usize = 100;
/// Most `if`s in one declaration, and most prefix operators in a row.
pub const MAX_CHAIN: usize = 100;
/// Most operands in one expression (before parenthesized sub-expressions).
pub const MAX_TERMS: usize = 10_000;

/// Parses a whole file.
pub fn parse(source: &str) -> (Option<File>, Vec<Diagnostic>) {
    let prepared = match prescan(source) {
        Ok(text) => text,
        Err(d) => return (None, vec![d]),
    };
    let pairs = match HybParser::parse(Rule::file, &prepared) {
        Ok(pairs) => pairs,
        Err(e) => return (None, vec![syntax_error(&e, source)]),
    };
    let builder = Builder {
        errors: RefCell::new(Vec::new()),
    };
    let file = pairs
        .into_iter()
        .next()
        .map(|p| builder.file(p))
        .filter(|_| builder.errors.borrow().is_empty());
    (file, builder.errors.into_inner())
}

/// Checks the text's bracket nesting, comments and chains, and returns it with every newline
/// inside `( )` or `[ ]` replaced by a space (byte offsets are unchanged).
fn prescan(source: &str) -> Result<String, Diagnostic> {
    let bytes = source.as_bytes();
    if let Some(pos) = bytes.iter().position(|&b| b == 0) {
        return Err(Diagnostic::error(
            codes::NOT_TEXT,
            "the file contains a NUL byte: it is not a .hyb text file",
            Span::new(pos, pos + 1),
        )
        .with_label("NUL byte here"));
    }
    let mut out = bytes.to_vec();
    // A UTF-8 byte-order mark at the start is not part of the text.
    if out.starts_with(&[0xEF, 0xBB, 0xBF]) {
        out[..3].copy_from_slice(b"   ");
    }
    let mut stack: Vec<(u8, usize)> = Vec::new();
    let mut ifs_in_declaration = 0usize;
    let mut prefix_run = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'/' && bytes.get(i + 1) == Some(&b'/') {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        if b == b'/' && bytes.get(i + 1) == Some(&b'*') {
            let start = i;
            i += 2;
            loop {
                if i + 1 >= bytes.len() {
                    return Err(Diagnostic::error(
                        codes::UNTERMINATED_COMMENT,
                        "this comment is never closed",
                        Span::new(start, start + 2),
                    )
                    .with_label("comment starts here")
                    .with_help("close it with `*/`"));
                }
                if bytes[i] == b'*' && bytes[i + 1] == b'/' {
                    i += 2;
                    break;
                }
                i += 1;
            }
            continue;
        }
        match b {
            b'(' | b'[' | b'{' => {
                stack.push((b, i));
                if stack.len() > MAX_NESTING {
                    return Err(Diagnostic::error(
                        codes::TOO_COMPLEX,
                        format!("brackets nested more than {MAX_NESTING} deep"),
                        Span::new(i, i + 1),
                    )
                    .with_label("this bracket is too deep")
                    .with_help("name parts of the expression with `let`"));
                }
            }
            b')' | b']' | b'}' => {
                stack.pop();
            }
            b'\n' => match stack.last() {
                Some((b'(', _)) | Some((b'[', _)) => out[i] = b' ',
                _ => ifs_in_declaration = 0,
            },
            b';' => ifs_in_declaration = 0,
            _ => {}
        }
        let is_prefix =
            (b == b'-' || b == b'!') && !matches!(bytes.get(i + 1), Some(b'=') | Some(b'>'));
        if is_prefix {
            prefix_run += 1;
            if prefix_run > MAX_CHAIN {
                return Err(Diagnostic::error(
                    codes::TOO_COMPLEX,
                    format!("more than {MAX_CHAIN} prefix operators in a row"),
                    Span::new(i, i + 1),
                )
                .with_label("too many here"));
            }
        } else if !b.is_ascii_whitespace() {
            prefix_run = 0;
        }
        if b == b'i'
            && bytes.get(i + 1) == Some(&b'f')
            && !bytes
                .get(i + 2)
                .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'))
        {
            ifs_in_declaration += 1;
            if ifs_in_declaration > MAX_CHAIN {
                return Err(Diagnostic::error(
                    codes::TOO_COMPLEX,
                    format!("more than {MAX_CHAIN} `if`s in one declaration"),
                    Span::new(i, i + 2),
                )
                .with_label("too many here")
                .with_help("name parts of the expression with `let`"));
            }
        }
        i += 1;
    }
    if let Some(&(b, at)) = stack.last() {
        let (open, close) = match b {
            b'(' => ("(", ")"),
            b'[' => ("[", "]"),
            _ => ("{", "}"),
        };
        return Err(Diagnostic::error(
            codes::SYNTAX,
            format!("this `{open}` is never closed"),
            Span::new(at, at + 1),
        )
        .with_label("opened here")
        .with_help(format!("close it with `{close}`")));
    }
    // Only ASCII newlines were replaced by spaces, so the text stays valid UTF-8.
    Ok(String::from_utf8(out)
        .unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned()))
}

/// The language's words for what the parser expected at a failure.
fn describe(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::EOI => "end of file",
        Rule::ident => "a name",
        Rule::word => "a word",
        Rule::expr | Rule::paren | Rule::if_expr | Rule::call | Rule::number | Rule::boolean => {
            "an expression"
        }
        Rule::cond_atom | Rule::blocked | Rule::jumped | Rule::steps | Rule::time => {
            "an expression"
        }
        Rule::in_mode => "`in`",
        Rule::neg | Rule::not => "an expression",
        Rule::or | Rule::and => "an operator",
        Rule::eq | Rule::ne | Rule::le | Rule::ge | Rule::lt | Rule::gt => "an operator",
        Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::rem | Rule::pow => "an operator",
        Rule::system_decl | Rule::k_system => "`system NAME`",
        Rule::const_decl | Rule::k_const => "`const`",
        Rule::let_decl | Rule::k_let => "`let`",
        Rule::state_decl | Rule::k_state => "`state`",
        Rule::control_decl | Rule::k_control => "`control`",
        Rule::real_domain | Rule::k_real => "`real`",
        Rule::int_domain | Rule::k_int => "`int`",
        Rule::value_set => "`{`",
        Rule::boundary | Rule::periodic | Rule::clamp_word => "`periodic` or `clamp`",
        Rule::objective_decl | Rule::k_objective => "`objective`",
        Rule::minimize | Rule::k_minimize => "`minimize`",
        Rule::maximize | Rule::k_maximize => "`maximize`",
        Rule::term_word | Rule::k_cost => "`cost`",
        Rule::k_reward => "`reward`",
        Rule::term_clause | Rule::running_decl => "`cost`",
        Rule::discount_decl | Rule::k_discount => "`discount`",
        Rule::discount_rate | Rule::k_rate => "`rate`",
        Rule::target_decl | Rule::k_target => "`target`",
        Rule::start_decl | Rule::k_start => "`start`",
        Rule::start_in_mode | Rule::k_in => "`in`",
        Rule::k_where => "`where`",
        Rule::forbid_decl | Rule::k_forbid => "`forbid`",
        Rule::mode_decl | Rule::k_mode => "`mode`",
        Rule::invariant_decl | Rule::k_invariant => "`invariant`",
        Rule::flow_decl | Rule::k_flow => "`flow`",
        Rule::ode => "an equation `x' = ...`",
        Rule::action_decl | Rule::k_action => "`action`",
        Rule::jump_decl | Rule::k_jump => "`jump`",
        Rule::switch_decl | Rule::k_switch => "`switch`",
        Rule::guard | Rule::k_when => "`when`",
        Rule::update_block => "`{`",
        Rule::branch => "a branch `P: x := ...`",
        Rule::update => "an update `x := ...`",
        Rule::dest_any | Rule::k_any => "`any in [A, B]`",
        Rule::dest_one_of | Rule::k_one | Rule::k_of => "`one of {...}`",
        Rule::behavior_decl | Rule::k_behavior => "`behavior`",
        Rule::repeat_body | Rule::k_repeat => "`repeat`",
        Rule::hold_body | Rule::k_hold => "`hold`",
        Rule::held => "a control or `(u, w)`",
        Rule::hold_law | Rule::law_tuple => "a law",
        Rule::lqr_law | Rule::k_lqr => "`lqr`",
        Rule::lqr_weight => "a weight `Q = [...]`",
        Rule::matrix | Rule::matrix_row => "a matrix `[...]`",
        Rule::point | Rule::k_at => "`at (x = X0, ...)`",
        Rule::k_until => "`until`",
        Rule::solve_block | Rule::k_solve => "`solve`",
        Rule::learn_block | Rule::k_learn => "`learn`",
        Rule::setting | Rule::axis_setting | Rule::word_setting | Rule::number_setting => {
            "a setting"
        }
        Rule::setting_name => "a setting",
        Rule::k_if => "`if`",
        Rule::k_then => "`then`",
        Rule::k_else => "`else`",
        Rule::file => "a declaration",
        _ => return None,
    })
}

fn syntax_error(e: &pest::error::Error<Rule>, source: &str) -> Diagnostic {
    use pest::error::{ErrorVariant, InputLocation};
    let pos = match e.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    };
    let pos = pos.min(source.len());
    // Point at the offending token (or the end of file).
    let rest = &source[pos..];
    let len = rest
        .char_indices()
        .take_while(|(_, c)| c.is_alphanumeric() || *c == '_')
        .map(|(i, c)| i + c.len_utf8())
        .last()
        .unwrap_or_else(|| rest.chars().next().map_or(0, char::len_utf8));
    let found = if rest.is_empty() {
        "end of file".to_string()
    } else if rest.starts_with('\n') || rest.starts_with("\r\n") {
        "end of line".to_string()
    } else {
        format!("`{}`", &rest[..len])
    };
    let span = Span::new(pos, pos + len);
    if let Some(d) = domain_written_the_other_way(source, pos) {
        return d;
    }
    match &e.variant {
        ErrorVariant::ParsingError { positives, .. } => {
            let mut words: Vec<&str> = positives.iter().filter_map(|r| describe(*r)).collect();
            // Where the file could end, a new declaration could begin as well: the declaration
            // on this line is complete and what follows needs its own line.
            let line_start = source[..pos]
                .trim_end_matches([' ', '\t', '\r'])
                .ends_with('\n');
            if found != "end of file" {
                words.retain(|w| !(line_start && *w == "end of file"));
                for w in words.iter_mut() {
                    if *w == "end of file" {
                        *w = "a new line or `;`";
                    }
                }
            }
            words.sort_unstable();
            words.dedup();
            let expected = match words.len() {
                0 => "something else".to_string(),
                1 => words[0].to_string(),
                n => format!("{} or {}", words[..n - 1].join(", "), words[n - 1]),
            };
            let mut d = Diagnostic::error(
                codes::SYNTAX,
                format!("expected {expected}, found {found}"),
                span,
            )
            .with_label(format!("expected {expected}"));
            if source.trim_start().is_empty()
                || pos == 0 && !source.trim_start().starts_with("system")
            {
                d = d.with_help("a .hyb file starts with `system NAME`");
            } else if let Some(keyword) = crate::check::closest(
                &rest[..len],
                words
                    .iter()
                    .filter_map(|w| w.strip_prefix('`').and_then(|w| w.strip_suffix('`'))),
            )
            .filter(|k| len > 0 && *k != &rest[..len])
            {
                d = d.with_help(format!("did you mean `{keyword}`?"));
            } else if is_reserved(&rest[..len]) && words.contains(&"a name") {
                d = d.with_help(format!(
                    "`{}` is a reserved word of the language; choose another name",
                    &rest[..len]
                ));
            } else if (found == "`grid`" || found == "`levels`" || found == "`points`")
                && declares_a_variable(&source[..pos])
            {
                d = d.with_help(format!(
                    "a grid is set in the `solve` block, not on the declaration: \
                     `solve {{ {} NAME: POINTS }}`",
                    if found == "`grid`" { "grid" } else { "control" }
                ));
            } else if found == "end of line" && words == ["`in`"] {
                d = d.with_help(
                    "a variable's domain follows `in`: `real in [LO, HI]` or `int in LO..HI`",
                );
            } else if found == "end of line" {
                d = d.with_help(
                    "a declaration ends at the end of its line; to continue an expression, wrap it in parentheses",
                );
            } else if found == "`,`" && after_assignment(&source[..pos]) {
                d = d.with_help(
                    "the assignments of one branch are separated by `;` or a new line: `x := x + 1; y := 0`",
                );
            }
            d
        }
        ErrorVariant::CustomError { message } => {
            Diagnostic::error(codes::TOO_COMPLEX, message.clone(), span)
        }
    }
}

/// A real interval written as an int range (`real in -1..1`, `real in 0 .. 10`) or an int
/// range as a real interval (`int in [0, 5]`): where the parser gave up at the domain's
/// first word, the diagnostic points at what follows `in` and shows the other spelling.
fn domain_written_the_other_way(source: &str, pos: usize) -> Option<Diagnostic> {
    let line_start = source[..pos].rfind('\n').map_or(0, |i| i + 1);
    let skip =
        |at: usize| at + source[at..].len() - source[at..].trim_start_matches([' ', '\t']).len();
    // The `real` or `int` of a declaration on this line, and where its domain starts.
    let (word, domain) = ["real", "int"]
        .into_iter()
        .find_map(|w| {
            let line = &source[line_start..pos.max(line_start)];
            let at = line_start
                + line.rfind(&format!(": {w}")).map(|i| i + 2).or_else(|| {
                    line.rfind(w)
                        .filter(|&i| i == 0 || line[..i].ends_with([' ', ':']))
                })?;
            let after = skip(at + w.len());
            let domain = source[after..].starts_with("in").then(|| skip(after + 2))?;
            (pos == at || pos == domain).then_some((w, domain))
        })
        .or_else(|| {
            let rest = &source[pos..];
            let w = ["real", "int"].into_iter().find(|w| rest.starts_with(w))?;
            let after = skip(pos + w.len());
            source[after..]
                .starts_with("in")
                .then(|| (w, skip(after + 2)))
        })?;
    let line_end = source[domain..]
        .find('\n')
        .map_or(source.len(), |i| domain + i);
    let text = source[domain..line_end].trim_end_matches(['\r', ' ', '\t']);
    let (message, help) = if word == "real" && !text.starts_with('[') {
        (
            "a real interval is written `[LO, HI]`",
            format!(
                "write `real in [LO, HI]` (the grid's points are set by `grid NAME: POINTS` in \
                 `solve`); `LO..HI` is the range of an `int`{}",
                text.split_once("..")
                    .map(|(a, b)| format!(": `real in [{}, {}]`", a.trim(), b.trim()))
                    .unwrap_or_default()
            ),
        )
    } else if word == "int" && text.starts_with('[') {
        (
            "an int range is written `LO..HI`",
            "write `int in LO..HI` (both ends included); `[LO, HI]` is the interval of a `real`"
                .to_string(),
        )
    } else {
        return None;
    };
    let end = if text.is_empty() {
        domain
    } else {
        domain + text.len()
    };
    Some(
        Diagnostic::error(codes::SYNTAX, message, Span::new(domain, end.max(domain)))
            .with_label(message)
            .with_help(help),
    )
}

/// Whether the line that `before` ends in declares a state or a control.
fn declares_a_variable(before: &str) -> bool {
    let line = before.rsplit('\n').next().unwrap_or("").trim_start();
    line.starts_with("state ") || line.starts_with("control ")
}

/// Whether `before` ends inside an assignment (`name := ...`) that no `{`, `|`, `;` or new
/// line has closed: a `,` there was meant to start the next assignment.
fn after_assignment(before: &str) -> bool {
    let mut depth = 0i32;
    for (i, c) in before.char_indices().rev() {
        match c {
            ')' | ']' => depth += 1,
            '(' | '[' if depth > 0 => depth -= 1,
            '(' | '[' => return false,
            '{' | '|' | ';' | '\n' => return false,
            '=' if depth == 0 && before[..i].ends_with(':') => return true,
            _ => {}
        }
    }
    false
}

static PRATT: LazyLock<PrattParser<Rule>> = LazyLock::new(|| {
    PrattParser::new()
        .op(Op::infix(Rule::or, Assoc::Left))
        .op(Op::infix(Rule::and, Assoc::Left))
        .op(Op::infix(Rule::eq, Assoc::Left)
            | Op::infix(Rule::ne, Assoc::Left)
            | Op::infix(Rule::lt, Assoc::Left)
            | Op::infix(Rule::le, Assoc::Left)
            | Op::infix(Rule::gt, Assoc::Left)
            | Op::infix(Rule::ge, Assoc::Left))
        .op(Op::infix(Rule::add, Assoc::Left) | Op::infix(Rule::sub, Assoc::Left))
        .op(Op::infix(Rule::mul, Assoc::Left)
            | Op::infix(Rule::div, Assoc::Left)
            | Op::infix(Rule::rem, Assoc::Left))
        .op(Op::prefix(Rule::neg) | Op::prefix(Rule::not))
        .op(Op::infix(Rule::pow, Assoc::Right))
});

struct Builder {
    errors: RefCell<Vec<Diagnostic>>,
}

fn span_of(p: &Pair<Rule>) -> Span {
    let s = p.as_span();
    Span::new(s.start(), s.end())
}

impl Builder {
    fn error(&self, d: Diagnostic) {
        self.errors.borrow_mut().push(d);
    }

    fn ident(&self, p: Pair<Rule>) -> Ident {
        Ident {
            name: p.as_str().to_string(),
            span: span_of(&p),
        }
    }

    fn file(&self, p: Pair<Rule>) -> File {
        let mut inner = p.into_inner();
        let system_pair = inner.next().and_then(|s| s.into_inner().nth(1));
        let system = match system_pair {
            Some(s) => self.ident(s),
            None => Ident {
                name: String::new(),
                span: Span::default(),
            },
        };
        let mut items = Vec::new();
        for p in inner {
            if p.as_rule() == Rule::EOI {
                continue;
            }
            items.push(self.item(p));
        }
        File { system, items }
    }

    fn item(&self, p: Pair<Rule>) -> Item {
        let span = span_of(&p);
        let rule = p.as_rule();
        let mut it = p.clone().into_inner().filter(|q| !is_keyword(q.as_rule()));
        let kind = match rule {
            Rule::const_decl => {
                let n = self.ident(it.next().expect("grammar: const name"));
                ItemKind::Const(n, self.expr(it.next().expect("grammar: const value")))
            }
            Rule::let_decl => {
                let n = self.ident(it.next().expect("grammar: let name"));
                ItemKind::Let(n, self.expr(it.next().expect("grammar: let value")))
            }
            Rule::state_decl => {
                let n = self.ident(it.next().expect("grammar: state name"));
                let d = it.next().expect("grammar: state domain");
                let is_real = d.as_rule() == Rule::real_domain;
                let (lo, hi) = self.two_exprs(d);
                let boundary = it.next().map(|b| {
                    let at = span_of(&b);
                    let word = b.into_inner().next().map(|w| w.as_rule());
                    let kind = if word == Some(Rule::periodic) {
                        Boundary::Periodic
                    } else {
                        Boundary::Clamp
                    };
                    (kind, at)
                });
                ItemKind::State(
                    n,
                    if is_real {
                        StateDomain::Real(lo, hi)
                    } else {
                        StateDomain::Int(lo, hi)
                    },
                    boundary,
                )
            }
            Rule::control_decl => {
                let n = self.ident(it.next().expect("grammar: control name"));
                let d = it.next().expect("grammar: control domain");
                if d.as_rule() == Rule::real_domain {
                    let (lo, hi) = self.two_exprs(d);
                    ItemKind::Control(n, ControlDomain::Real(lo, hi))
                } else {
                    ItemKind::Control(n, ControlDomain::Set(self.value_set(d)))
                }
            }
            Rule::objective_decl => {
                let s = it.next().expect("grammar: sense");
                let w = it.next().expect("grammar: word");
                ItemKind::Objective {
                    sense: if s.as_rule() == Rule::minimize {
                        Sense::Minimize
                    } else {
                        Sense::Maximize
                    },
                    sense_span: span_of(&s),
                    word: term_word(&w),
                    word_span: span_of(&w),
                }
            }
            Rule::discount_decl => {
                let d = it.next().expect("grammar: discount");
                if d.as_rule() == Rule::discount_rate {
                    let e = d
                        .into_inner()
                        .find(|q| q.as_rule() == Rule::expr)
                        .expect("grammar: rate");
                    ItemKind::DiscountRate(self.expr(e))
                } else {
                    ItemKind::Discount(self.expr(d))
                }
            }
            Rule::target_decl => {
                let g = self.expr(it.next().expect("grammar: target guard"));
                ItemKind::Target(g, it.next().map(|t| self.term(t)))
            }
            Rule::start_decl => {
                let s = it.next().expect("grammar: start");
                if s.as_rule() == Rule::start_in_mode {
                    let mut si = s.into_inner().filter(|q| !is_keyword(q.as_rule()));
                    let m = self.ident(si.next().expect("grammar: start mode"));
                    ItemKind::StartIn(m, si.next().map(|g| self.expr(g)))
                } else {
                    ItemKind::Start(self.expr(s))
                }
            }
            Rule::forbid_decl => ItemKind::Forbid(self.expr(it.next().expect("grammar: forbid"))),
            Rule::mode_decl => {
                let n = self.ident(it.next().expect("grammar: mode name"));
                ItemKind::Mode(n, it.map(|q| self.mode_item(q)).collect())
            }
            Rule::behavior_decl => ItemKind::Behavior(self.behavior(p)),
            Rule::solve_block => ItemKind::Solve(it.map(|q| self.setting(q)).collect()),
            Rule::learn_block => ItemKind::Learn(it.map(|q| self.setting(q)).collect()),
            _ => ItemKind::ModeItem(self.mode_item(p)),
        };
        Item { kind, span }
    }

    fn two_exprs(&self, p: Pair<Rule>) -> (Expr, Expr) {
        let mut es = p.into_inner().filter(|q| q.as_rule() == Rule::expr);
        let lo = self.expr(es.next().expect("grammar: low end"));
        let hi = self.expr(es.next().expect("grammar: high end"));
        (lo, hi)
    }

    fn value_set(&self, p: Pair<Rule>) -> Vec<Expr> {
        p.into_inner()
            .filter(|q| q.as_rule() == Rule::expr)
            .map(|q| self.expr(q))
            .collect()
    }

    fn term(&self, p: Pair<Rule>) -> Term {
        let mut it = p.into_inner();
        let w = it.next().expect("grammar: term word");
        Term {
            word: term_word(&w),
            word_span: span_of(&w),
            value: self.expr(it.next().expect("grammar: term value")),
        }
    }

    fn mode_item(&self, p: Pair<Rule>) -> ModeItem {
        let span = span_of(&p);
        let rule = p.as_rule();
        let mut it = p
            .into_inner()
            .filter(|q| !is_keyword(q.as_rule()))
            .peekable();
        let kind = match rule {
            Rule::invariant_decl => {
                ModeItemKind::Invariant(self.expr(it.next().expect("grammar: invariant")))
            }
            Rule::flow_decl => ModeItemKind::Flow(
                it.map(|ode| {
                    let mut oi = ode.into_inner();
                    let v = self.ident(oi.next().expect("grammar: ode variable"));
                    (v, self.expr(oi.next().expect("grammar: ode rhs")))
                })
                .collect(),
            ),
            Rule::running_decl => {
                let mut parts = it;
                let w = parts.next().expect("grammar: running word");
                ModeItemKind::Running(Term {
                    word: term_word(&w),
                    word_span: span_of(&w),
                    value: self.expr(parts.next().expect("grammar: running value")),
                })
            }
            Rule::action_decl => {
                let name = self.ident(it.next().expect("grammar: action name"));
                let mut guard = None;
                let mut branches = Vec::new();
                let mut term = None;
                for q in it {
                    match q.as_rule() {
                        Rule::guard => guard = Some(self.guard(q)),
                        Rule::update_block => branches = self.update_block(q),
                        Rule::term_clause => term = Some(self.term(q)),
                        _ => {}
                    }
                }
                ModeItemKind::Action(Action {
                    name,
                    guard,
                    branches,
                    term,
                })
            }
            Rule::jump_decl | Rule::switch_decl => {
                let mut name = None;
                let mut guard = None;
                let mut target = None;
                let mut resets = Vec::new();
                let mut term = None;
                for q in it {
                    match q.as_rule() {
                        Rule::ident => {
                            if q_after_arrow(&q) {
                                target = Some(self.ident(q));
                            } else {
                                name = Some(self.ident(q));
                            }
                        }
                        Rule::expr => guard = Some(self.expr(q)),
                        Rule::guard => guard = Some(self.guard(q)),
                        Rule::update_block => resets = self.update_block(q),
                        Rule::term_clause => term = Some(self.term(q)),
                        _ => {}
                    }
                }
                let j = Jump {
                    name,
                    guard,
                    target: target.unwrap_or(Ident {
                        name: String::new(),
                        span,
                    }),
                    resets,
                    term,
                };
                if rule == Rule::jump_decl {
                    ModeItemKind::Jump(j)
                } else {
                    ModeItemKind::Switch(j)
                }
            }
            _ => ModeItemKind::Invariant(Expr {
                kind: ExprKind::Bool(true),
                span,
            }),
        };
        ModeItem { kind, span }
    }

    fn guard(&self, p: Pair<Rule>) -> Expr {
        let e = p
            .into_inner()
            .find(|q| q.as_rule() == Rule::expr)
            .expect("grammar: guard expression");
        self.expr(e)
    }

    fn update_block(&self, p: Pair<Rule>) -> Vec<Branch> {
        let mut branches = Vec::new();
        for b in p.into_inner() {
            let bspan = span_of(&b);
            let mut probability = None;
            let mut updates = Vec::new();
            for q in b.into_inner() {
                match q.as_rule() {
                    Rule::expr => probability = Some(self.expr(q)),
                    Rule::update => updates.push(self.update(q)),
                    _ => {}
                }
            }
            if probability.is_none() && updates.is_empty() {
                continue;
            }
            branches.push(Branch {
                probability,
                updates,
                span: bspan,
            });
        }
        branches
    }

    fn update(&self, p: Pair<Rule>) -> Update {
        let span = span_of(&p);
        let mut it = p.into_inner();
        let target = self.ident(it.next().expect("grammar: update target"));
        let v = it.next().expect("grammar: update value");
        let value = match v.as_rule() {
            Rule::dest_any => {
                let (a, b) = self.two_exprs(v);
                UpdateValue::Any(a, b)
            }
            Rule::dest_one_of => {
                let set = v
                    .into_inner()
                    .find(|q| q.as_rule() == Rule::value_set)
                    .expect("grammar: one of set");
                UpdateValue::OneOf(self.value_set(set))
            }
            _ => UpdateValue::Expr(self.expr(v)),
        };
        Update {
            target,
            value,
            span,
        }
    }

    fn behavior(&self, p: Pair<Rule>) -> Behavior {
        let mut it = p.into_inner().filter(|q| !is_keyword(q.as_rule()));
        let name = self.ident(it.next().expect("grammar: behavior name"));
        let mut guard = None;
        let mut body = None;
        for q in it {
            match q.as_rule() {
                Rule::guard => guard = Some(self.guard(q)),
                Rule::repeat_body => {
                    let mut bi = q.into_inner().filter(|r| !is_keyword(r.as_rule()));
                    let action = self.ident(bi.next().expect("grammar: repeated action"));
                    let until = self.expr(bi.next().expect("grammar: until"));
                    body = Some(BehaviorBody::Repeat { action, until });
                }
                Rule::hold_body => body = Some(self.hold(q)),
                _ => {}
            }
        }
        Behavior {
            name,
            guard,
            body: body.expect("grammar: behavior body"),
        }
    }

    /// `hold CONTROLS = LAW [in MODE] until COND`.
    fn hold(&self, p: Pair<Rule>) -> BehaviorBody {
        let mut controls = Vec::new();
        let mut law = None;
        let mut mode = None;
        let mut until = None;
        for r in p.into_inner().filter(|r| !is_keyword(r.as_rule())) {
            match r.as_rule() {
                Rule::held => controls = r.into_inner().map(|c| self.ident(c)).collect(),
                Rule::hold_law => law = Some(self.law(r)),
                Rule::ident => mode = Some(self.ident(r)),
                Rule::expr => until = Some(self.expr(r)),
                _ => {}
            }
        }
        BehaviorBody::Hold {
            controls,
            law: law.expect("grammar: law"),
            mode,
            until: until.expect("grammar: until"),
        }
    }

    /// A `hold` law: expressions, or `lqr(...) at (...)`.
    fn law(&self, p: Pair<Rule>) -> Law {
        let inner = p.into_inner().next().expect("grammar: law kind");
        match inner.as_rule() {
            Rule::expr => Law::Exprs(vec![self.expr(inner)]),
            Rule::law_tuple => Law::Exprs(inner.into_inner().map(|e| self.expr(e)).collect()),
            _ => {
                let span = span_of(&inner);
                let mut weights = Vec::new();
                let mut point = Vec::new();
                for r in inner.into_inner().filter(|r| !is_keyword(r.as_rule())) {
                    let rule = r.as_rule();
                    let mut it = r.into_inner();
                    let name = self.ident(it.next().expect("grammar: name"));
                    let value = it.next().expect("grammar: value");
                    if rule == Rule::lqr_weight {
                        weights.push((name, self.matrix(value)));
                    } else {
                        point.push((name, self.expr(value)));
                    }
                }
                Law::Lqr(LqrLaw {
                    weights,
                    point,
                    span,
                })
            }
        }
    }

    /// `[[a, b], [c, d]]` or `[a, b]`.
    fn matrix(&self, p: Pair<Rule>) -> Matrix {
        let span = span_of(&p);
        let parts: Vec<Pair<Rule>> = p.into_inner().collect();
        let diagonal = parts.first().is_some_and(|q| q.as_rule() == Rule::expr);
        let rows = if diagonal {
            vec![parts.into_iter().map(|e| self.expr(e)).collect()]
        } else {
            parts
                .into_iter()
                .map(|row| row.into_inner().map(|e| self.expr(e)).collect())
                .collect()
        };
        Matrix {
            rows,
            diagonal,
            span,
        }
    }

    fn setting(&self, p: Pair<Rule>) -> Setting {
        let span = span_of(&p);
        let inner = p.into_inner().next().expect("grammar: setting kind");
        let rule = inner.as_rule();
        let mut it = inner.into_inner();
        let name = self.ident(it.next().expect("grammar: setting name"));
        let value = match rule {
            Rule::axis_setting => {
                let axis = self.ident(it.next().expect("grammar: axis"));
                SettingValue::Axis(axis, self.expr(it.next().expect("grammar: axis value")))
            }
            Rule::word_setting => SettingValue::Word(self.ident(it.next().expect("grammar: word"))),
            _ => SettingValue::Expr(self.expr(it.next().expect("grammar: setting value"))),
        };
        Setting { name, value, span }
    }

    fn expr(&self, p: Pair<Rule>) -> Expr {
        let span = span_of(&p);
        let pairs = p.into_inner();
        let operands = pairs.clone().filter(|q| is_operand(q.as_rule())).count();
        if operands > MAX_TERMS {
            self.error(
                Diagnostic::error(
                    codes::TOO_COMPLEX,
                    format!(
                        "this expression has {operands} terms; at most {MAX_TERMS} are allowed"
                    ),
                    Span::new(span.start, span.start),
                )
                .with_label("expression starts here")
                .with_help("split it into `let` declarations"),
            );
            return Expr {
                kind: ExprKind::Int(0),
                span,
            };
        }
        PRATT
            .map_primary(|q| self.primary(q))
            .map_prefix(|op, rhs| {
                let s = span_of(&op).to(rhs.span);
                let u = if op.as_rule() == Rule::neg {
                    UnOp::Neg
                } else {
                    UnOp::Not
                };
                Expr {
                    kind: ExprKind::Unary(u, Box::new(rhs)),
                    span: s,
                }
            })
            .map_infix(|lhs, op, rhs| {
                let s = lhs.span.to(rhs.span);
                if op.as_rule() == Rule::rem {
                    // `a % b` is `mod(a, b)` (docs/language.md, "Expressions").
                    let name = Ident {
                        name: "mod".into(),
                        span: span_of(&op),
                    };
                    return Expr {
                        kind: ExprKind::Call(name, vec![lhs, rhs]),
                        span: s,
                    };
                }
                let b = match op.as_rule() {
                    Rule::or => BinOp::Or,
                    Rule::and => BinOp::And,
                    Rule::eq => BinOp::Eq,
                    Rule::ne => BinOp::Ne,
                    Rule::lt => BinOp::Lt,
                    Rule::le => BinOp::Le,
                    Rule::gt => BinOp::Gt,
                    Rule::ge => BinOp::Ge,
                    Rule::add => BinOp::Add,
                    Rule::sub => BinOp::Sub,
                    Rule::mul => BinOp::Mul,
                    Rule::div => BinOp::Div,
                    _ => BinOp::Pow,
                };
                Expr {
                    kind: ExprKind::Binary(b, Box::new(lhs), Box::new(rhs)),
                    span: s,
                }
            })
            .parse(pairs)
    }

    fn primary(&self, p: Pair<Rule>) -> Expr {
        let span = span_of(&p);
        let kind = match p.as_rule() {
            Rule::number => {
                let text = p.as_str();
                if text.contains(['.', 'e', 'E']) {
                    // A nonzero digit before the exponent: the literal is not 0.
                    let mantissa = text.split(['e', 'E']).next().unwrap_or(text);
                    let nonzero = mantissa.chars().any(|c| c.is_ascii_digit() && c != '0');
                    match text.parse::<f64>() {
                        Ok(v) if v == 0.0 && nonzero => {
                            self.error(
                                Diagnostic::error(
                                    codes::BAD_NUMBER,
                                    format!("the number `{}` is too small for a real", clip(text)),
                                    span,
                                )
                                .with_label("it would be read as 0")
                                .with_help("the smallest positive real is about 4.9e-324; write 0 if 0 is meant"),
                            );
                            ExprKind::Real(0.0)
                        }
                        Ok(v) if v.is_finite() => ExprKind::Real(v),
                        _ => {
                            self.error(
                                Diagnostic::error(
                                    codes::BAD_NUMBER,
                                    format!("the number `{}` is too large for a real", clip(text)),
                                    span,
                                )
                                .with_label("does not fit in 64-bit floating point")
                                .with_help("reals go up to about 1.8e308"),
                            );
                            ExprKind::Real(0.0)
                        }
                    }
                } else {
                    match text.parse::<i64>() {
                        Ok(v) => ExprKind::Int(v),
                        Err(_) => {
                            self.error(
                                Diagnostic::error(
                                    codes::BAD_NUMBER,
                                    format!("the integer `{}` is too large", clip(text)),
                                    span,
                                )
                                .with_label("does not fit in a 64-bit signed integer")
                                .with_help(
                                    "integers go up to 9223372036854775807; write a real (`1e30`) if you need a larger number",
                                ),
                            );
                            ExprKind::Int(0)
                        }
                    }
                }
            }
            Rule::boolean => ExprKind::Bool(p.as_str() == "true"),
            Rule::ident => ExprKind::Name(p.as_str().to_string()),
            Rule::paren => {
                let inner = p
                    .into_inner()
                    .next()
                    .expect("grammar: parenthesized expression");
                return self.expr(inner);
            }
            Rule::if_expr => {
                let mut es = p.into_inner().filter(|q| q.as_rule() == Rule::expr);
                let c = self.expr(es.next().expect("grammar: if condition"));
                let a = self.expr(es.next().expect("grammar: then"));
                let b = self.expr(es.next().expect("grammar: else"));
                ExprKind::If(Box::new(c), Box::new(a), Box::new(b))
            }
            Rule::call => {
                let mut it = p.into_inner();
                let f = self.ident(it.next().expect("grammar: function name"));
                ExprKind::Call(f, it.map(|q| self.expr(q)).collect())
            }
            Rule::cond_atom => {
                let q = p.into_inner().next().expect("grammar: condition term");
                match q.as_rule() {
                    Rule::blocked => ExprKind::Blocked,
                    Rule::jumped => ExprKind::Jumped,
                    Rule::steps => ExprKind::Steps,
                    Rule::time => ExprKind::Time,
                    _ => {
                        let m = q
                            .into_inner()
                            .find(|r| r.as_rule() == Rule::ident)
                            .expect("grammar: in MODE");
                        ExprKind::InMode(self.ident(m))
                    }
                }
            }
            _ => ExprKind::Int(0),
        };
        Expr { kind, span }
    }
}

/// True for the language's reserved words (the grammar's `keyword` rule).
fn is_reserved(word: &str) -> bool {
    HybParser::parse(Rule::keyword, word).is_ok_and(|p| p.as_str() == word)
}

fn clip(text: &str) -> String {
    if text.len() > 40 {
        format!("{}...", &text[..40])
    } else {
        text.to_string()
    }
}

fn q_after_arrow(p: &Pair<Rule>) -> bool {
    // The destination of a jump or switch is the name written right after `->`.
    let before = &p.get_input()[..p.as_span().start()];
    before.trim_end().ends_with("->")
}

fn term_word(p: &Pair<Rule>) -> TermWord {
    if p.as_str() == "reward" {
        TermWord::Reward
    } else {
        TermWord::Cost
    }
}

fn is_operand(rule: Rule) -> bool {
    matches!(
        rule,
        Rule::if_expr
            | Rule::call
            | Rule::number
            | Rule::boolean
            | Rule::cond_atom
            | Rule::ident
            | Rule::paren
    )
}

fn is_keyword(rule: Rule) -> bool {
    matches!(
        rule,
        Rule::k_system
            | Rule::k_const
            | Rule::k_let
            | Rule::k_state
            | Rule::k_control
            | Rule::k_real
            | Rule::k_int
            | Rule::k_objective
            | Rule::k_minimize
            | Rule::k_maximize
            | Rule::k_cost
            | Rule::k_reward
            | Rule::k_discount
            | Rule::k_rate
            | Rule::k_target
            | Rule::k_start
            | Rule::k_forbid
            | Rule::k_mode
            | Rule::k_invariant
            | Rule::k_flow
            | Rule::k_action
            | Rule::k_jump
            | Rule::k_switch
            | Rule::k_when
            | Rule::k_behavior
            | Rule::k_repeat
            | Rule::k_hold
            | Rule::k_until
            | Rule::k_lqr
            | Rule::k_at
            | Rule::k_solve
            | Rule::k_learn
            | Rule::k_in
            | Rule::k_where
            | Rule::k_if
            | Rule::k_then
            | Rule::k_else
            | Rule::k_any
            | Rule::k_one
            | Rule::k_of
    )
}
