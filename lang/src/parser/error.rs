//! Turns a pest error into a [`Diagnostic`] a user can act on: it names the token found (not a
//! grammar rule), lists what was expected in the language's own words, puts a missing `;` after
//! the previous token, and picks a specific code (`E002` missing `;`, `E005` keyword used as a
//! name, `E010` missing `END`, `E011` nesting, `E015` deferred keyword) where one applies.

use super::Rule;
use super::lexer::{TokenKind, Tokens};
use crate::diagnostic::{Diagnostic, codes};
use crate::keywords;
use crate::source::FileId;
use crate::span::Span;
use pest::error::{ErrorVariant, InputLocation};

/// Where in the grammar an error happened, for the `expected ';' after …` hint.
#[derive(Clone, Copy)]
pub(crate) enum Context {
    Item,
    Declaration,
    /// A declaration of a VARIABLE section (for the hint on `AS REAL`).
    VariableDeclaration,
    /// A declaration of a UNIT section.
    UnitDeclaration,
    Equation,
    Specification,
    Connection,
    ControllerItem,
    Task,
    Header,
    TypeDefinition,
}

impl Context {
    fn noun(self) -> &'static str {
        match self {
            Context::Item => "the statement",
            Context::Declaration | Context::VariableDeclaration | Context::UnitDeclaration => {
                "the declaration"
            }
            Context::Equation => "the equation",
            Context::Specification => "the specification",
            Context::Connection => "the connection",
            Context::ControllerItem => "the controller item",
            Context::Task => "the task",
            Context::Header => "the header",
            Context::TypeDefinition => "the type definition",
        }
    }
}

/// What an expected rule is called in a message; `None` for rules not worth naming.
fn describe(rule: Rule) -> Option<&'static str> {
    use Rule::*;
    Some(match rule {
        semi => "';'",
        ident | ident_list => "a name",
        string | string_body => "a string",
        expr | cond | number | bool_lit | time | builtin_call | builtin_name | reduce
        | reduce_name | derivative | path | segment | prefix => "an expression",
        infix | op_eq => "an operator",
        param_kind => "REAL, INTEGER or LOGICAL",
        port_direction => "INLET or OUTLET",
        controller_role => "MANIPULATED, CONTROLLED or DISTURBANCE",
        control_attr | control_attr_kw | target_attr => "a controller attribute",
        attr | default_attr | lower_attr | upper_attr | unit_attr => "an attribute",
        dims => "ARRAY",
        item | use_item | type_block | port_type | model | process => {
            "an item (MODEL, PROCESS, TYPE, PORT_TYPE, USE)"
        }
        parameter_section | variable_section | port_section | unit_section | set_section
        | equation_section | topology_section | assign_section | preset_section
        | initial_section | solution_section | controller | schedule_section => "a section",
        equation | simple_eqn | for_eqn | if_eqn | within_eqn => "an equation",
        spec | assign_spec | within_spec => "a specification",
        topology_item | connection | connection_loop => "a connection",
        param_decl | var_decl | port_decl | unit_decl => "a declaration",
        type_def => "a type definition",
        controller_item | sample_item | prediction_item | control_item | variable_item
        | options_item => "a controller item",
        task | sequence_task | continue_for | continue_until | reset_task | linearise_task
        | activate_task | deactivate_task | message_task | stop_task => "a task",
        lin_item | lin_inputs | lin_outputs | lin_file => "INPUTS, OUTPUTS or FILE",
        steady_state => "STEADY_STATE",
        EOI => "end of file",
        r => {
            let name = format!("{r:?}");
            let kw = name.strip_prefix("kw_")?;
            return keywords::KEYWORDS
                .iter()
                .copied()
                .find(|k| k.eq_ignore_ascii_case(kw));
        }
    })
}

/// The literal tokens worth listing (punctuation of statements; keywords come from rules).
const LISTED_PUNCTUATION: &[&str] = &["=", ":=", "(", ")", ",", "->", ":", ";"];
/// The same, as shown in messages.
const QUOTED_PUNCTUATION: &[&str] = &["'='", "':='", "'('", "')'", "','", "'->'", "':'", "';'"];

