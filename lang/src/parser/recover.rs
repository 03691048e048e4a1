//! The recovering driver, used when the whole-file parse fails. It walks the file item by item;
//! inside `MODEL`, `PROCESS`, `TYPE`, `PORT_TYPE`, `CONTROLLER` and `SEQUENCE` it parses the
//! header, then each section and statement with its own grammar rule. After an error it
//! resynchronises at the next statement boundary (`;`, a declaration starting a line, a task
//! keyword) or section boundary (a section keyword, `END`, a top-level keyword), so several
//! errors per file are reported and everything that parses ends up in the tree.

use super::build::{Builder, MAX_BLOCK_DEPTH};
use super::error::{self, Context};
use super::lexer::{Token, TokenKind, Tokens};
use super::{Rule, detail};
use crate::ast::*;
use crate::diagnostic::{Diagnostic, codes};
use crate::keywords::{self, ITEMS, MODEL_SECTIONS, PROCESS_SECTIONS};
use crate::source::FileId;
use crate::span::Span;
use pest::iterators::Pair;

/// Re-parses `text` with recovery. `whole_file_error` is reported if recovery finds nothing
/// (the driver and the `file` rule accept the same language, so that would be a bug, but the
/// user must never see "no errors" for a file that failed to parse).
pub(crate) fn parse_recovering(
    file: FileId,
    text: &str,
    whole_file_error: pest::error::Error<Rule>,
    diags: &mut Vec<Diagnostic>,
) -> Vec<Item> {
    let before = diags.iter().filter(|d| d.is_error()).count();
    let mut driver = Driver {
        file,
        text,
        diags,
        depth: 0,
    };
    let items = driver.items();
    if driver.diags.iter().filter(|d| d.is_error()).count() == before {
        let (d, _) = error::convert(file, text, 0, &whole_file_error, Context::Item);
        driver.diags.push(d);
    }
    items
}

/// Which statements a section holds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Body {
    Param,
    Var,
    Port,
    Unit,
    Spec,
    Equation,
    Connection,
    Selector,
}

impl Body {
    fn rule(self) -> Rule {
        match self {
            Body::Param => Rule::param_decl,
            Body::Var => Rule::var_decl,
            Body::Port => Rule::port_decl,
            Body::Unit => Rule::unit_decl,
            Body::Spec => Rule::spec,
            Body::Equation => Rule::equation,
            Body::Connection => Rule::topology_item,
            Body::Selector => Rule::selector_decl,
        }
    }
    fn context(self) -> Context {
        match self {
            Body::Param | Body::Port | Body::Selector => Context::Declaration,
            Body::Var => Context::VariableDeclaration,
            Body::Unit => Context::UnitDeclaration,
            Body::Spec => Context::Specification,
            Body::Equation => Context::Equation,
            Body::Connection => Context::Connection,
        }
    }
    fn is_declaration(self) -> bool {
        matches!(
            self,
            Body::Param | Body::Var | Body::Port | Body::Unit | Body::Selector
        )
    }
}

/// The statements of one section, built.
enum Built {
    Param(Vec<ParamDecl>),
    Var(Vec<VarDecl>),
    Port(Vec<PortDecl>),
    Unit(Vec<UnitDecl>),
    Spec(Vec<Spec>),
    Equation(Vec<Equation>),
    Connection(Vec<TopologyItem>),
    Selector(Vec<SelectorDecl>),
}

struct Driver<'t, 'd> {
    file: FileId,
    text: &'t str,
    diags: &'d mut Vec<Diagnostic>,
    depth: u32,
}

fn upper_is(t: &Token, text: &str, word: &str) -> bool {
    t.kind == TokenKind::Word && t.text(text).eq_ignore_ascii_case(word)
}

fn in_list(t: &Token, text: &str, list: &[&str]) -> Option<&'static str> {
    if t.kind != TokenKind::Word {
        return None;
    }
    let w = t.text(text);
    keywords::KEYWORDS
        .iter()
        .copied()
        .find(|k| k.eq_ignore_ascii_case(w) && list.contains(k))
}