/// Converts `err`, raised while parsing `text[base..]`, into a diagnostic; returns it with the
/// absolute byte offset of the error.
pub(crate) fn convert(
    file: FileId,
    text: &str,
    base: usize,
    err: &pest::error::Error<Rule>,
    context: Context,
) -> (Diagnostic, usize) {
    let pos = base
        + match err.location {
            InputLocation::Pos(p) => p,
            InputLocation::Span((s, _)) => s,
        };
    let positives: Vec<Rule> = match &err.variant {
        ErrorVariant::ParsingError { positives, .. } => positives.clone(),
        ErrorVariant::CustomError { message } => return (limit_error(file, pos, message), pos),
    };
    let expected = expected_list(&positives, err);
    let found_token = Tokens::new(text, pos).next();
    let found = match found_token {
        None => "end of file".to_owned(),
        Some(t) => format!("`{}`", t.text(text).chars().take(40).collect::<String>()),
    };
    let at = found_token.map_or(Span::new(file, text.len(), text.len()), |t| {
        Span::new(file, t.start, t.end)
    });
    let word = found_token
        .filter(|t| t.kind == TokenKind::Word)
        .map(|t| t.text(text));

    if let Some(w) = word.filter(|w| keywords::is_deferred(w) && keywords::is_reserved(w)) {
        let d = Diagnostic::error(
            codes::DEFERRED_KEYWORD,
            at,
            format!(
                "`{}` is reserved for a later version of the language",
                w.to_ascii_uppercase()
            ),
        )
        .with_label("not supported in v1")
        .with_hint(deferred_hint(w));
        return (d, pos);
    }
    if found_token.is_some_and(|t| matches!(t.text(text), "." | "->"))
        && let Some(d) = keyword_before_member(file, text, base, pos)
    {
        return (d, pos);
    }
    let kind_hint = word.and_then(|w| parameter_kind_hint(text, base, pos, w, context));
    if let Some(w) = word.filter(|w| keywords::is_reserved(w) && kind_hint.is_none()) {
        // A keyword written like a name (not all upper case) where a name or an expression
        // could stand is almost certainly meant as a name.
        const NAME_POSITIONS: &[&str] = &[
            "a name",
            "an expression",
            "an equation",
            "a specification",
            "a declaration",
            "a connection",
        ];
        let name_like = w.chars().any(|c| c.is_ascii_lowercase());
        if name_like && expected.iter().any(|e| NAME_POSITIONS.contains(e)) {
            return (keyword_as_name(at, w), pos);
        }
    }
    let list = join_expected(&expected);
    if found_token.is_none() && expected.contains(&"END") {
        let d = Diagnostic::error(codes::MISSING_END, at, "unexpected end of file: a block is not closed")
            .with_label(format!("expected {list}"))
            .with_hint("every MODEL, PROCESS, TYPE, PORT_TYPE, CONTROLLER, FOR, IF, CASE, WITHIN, SEQUENCE, RESET and LINEARISE ends with END");
        return (d, pos);
    }
    if expected.contains(&"';'")
        && let Some(prev_end) = previous_token_end(text, base, pos)
    {
        {
            let newline_between = text[prev_end..pos].contains('\n');
            let found_keyword = word.is_some_and(keywords::is_reserved);
            if newline_between || found_keyword || found_token.is_none() {
                let prev = Span::new(file, prev_end.saturating_sub(1).max(base), prev_end);
                let d = Diagnostic::error(
                    codes::MISSING_SEMICOLON,
                    prev,
                    format!("expected ';' after {}", context.noun()),
                )
                .with_label("add ';' here")
                .with_secondary(at, format!("{found} starts the next line"))
                .with_hint(format!("statements end with ';' (expected {list})"));
                return (d, pos);
            }
        }
    }
    let d = Diagnostic::error(codes::SYNTAX, at, format!("expected {list}, found {found}"))
        .with_label(format!("unexpected {found}"));
    // Declarations have no terminator, so an incomplete one is noticed only at the next `AS`.
    let d = if word.is_some_and(|w| w.eq_ignore_ascii_case("AS")) && expected == ["a name"] {
        d.with_hint("the declaration before this one may be incomplete (a value after DEFAULT, LOWER or UPPER, or a type after AS)")
    } else if let Some(hint) = kind_hint {
        d.with_hint(hint)
    } else if word.is_some_and(|w| w.eq_ignore_ascii_case("FOR"))
        && expected.contains(&"a specification")
    {
        d.with_hint(
            "FOR loops repeat equations and connections, not specifications: give a whole \
             array one value (`x := 0 ;`), each element its own (`x(1) := 0.5 ;`), or use \
             `WITHIN unit DO … END` for several members of one unit",
        )
    } else {
        d
    };
    (d, pos)
}