/// Every section keyword of MODEL and PROCESS: inside a section, one of them always ends it.
const ALL_SECTIONS: &[&str] = &[
    "PARAMETER",
    "VARIABLE",
    "PORT",
    "UNIT",
    "SET",
    "EQUATION",
    "TOPOLOGY",
    "SELECTOR",
    "ASSIGN",
    "PRESET",
    "INITIAL",
    "INITIALSELECTOR",
    "SOLUTIONPARAMETERS",
    "CONTROLLER",
    "SCHEDULE",
];
/// Keywords that open a block closed by `END` inside a section (v1 and deferred). `WHEN`
/// branches end at the next `WHEN` or the CASE's `END`, and the `IF` of `SWITCH TO s IF c ;`
/// opens nothing ([`Driver::skip_block`]).
const BLOCK_OPENERS: &[&str] = &[
    "FOR",
    "IF",
    "WITHIN",
    "SEQUENCE",
    "RESET",
    "LINEARISE",
    "CASE",
    "WHILE",
    "PARALLEL",
];
const TASKS: &[&str] = &[
    "SEQUENCE",
    "CONTINUE",
    "RESET",
    "LINEARISE",
    "ACTIVATE",
    "DEACTIVATE",
    "MESSAGE",
    "STOP",
];
const CONTROLLER_ITEMS: &[&str] = &[
    "SAMPLE",
    "PREDICTION",
    "CONTROL",
    "MANIPULATED",
    "CONTROLLED",
    "DISTURBANCE",
    "OPTIONS",
];