/// The hint of `E015` for the deferred keyword `w`: what v1 offers instead, where it offers
/// something, and that the word cannot be a name either.
fn deferred_hint(w: &str) -> String {
    let rename = format!("rename it, e.g. `{w}_1`");
    let instead = match w.to_ascii_uppercase().as_str() {
        "REINITIAL" | "REASSIGN" => "change a value during a run with a RESET task in the SCHEDULE",
        "WHILE" => "wait for a condition with `CONTINUE UNTIL cond` in the SCHEDULE",
        "DISTRIBUTION_DOMAIN" | "DISTRIBUTION" | "PARTIAL" | "INTEGRAL" | "BOUNDARY" => {
            "discretise by hand: an ARRAY over the grid points and FOR equations"
        }
        _ => return format!("deferred keywords cannot be used, not even as names; {rename}"),
    };
    format!(
        "`{}` is not in v1: {instead}; as a name, {rename}",
        w.to_ascii_uppercase()
    )
}

/// `E005` for the reserved word `w` written where a name stands (at `at`): it names the word
/// and what it does, and says which keywords can be names.
fn keyword_as_name(at: Span, w: &str) -> Diagnostic {
    let upper = w.to_ascii_uppercase();
    Diagnostic::error(
        codes::RESERVED_KEYWORD,
        at,
        format!("`{w}` is a keyword and cannot be used as a name"),
    )
    .with_label(format!("`{upper}` {}", keywords::role(w)))
    .with_hint(format!(
        "`{upper}` is reserved in any letter case; rename it, e.g. `{w}_1` (the contextual \
         keywords, such as Inlet, Outlet, Default, Lower, Rate, Target, Flow, Sample, Control or \
         Product, can be names)"
    ))
}

/// `Time.F` or `Product -> …`: the `.` or `->` at `pos` fails because the word before it is a
/// reserved keyword written like a name (not all upper case): `E005` at that word.
fn keyword_before_member(file: FileId, text: &str, base: usize, pos: usize) -> Option<Diagnostic> {
    let t = Tokens::new(text, base)
        .take_while(|t| t.end <= pos)
        .last()?;
    let w = t.text(text);
    let name_like = w.chars().any(|c| c.is_ascii_lowercase());
    (t.kind == TokenKind::Word && name_like && keywords::is_reserved(w))
        .then(|| keyword_as_name(Span::new(file, t.start, t.end), w))
}

/// The hint for `h AS REAL` in a VARIABLE or UNIT section or a PORT_TYPE (in any letter case:
/// a lower-case `real` is not meant as a name either).
fn parameter_kind_hint(
    text: &str,
    base: usize,
    pos: usize,
    word: &str,
    context: Context,
) -> Option<String> {
    let kind = ["REAL", "INTEGER", "LOGICAL"]
        .into_iter()
        .find(|k| k.eq_ignore_ascii_case(word))?;
    if !previous_word_is(text, base, pos, &["AS", "OF"]) {
        return None;
    }
    Some(match declared_kind(text, base, context)? {
        Declared::Variable => variable_type_hint(text, kind),
        Declared::Unit => format!(
            "a UNIT is an instance of a MODEL (`T AS Tank`, `T AS ARRAY(3) OF Tank`); {kind} is a PARAMETER kind"
        ),
    })
}

/// What a declaration with a parameter kind after `AS` declares.
enum Declared {
    Variable,
    Unit,
}

/// A VARIABLE or UNIT section declaration, or a PORT_TYPE member (the item parsed from `base`).
fn declared_kind(text: &str, base: usize, context: Context) -> Option<Declared> {
    match context {
        Context::VariableDeclaration => Some(Declared::Variable),
        Context::UnitDeclaration => Some(Declared::Unit),
        Context::Item => Tokens::new(text, base)
            .next()
            .filter(|t| t.kind == TokenKind::Word && t.text(text).eq_ignore_ascii_case("PORT_TYPE"))
            .map(|_| Declared::Variable),
        _ => None,
    }
}

/// The hint for `h AS REAL` in a VARIABLE section: variables take a TYPE; the TYPEs this file
/// declares are named (those of USEd files are not known to the parser).
fn variable_type_hint(text: &str, kind: &str) -> String {
    const SHOWN: usize = 8;
    let names = declared_types(text);
    let kind = kind.to_ascii_uppercase();
    let form = "`TYPE Level = 1.0 : 0.0 : 10.0 UNIT = \"m\" END` (default : lower : upper)";
    if names.is_empty() {
        return format!(
            "a VARIABLE takes a TYPE, declared as {form}, then `h AS Level`; {kind} is a PARAMETER kind"
        );
    }
    let mut list = names
        .iter()
        .take(SHOWN)
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        list.push_str(", …");
    }
    format!(
        "a VARIABLE takes a TYPE (in this file: {list}), declared as {form}; {kind} is a PARAMETER kind"
    )
}

/// The names defined in the `TYPE … END` blocks of `text` (a name followed by `=`).
fn declared_types(text: &str) -> Vec<&str> {
    let mut names = Vec::new();
    let mut in_types = false;
    let mut previous: Option<&str> = None;
    for t in Tokens::new(text, 0) {
        let word = (t.kind == TokenKind::Word).then(|| t.text(text));
        match word {
            Some(w) if w.eq_ignore_ascii_case("TYPE") => in_types = true,
            Some(w) if w.eq_ignore_ascii_case("END") => in_types = false,
            _ => {}
        }
        if in_types
            && t.kind == TokenKind::Punct
            && t.text(text) == "="
            && let Some(name) = previous.filter(|n| !keywords::is_reserved(n))
            && !names.contains(&name)
        {
            names.push(name);
        }
        previous = word;
    }
    names
}

/// pest's own limits (native stack, call count) end a parse with a custom error.
fn limit_error(file: FileId, pos: usize, message: &str) -> Diagnostic {
    let code = if message.contains("limit") {
        codes::NESTING_TOO_DEEP
    } else {
        codes::SYNTAX
    };
    Diagnostic::error(
        code,
        Span::new(file, pos, pos + 1),
        "input nested too deeply to parse",
    )
    .with_label(message)
    .with_hint("split deeply nested blocks or expressions")
}

/// What was expected at an error, in the language's words, without duplicates.
fn expected_list(positives: &[Rule], err: &pest::error::Error<Rule>) -> Vec<&'static str> {
    let mut expected: Vec<&'static str> = Vec::new();
    let mut add = |s: &'static str| {
        if !expected.contains(&s) {
            expected.push(s);
        }
    };
    for &r in positives {
        if let Some(s) = describe(r) {
            add(s);
        }
    }
    if let Some(attempts) = err.parse_attempts() {
        for token in attempts.expected_tokens() {
            let t = token.to_string();
            // Single characters are written as ranges `c..c` in the grammar.
            let t = match t.split_once("..") {
                Some((a, b)) if a == b && a.chars().count() == 1 => a,
                _ => t.as_str(),
            };
            if let Some(i) = LISTED_PUNCTUATION.iter().position(|&p| p == t) {
                add(QUOTED_PUNCTUATION[i]);
            } else if let Some(&k) = keywords::KEYWORDS
                .iter()
                .find(|k| k.eq_ignore_ascii_case(t))
            {
                add(k);
            }
        }
    }
    if expected.contains(&"an expression") {
        // Keywords and '(' that start an expression are covered by "an expression".
        const EXPRESSION_START: &[&str] = &[
            "'('", "MIN", "MAX", "EXP", "LOG", "LOG10", "SQRT", "ABS", "SGN", "SIN", "COS", "TAN",
            "TANH", "OLD", "SIGMA", "PRODUCT", "TIME", "TRUE", "FALSE", "NOT",
        ];
        expected.retain(|e| !EXPRESSION_START.contains(e));
    }
    expected
}