impl<'t> Driver<'t, '_> {
    fn span(&self, start: usize, end: usize) -> Span {
        Span::new(self.file, start, end)
    }

    fn tok(&self, pos: usize) -> Option<Token> {
        Tokens::new(self.text, pos).next()
    }

    /// The token after `t`.
    fn after(&self, t: &Token) -> Option<Token> {
        self.tok(t.end)
    }

    fn parse(&self, rule: Rule, pos: usize) -> Result<Pair<'t, Rule>, pest::error::Error<Rule>> {
        // Detailed attempts give the literal tokens (`'='`, `END`, …) of "expected …" lists.
        detail::parse(rule, &self.text[pos..], true).map(|mut pairs| {
            pairs
                .next()
                .expect("invariant: a successful parse yields its rule")
        })
    }

    fn builder(&mut self, base: usize) -> Builder<'_> {
        Builder::new(self.file, base, self.diags)
    }

    /// Reports a pest error raised at `base`; returns the absolute error offset.
    fn report(&mut self, err: &pest::error::Error<Rule>, base: usize, context: Context) -> usize {
        let (d, pos) = error::convert(self.file, self.text, base, err, context);
        self.diags.push(d);
        pos
    }

    /// Is `t` a keyword of a `UNIT` section (not the `UNIT =` attribute)?
    fn is_section_keyword(&self, t: &Token, sections: &[&'static str]) -> bool {
        match in_list(t, self.text, sections) {
            Some("UNIT") => self.after(t).is_none_or(|n| n.text(self.text) != "="),
            Some(_) => true,
            None => false,
        }
    }

    fn is_item_keyword(&self, t: &Token) -> bool {
        in_list(t, self.text, ITEMS).is_some()
    }

    /// The first token at or after `from` for which `stop` holds; the end of the text if none.
    fn scan(&self, from: usize, mut stop: impl FnMut(&Self, &Token) -> bool) -> usize {
        Tokens::new(self.text, from)
            .find(|t| stop(self, t))
            .map_or(self.text.len(), |t| t.start)
    }

    fn skip_to_item(&self, from: usize) -> usize {
        self.scan(from, |d, t| d.is_item_keyword(t))
    }

    // ------------------------------------------------------------ items

    fn items(&mut self) -> Vec<Item> {
        let mut items = Vec::new();
        let mut pos = 0;
        while let Some(t) = self.tok(pos) {
            match self.parse(Rule::item, t.start) {
                Ok(pair) => {
                    pos = t.start + pair.as_span().end();
                    items.push(self.builder(t.start).item(pair));
                }
                Err(err) => {
                    let (item, end) = match in_list(&t, self.text, ITEMS) {
                        Some("MODEL") => self.model(t),
                        Some("PROCESS") => self.process(t),
                        Some("TYPE") => self.type_block(t),
                        Some("PORT_TYPE") => self.port_type(t),
                        Some(_) => {
                            let at = self.report(&err, t.start, Context::Item);
                            (None, self.skip_to_item(at.max(t.end)))
                        }
                        None => {
                            self.unknown_item(&t);
                            (None, self.skip_to_item(t.end))
                        }
                    };
                    items.extend(item);
                    pos = end.max(t.end);
                }
            }
        }
        items
    }

    fn unknown_item(&mut self, t: &Token) {
        let found = t.text(self.text);
        let at = self.span(t.start, t.end);
        let d = if t.kind == TokenKind::Word {
            let d = Diagnostic::error(codes::UNKNOWN_ITEM, at, format!("unknown item `{found}`"))
                .with_label("expected MODEL, PROCESS, TYPE, PORT_TYPE or USE");
            match keywords::suggest(found, ITEMS) {
                Some(s) => d.with_hint(format!("did you mean {s}?")),
                None => d,
            }
        } else {
            Diagnostic::error(
                codes::UNKNOWN_ITEM,
                at,
                format!("expected MODEL, PROCESS, TYPE, PORT_TYPE or USE, found `{found}`"),
            )
            .with_label("not the start of an item")
        };
        self.diags.push(d);
    }

    /// Closes a block at `t` (its `END`) or reports the missing `END`. Returns the end offset.
    fn close(&mut self, t: Option<Token>, opener: &Token, what: &str) -> usize {
        match t {
            Some(t) if upper_is(&t, self.text, "END") => t.end,
            other => {
                let (at, end) = match other {
                    Some(t) => (self.span(t.start, t.end), t.start),
                    None => (self.span(self.text.len(), self.text.len()), self.text.len()),
                };
                let d = Diagnostic::error(codes::MISSING_END, at, format!("missing END of {what}"))
                    .with_label("expected END before this")
                    .with_secondary(
                        self.span(opener.start, opener.end),
                        format!("{what} starts here"),
                    );
                self.diags.push(d);
                end
            }
        }
    }

    fn header<T>(
        &mut self,
        rule: Rule,
        t: &Token,
        build: impl FnOnce(&mut Builder<'_>, Pair<'t, Rule>) -> T,
    ) -> Result<(T, usize), usize> {
        match self.parse(rule, t.start) {
            Ok(pair) => {
                let end = t.start + pair.as_span().end();
                Ok((build(&mut self.builder(t.start), pair), end))
            }
            Err(err) => {
                let at = self.report(&err, t.start, Context::Header);
                Err(self.skip_to_item(at.max(t.end)))
            }
        }
    }

    fn model(&mut self, t: Token) -> (Option<Item>, usize) {
        let ((name, extends), mut pos) =
            match self.header(Rule::model_header, &t, |b, p| b.model_header(p)) {
                Ok(h) => h,
                Err(end) => return (None, end),
            };
        let mut sections = Vec::new();
        loop {
            let next = self.tok(pos);
            let Some(s) =
                next.filter(|s| !upper_is(s, self.text, "END") && !self.is_item_keyword(s))
            else {
                pos = self.close(next, &t, "the MODEL");
                break;
            };
            let Some(keyword) = self.section_keyword(&s, MODEL_SECTIONS, "a MODEL") else {
                pos = self.scan(s.end, |d, x| d.is_boundary(x, MODEL_SECTIONS));
                continue;
            };
            let body = match keyword {
                "PARAMETER" => Body::Param,
                "VARIABLE" => Body::Var,
                "PORT" => Body::Port,
                "UNIT" => Body::Unit,
                "SET" => Body::Spec,
                "EQUATION" => Body::Equation,
                "SELECTOR" => Body::Selector,
                _ => Body::Connection,
            };
            let (built, section_span, end) = self.section_body(&s, body, MODEL_SECTIONS);
            let keyword_span = self.span(s.start, s.end);
            sections.push(match built {
                Built::Param(items) => ModelSection::Parameter(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Var(items) => ModelSection::Variable(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Port(items) => ModelSection::Port(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Unit(items) => ModelSection::Unit(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Spec(items) => ModelSection::Set(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Equation(items) => ModelSection::Equation(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Connection(items) => ModelSection::Topology(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
                Built::Selector(items) => ModelSection::Selector(Section {
                    items,
                    keyword_span,
                    span: section_span,
                }),
            });
            pos = end;
        }
        let span = self.span(t.start, pos);
        let model = Model {
            name,
            extends,
            sections,
            span,
        };
        (Some(Item::Model(model)), pos)
    }

    /// The section keyword at `s`, or an `E003` diagnostic. A misspelt keyword with a close
    /// match is taken as that keyword, so the section's statements are still checked.
    fn section_keyword(
        &mut self,
        s: &Token,
        sections: &[&'static str],
        owner: &str,
    ) -> Option<&'static str> {
        if self.is_section_keyword(s, sections) {
            return in_list(s, self.text, sections);
        }
        let found = s.text(self.text);
        let at = self.span(s.start, s.end);
        let expected = format!("{} or END", sections.join(", "));
        let d = if s.kind != TokenKind::Word {
            Diagnostic::error(
                codes::UNKNOWN_SECTION,
                at,
                format!("expected a section keyword, found `{found}`"),
            )
            .with_label(format!("expected {expected}"))
        } else if keywords::is_reserved(found) {
            Diagnostic::error(
                codes::UNKNOWN_SECTION,
                at,
                format!(
                    "`{}` is not a section of {owner}",
                    found.to_ascii_uppercase()
                ),
            )
            .with_label(format!("expected {expected}"))
        } else {
            Diagnostic::error(
                codes::UNKNOWN_SECTION,
                at,
                format!("unknown section `{found}`"),
            )
            .with_label(format!("expected {expected}"))
        };
        let suggestion = keywords::suggest(found, sections).filter(|_| s.kind == TokenKind::Word);
        let d = match suggestion {
            Some(k) => d.with_hint(format!("did you mean {k}?")),
            None => d,
        };
        self.diags.push(d);
        suggestion
    }

    /// A token that ends a section: another section keyword, `END`, or an item keyword.
    fn is_boundary(&self, t: &Token, sections: &[&'static str]) -> bool {
        upper_is(t, self.text, "END")
            || self.is_item_keyword(t)
            || self.is_section_keyword(t, sections)
    }

    /// A word that looks like a misspelt section keyword standing where a statement would start
    /// (the next token cannot continue a statement).
    fn is_misspelt_section(&self, t: &Token, sections: &[&'static str]) -> bool {
        if t.kind != TokenKind::Word || keywords::is_reserved(t.text(self.text)) {
            return false;
        }
        if keywords::suggest(t.text(self.text), sections).is_none() {
            return false;
        }
        const CONTINUING: &[&str] = &[
            ",", ".", "(", ":=", "=", "->", "+", "-", "*", "/", "^", "<", ">", "<=", ">=", "<>",
            ":",
        ];
        let continues = self.after(t).is_some_and(|n| {
            let nt = n.text(self.text);
            CONTINUING.contains(&nt) || nt.eq_ignore_ascii_case("AS")
        });
        !continues
    }

    /// Parses the statements after the section keyword `s` until a boundary.
    fn section_body(
        &mut self,
        s: &Token,
        body: Body,
        sections: &[&'static str],
    ) -> (Built, Span, usize) {
        let mut built = match body {
            Body::Param => Built::Param(Vec::new()),
            Body::Var => Built::Var(Vec::new()),
            Body::Port => Built::Port(Vec::new()),
            Body::Unit => Built::Unit(Vec::new()),
            Body::Spec => Built::Spec(Vec::new()),
            Body::Equation => Built::Equation(Vec::new()),
            Body::Connection => Built::Connection(Vec::new()),
            Body::Selector => Built::Selector(Vec::new()),
        };
        let mut pos = s.end;
        let mut last_end = s.end;
        while let Some(t) = self.tok(pos) {
            if self.is_boundary(&t, sections)
                || self.is_section_keyword(&t, ALL_SECTIONS)
                || self.is_misspelt_section(&t, sections)
            {
                break;
            }
            match self.parse(body.rule(), t.start) {
                Ok(pair) => {
                    pos = t.start + pair.as_span().end();
                    last_end = pos;
                    let mut b = self.builder(t.start);
                    match &mut built {
                        Built::Param(v) => v.push(b.param_decl(pair)),
                        Built::Var(v) => v.push(b.var_decl(pair)),
                        Built::Port(v) => v.push(b.port_decl(pair)),
                        Built::Unit(v) => v.push(b.unit_decl(pair)),
                        Built::Spec(v) => v.push(b.spec(pair)),
                        Built::Equation(v) => v.push(b.equation(pair)),
                        Built::Connection(v) => v.push(b.topology_item(pair)),
                        Built::Selector(v) => v.push(b.selector_decl(pair)),
                    }
                }
                Err(err) => {
                    let at = self.report(&err, t.start, body.context());
                    pos = self.resync_statement(&t, at, body.is_declaration(), sections);
                }
            }
        }
        (built, self.span(s.start, last_end), pos)
    }

    /// Where to continue after a failed statement that started at `t` and failed at `at`.
    fn resync_statement(
        &self,
        t: &Token,
        at: usize,
        declaration: bool,
        sections: &[&'static str],
    ) -> usize {
        let from = at.max(t.end);
        if BLOCK_OPENERS.iter().any(|k| upper_is(t, self.text, k)) {
            // The failure may be inside the block: skip to its matching END.
            return self.skip_block(t, sections);
        }
        let mut after_semi = None;
        let stop = self.scan(from, |d, x| {
            if x.text(d.text) == ";" {
                after_semi = Some(x.end);
                return true;
            }
            d.is_boundary(x, sections)
                || (declaration && x.line_start && d.looks_like_declaration(x))
        });
        after_semi.unwrap_or(stop)
    }

    /// The end of the block opened at `t` (after its matching `END`), or the next section or
    /// item keyword if the block is not closed before one.
    fn skip_block(&self, t: &Token, sections: &[&'static str]) -> usize {
        let mut depth = 0u32;
        let mut previous_continue = false;
        // Inside `SWITCH TO s IF c ;` (its IF closes nothing).
        let mut in_switch = false;
        for x in Tokens::new(self.text, t.start) {
            if x.start > t.start
                && (self.is_item_keyword(&x) || self.is_section_keyword(&x, sections))
            {
                return x.start;
            }
            if upper_is(&x, self.text, "SWITCH") {
                in_switch = true;
            } else if x.text(self.text) == ";" {
                in_switch = false;
            }
            let opener = BLOCK_OPENERS.iter().any(|k| upper_is(&x, self.text, k))
                && !(previous_continue && upper_is(&x, self.text, "FOR"))
                && !(in_switch && upper_is(&x, self.text, "IF"));
            if opener {
                depth += 1;
            } else if upper_is(&x, self.text, "END") {
                depth = depth.saturating_sub(1);
                if depth == 0 {
                    return x.end;
                }
            }
            previous_continue = upper_is(&x, self.text, "CONTINUE");
        }
        self.text.len()
    }

    /// `name (, name)* AS` starts at `t`.
    fn looks_like_declaration(&self, t: &Token) -> bool {
        let mut toks = Tokens::new(self.text, t.start);
        loop {
            match toks.next() {
                Some(n)
                    if n.kind == TokenKind::Word && !keywords::is_reserved(n.text(self.text)) => {}
                _ => return false,
            }
            match toks.next() {
                Some(n) if n.text(self.text) == "," => {}
                Some(n) => return upper_is(&n, self.text, "AS"),
                None => return false,
            }
        }
    }

    // ------------------------------------------------------------ TYPE and PORT_TYPE

    fn type_block(&mut self, t: Token) -> (Option<Item>, usize) {
        let mut types = Vec::new();
        let mut pos = t.end;
        loop {
            let next = self.tok(pos);
            let Some(s) =
                next.filter(|s| !upper_is(s, self.text, "END") && !self.is_item_keyword(s))
            else {
                pos = self.close(next, &t, "the TYPE block");
                break;
            };
            match self.parse(Rule::type_def, s.start) {
                Ok(pair) => {
                    pos = s.start + pair.as_span().end();
                    types.push(self.builder(s.start).type_def(pair));
                }
                Err(err) => {
                    let at = self.report(&err, s.start, Context::TypeDefinition);
                    pos = self.scan(at.max(s.end), |d, x| {
                        upper_is(x, d.text, "END")
                            || d.is_item_keyword(x)
                            || (x.line_start && d.after(x).is_some_and(|n| n.text(d.text) == "="))
                    });
                }
            }
        }
        let span = self.span(t.start, pos);
        (Some(Item::Types(TypeBlock { types, span })), pos)
    }

    fn port_type(&mut self, t: Token) -> (Option<Item>, usize) {
        let (name, pos) =
            match self.header(Rule::port_type_header, &t, |b, p| b.port_type_header(p)) {
                Ok(h) => h,
                Err(end) => return (None, end),
            };
        let header_end = Token { end: pos, ..t };
        let (built, _, pos) = self.section_body(&header_end, Body::Var, &[]);
        let next = self.tok(pos);
        let end = self.close(next, &t, "the PORT_TYPE");
        let Built::Var(members) = built else {
            unreachable_section()
        };
        let span = self.span(t.start, end);
        (
            Some(Item::PortType(PortType {
                name,
                members,
                span,
            })),
            end,
        )
    }

    // ------------------------------------------------------------ PROCESS

    fn process(&mut self, t: Token) -> (Option<Item>, usize) {
        let (name, mut pos) =
            match self.header(Rule::process_header, &t, |b, p| b.process_header(p)) {
                Ok(h) => h,
                Err(end) => return (None, end),
            };
        let mut sections = Vec::new();
        loop {
            let next = self.tok(pos);
            let Some(s) =
                next.filter(|s| !upper_is(s, self.text, "END") && !self.is_item_keyword(s))
            else {
                pos = self.close(next, &t, "the PROCESS");
                break;
            };
            let Some(keyword) = self.section_keyword(&s, PROCESS_SECTIONS, "a PROCESS") else {
                pos = self.scan(s.end, |d, x| d.is_boundary(x, PROCESS_SECTIONS));
                continue;
            };
            let (section, end) = match keyword {
                "CONTROLLER" => self.controller(s),
                "SCHEDULE" => self.schedule(s),
                "INITIAL" => self.initial(s),
                _ => {
                    let body = if keyword == "UNIT" {
                        Body::Unit
                    } else {
                        Body::Spec
                    };
                    let (built, span, end) = self.section_body(&s, body, PROCESS_SECTIONS);
                    let keyword_span = self.span(s.start, s.end);
                    let section = match built {
                        Built::Unit(items) => ProcessSection::Unit(Section {
                            items,
                            keyword_span,
                            span,
                        }),
                        Built::Spec(items) => {
                            let sec = Section {
                                items,
                                keyword_span,
                                span,
                            };
                            match keyword {
                                "SET" => ProcessSection::Set(sec),
                                "ASSIGN" => ProcessSection::Assign(sec),
                                "PRESET" => ProcessSection::Preset(sec),
                                "INITIALSELECTOR" => ProcessSection::InitialSelector(sec),
                                _ => ProcessSection::SolutionParameters(sec),
                            }
                        }
                        _ => unreachable_section(),
                    };
                    (Some(section), end)
                }
            };
            sections.extend(section);
            pos = end;
        }
        let span = self.span(t.start, pos);
        (
            Some(Item::Process(Process {
                name,
                sections,
                span,
            })),
            pos,
        )
    }

    fn initial(&mut self, s: Token) -> (Option<ProcessSection>, usize) {
        let keyword_span = self.span(s.start, s.end);
        if let Some(n) = self
            .after(&s)
            .filter(|n| upper_is(n, self.text, "STEADY_STATE"))
        {
            let span = self.span(s.start, n.end);
            let initial = Initial {
                kind: InitialKind::SteadyState,
                keyword_span,
                span,
            };
            return (Some(ProcessSection::Initial(initial)), n.end);
        }
        let (built, span, end) = self.section_body(&s, Body::Equation, PROCESS_SECTIONS);
        let Built::Equation(eqs) = built else {
            unreachable_section()
        };
        let initial = Initial {
            kind: InitialKind::Equations(eqs),
            keyword_span,
            span,
        };
        (Some(ProcessSection::Initial(initial)), end)
    }

    fn controller(&mut self, s: Token) -> (Option<ProcessSection>, usize) {
        if let Ok(pair) = self.parse(Rule::controller, s.start) {
            let end = s.start + pair.as_span().end();
            return (
                Some(ProcessSection::Controller(
                    self.builder(s.start).controller(pair),
                )),
                end,
            );
        }
        let (name, mut pos) =
            match self.header(Rule::controller_header, &s, |b, p| b.controller_header(p)) {
                Ok(h) => h,
                Err(end) => return (None, end),
            };
        let mut items = Vec::new();
        let stop_words: Vec<&str> = PROCESS_SECTIONS
            .iter()
            .copied()
            .filter(|k| *k != "UNIT")
            .collect();
        loop {
            let next = self.tok(pos);
            let Some(t) = next.filter(|t| {
                !upper_is(t, self.text, "END")
                    && !self.is_item_keyword(t)
                    && in_list(t, self.text, &stop_words).is_none()
            }) else {
                pos = self.close(next, &s, "the CONTROLLER");
                break;
            };
            if upper_is(&t, self.text, "OPTIONS") {
                let (built, span, end) = self.section_body(&t, Body::Spec, CONTROLLER_ITEMS);
                let Built::Spec(specs) = built else {
                    unreachable_section()
                };
                items.push(ControllerItem {
                    kind: ControllerItemKind::Options(specs),
                    span,
                });
                pos = end;
                continue;
            }
            match self.parse(Rule::controller_item, t.start) {
                Ok(pair) => {
                    pos = t.start + pair.as_span().end();
                    items.push(self.builder(t.start).controller_item(pair));
                }
                Err(err) => {
                    let at = self.report(&err, t.start, Context::ControllerItem);
                    pos = self.resync_statement(&t, at, false, CONTROLLER_ITEMS);
                }
            }
        }
        let span = self.span(s.start, pos);
        (
            Some(ProcessSection::Controller(Controller { name, items, span })),
            pos,
        )
    }

    fn schedule(&mut self, s: Token) -> (Option<ProcessSection>, usize) {
        let Some(t) = self.after(&s).filter(|t| !self.is_item_keyword(t)) else {
            let at = self.span(s.start, s.end);
            self.diags.push(
                Diagnostic::error(codes::SYNTAX, at, "SCHEDULE needs a task")
                    .with_label("expected a task after SCHEDULE")
                    .with_hint("e.g. SCHEDULE CONTINUE FOR 10"),
            );
            return (None, s.end);
        };
        let (task, end) = self.task(t);
        let section = task.map(|task| {
            ProcessSection::Schedule(Schedule {
                span: self.span(s.start, end),
                task,
            })
        });
        (section, end)
    }

    /// One task at `t`, recovering inside `SEQUENCE`.
    fn task(&mut self, t: Token) -> (Option<Task>, usize) {
        if let Ok(pair) = self.parse(Rule::task, t.start) {
            let end = t.start + pair.as_span().end();
            return (Some(self.builder(t.start).task(pair)), end);
        }
        if !upper_is(&t, self.text, "SEQUENCE") {
            let err = self
                .parse(Rule::task, t.start)
                .expect_err("invariant: failed just above");
            let at = self.report(&err, t.start, Context::Task);
            let from = at.max(t.end);
            let block = upper_is(&t, self.text, "RESET") || upper_is(&t, self.text, "LINEARISE");
            let end = self.scan(from, |d, x| {
                (block && upper_is(x, d.text, "END"))
                    || (!block
                        && (upper_is(x, d.text, "END") || in_list(x, d.text, TASKS).is_some()))
                    || d.is_item_keyword(x)
                    || d.is_section_keyword(x, PROCESS_SECTIONS)
            });
            let end = match self.tok(end) {
                Some(e) if block && upper_is(&e, self.text, "END") => e.end,
                _ => end,
            };
            return (None, end);
        }
        if self.depth >= MAX_BLOCK_DEPTH {
            let at = self.span(t.start, t.end);
            self.diags.push(Diagnostic::error(
                codes::NESTING_TOO_DEEP,
                at,
                "blocks nested too deeply",
            ));
            return (None, self.skip_to_item(t.end));
        }
        self.depth += 1;
        let mut tasks = Vec::new();
        let mut pos = t.end;
        loop {
            let next = self.tok(pos);
            let Some(n) = next.filter(|n| {
                !upper_is(n, self.text, "END")
                    && !self.is_item_keyword(n)
                    && !self.is_section_keyword(n, PROCESS_SECTIONS)
            }) else {
                pos = self.close(next, &t, "the SEQUENCE");
                break;
            };
            let (task, end) = self.task(n);
            tasks.extend(task);
            pos = end.max(n.end);
        }
        self.depth -= 1;
        let span = self.span(t.start, pos);
        (
            Some(Task {
                kind: TaskKind::Sequence(tasks),
                span,
            }),
            pos,
        )
    }
}

fn unreachable_section() -> ! {
    panic!("invariant: section_body returns the statement kind it was asked for")
}