fn join_expected(expected: &[&str]) -> String {
    const MAX: usize = 8;
    if expected.is_empty() {
        return "something else".to_owned();
    }
    let shown = &expected[..expected.len().min(MAX)];
    let mut s = String::new();
    for (i, e) in shown.iter().enumerate() {
        if i > 0 {
            s.push_str(if i + 1 == shown.len() && expected.len() <= MAX {
                " or "
            } else {
                ", "
            });
        }
        s.push_str(e);
    }
    if expected.len() > MAX {
        s.push_str(", …");
    }
    s
}

/// Is the last token before `pos` (searching from `base`) one of `words` (any letter case)?
fn previous_word_is(text: &str, base: usize, pos: usize, words: &[&str]) -> bool {
    Tokens::new(text, base)
        .take_while(|t| t.end <= pos)
        .last()
        .is_some_and(|t| {
            t.kind == TokenKind::Word && words.iter().any(|w| w.eq_ignore_ascii_case(t.text(text)))
        })
}

/// End offset of the last token before `pos` (searching from `base`).
fn previous_token_end(text: &str, base: usize, pos: usize) -> Option<usize> {
    Tokens::new(text, base)
        .take_while(|t| t.end <= pos)
        .last()
        .map(|t| t.end)
}

#[cfg(test)]
mod tests {
    use crate::diagnostic::Diagnostic;
    use crate::source::FileId;

    fn diagnostics(text: &str) -> Vec<Diagnostic> {
        super::super::parse(FileId(0), text, super::super::Strategy::Fast).diagnostics
    }

    fn only_hint(text: &str) -> (String, String) {
        let d = diagnostics(text);
        assert_eq!(d.len(), 1, "{d:#?}");
        let at = &text[d[0].primary.span.start as usize..d[0].primary.span.end as usize];
        assert_eq!(d[0].code.0, "E001");
        (at.to_owned(), d[0].hint.clone().unwrap_or_default())
    }

    #[test]
    fn a_variable_as_real_is_told_to_use_a_type_and_sees_the_types_of_the_file() {
        let text = "TYPE\n  Level = 1 : 0 : 2 UNIT = \"m\"\n  Temp = 300 : 0 : 1000\nEND\n\
                    MODEL M\n  VARIABLE\n    h AS REAL\nEND\n";
        let (at, hint) = only_hint(text);
        assert_eq!(at, "REAL");
        assert_eq!(
            hint,
            "a VARIABLE takes a TYPE (in this file: `Level`, `Temp`), declared as \
             `TYPE Level = 1.0 : 0.0 : 10.0 UNIT = \"m\" END` (default : lower : upper); \
             REAL is a PARAMETER kind"
        );
    }

    #[test]
    fn the_hint_covers_arrays_port_types_and_files_without_types() {
        let (at, hint) = only_hint("MODEL M\n  VARIABLE\n    x AS ARRAY(3) OF integer\nEND\n");
        assert_eq!(at, "integer");
        assert!(
            hint.starts_with("a VARIABLE takes a TYPE, declared as `TYPE"),
            "{hint}"
        );
        assert!(hint.ends_with("INTEGER is a PARAMETER kind"), "{hint}");
        let (_, hint) = only_hint("PORT_TYPE S\n  F AS LOGICAL\nEND\n");
        assert!(hint.starts_with("a VARIABLE takes a TYPE"), "{hint}");
    }

    #[test]
    fn a_unit_as_real_is_told_to_name_a_model() {
        let (at, hint) = only_hint("MODEL M\n  UNIT\n    U AS REAL\nEND\n");
        assert_eq!(at, "REAL");
        assert!(
            hint.starts_with("a UNIT is an instance of a MODEL"),
            "{hint}"
        );
    }

    #[test]
    fn a_parameter_as_real_is_not_an_error() {
        let d = diagnostics("MODEL M\n  PARAMETER\n    k AS REAL DEFAULT 1\nEND\n");
        assert!(d.is_empty(), "{d:#?}");
    }
}
