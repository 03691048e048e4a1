//! Grammar facts checked directly: keywords are reserved in any letter case except the contextual
//! ones, which are names (and the lists in `keywords.rs` agree with the grammar), identifiers are case-sensitive, operator precedence
//! and associativity, number forms, and the canonical printer's parentheses.

use gmpc_lang::ast::{EquationKind, ExprKind, Item, ModelSection};
use gmpc_lang::keywords::{CONTEXTUAL, DEFERRED, KEYWORDS, is_contextual};
use gmpc_lang::{FileId, parse};

fn codes(text: &str) -> Vec<&'static str> {
    parse(FileId(0), text)
        .diagnostics
        .iter()
        .map(|d| d.code.as_str())
        .collect()
}

/// The right-hand side of the only equation of `MODEL M EQUATION x = <rhs> ; END`, printed.
fn rhs(expr: &str) -> String {
    let parsed = parse(FileId(0), &format!("MODEL M EQUATION x = {expr} ; END"));
    assert!(
        parsed.diagnostics.is_empty(),
        "{expr}: {:?}",
        parsed.diagnostics
    );
    let Item::Model(m) = &parsed.ast.items[0] else {
        panic!("a model")
    };
    let ModelSection::Equation(s) = &m.sections[0] else {
        panic!("equations")
    };
    let EquationKind::Simple { rhs, .. } = &s.items[0].kind else {
        panic!("simple")
    };
    tree(rhs)
}

/// A fully parenthesised rendering of an expression tree.
fn tree(e: &gmpc_lang::ast::Expr) -> String {
    match &e.kind {
        ExprKind::Number(v) => format!("{v}"),
        ExprKind::Path(p) => p.dotted(),
        ExprKind::Unary { op, operand } => format!("{op:?}({})", tree(operand)),
        ExprKind::Binary { op, lhs, rhs } => {
            format!("({} {} {})", tree(lhs), op.symbol(), tree(rhs))
        }
        other => format!("{other:?}"),
    }
}

#[test]
fn every_reserved_keyword_is_refused_as_a_name_in_any_case() {
    for kw in KEYWORDS
        .iter()
        .chain(DEFERRED)
        .filter(|k| !is_contextual(k))
    {
        for spelling in [kw.to_string(), kw.to_lowercase(), capitalise(kw)] {
            let text = format!("MODEL M VARIABLE {spelling} AS T END");
            assert!(
                !codes(&text).is_empty(),
                "`{spelling}` was accepted as a name"
            );
        }
        // A keyword as a prefix of a longer name is fine.
        assert!(
            codes(&format!("MODEL M VARIABLE {kw}x AS T END")).is_empty(),
            "{kw}x"
        );
    }
    let reserved_in_grammar = DEFERRED
        .iter()
        .filter(|k| !is_contextual(k))
        .all(|kw| codes(&format!("MODEL M VARIABLE {kw} AS T END")).contains(&"E015"));
    assert!(reserved_in_grammar, "deferred keywords report E015");
}

#[test]
fn every_contextual_keyword_is_a_name_in_any_case() {
    for kw in CONTEXTUAL {
        for spelling in [kw.to_string(), kw.to_lowercase(), capitalise(kw)] {
            let text = format!(
                "MODEL {spelling} PARAMETER {spelling} AS REAL DEFAULT 1 VARIABLE v AS {spelling} \
                 EQUATION v = {spelling} * 2 ; END"
            );
            assert!(codes(&text).is_empty(), "`{spelling}`: {:?}", codes(&text));
        }
    }
}

fn capitalise(word: &str) -> String {
    let lower = word.to_lowercase();
    let mut chars = lower.chars();
    chars
        .next()
        .map_or_else(String::new, |c| c.to_uppercase().chain(chars).collect())
}

#[test]
fn identifiers_are_case_sensitive_and_keywords_are_not() {
    let parsed = parse(
        FileId(0),
        "model M variable Xa, xa as T equation $Xa = xa; end",
    );
    assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
    let Item::Model(m) = &parsed.ast.items[0] else {
        panic!("a model")
    };
    let ModelSection::Variable(v) = &m.sections[0] else {
        panic!("variables")
    };
    let names: Vec<&str> = v.items[0].names.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(names, ["Xa", "xa"]);
}

#[test]
fn operator_precedence_and_associativity() {
    assert_eq!(rhs("-x^2"), "Neg((x ^ 2))");
    assert_eq!(rhs("2^3^2"), "(2 ^ (3 ^ 2))");
    assert_eq!(rhs("a/b/c"), "((a / b) / c)");
    assert_eq!(rhs("a-b-c"), "((a - b) - c)");
    assert_eq!(rhs("a+b*c^d"), "(a + (b * (c ^ d)))");
    assert_eq!(rhs("-a*b"), "(Neg(a) * b)");
    assert_eq!(rhs("a*-b"), "(a * Neg(b))");
    assert_eq!(rhs("a^-b"), "(a ^ Neg(b))");
    assert_eq!(rhs("(-a)^2"), "(Neg(a) ^ 2)");
    assert_eq!(
        rhs("a < b AND NOT c > d OR e"),
        "(((a < b) AND Not((c > d))) OR e)"
    );
    assert_eq!(rhs("2E-3 + 1e+2 + .5 + 3."), "(((0.002 + 100) + 0.5) + 3)");
}

#[test]
fn printer_keeps_only_needed_parentheses() {
    let cases = [
        ("a - (b - c)", "a - (b - c)"),
        ("(a - b) - c", "a - b - c"),
        ("-(a * b)", "-(a * b)"),
        ("(-a) ^ 2", "(-a) ^ 2"),
        ("- -a", "- -a"),
        ("(a ^ b) ^ c", "(a ^ b) ^ c"),
        ("a ^ (b ^ c)", "a ^ b ^ c"),
        ("(a = b) AND c", "(a = b) AND c"),
        ("NOT (a AND b)", "NOT (a AND b)"),
        ("1E20 + 7.2E10 + 0.1", "1e20 + 72000000000 + 0.1"),
    ];
    for (input, printed) in cases {
        let parsed = parse(FileId(0), &format!("MODEL M EQUATION x = {input} ; END"));
        assert!(
            parsed.diagnostics.is_empty(),
            "{input}: {:?}",
            parsed.diagnostics
        );
        let Item::Model(m) = &parsed.ast.items[0] else {
            panic!("a model")
        };
        let ModelSection::Equation(s) = &m.sections[0] else {
            panic!("equations")
        };
        let EquationKind::Simple { rhs, .. } = &s.items[0].kind else {
            panic!("simple")
        };
        assert_eq!(gmpc_lang::print::print_expr(rhs), printed, "{input}");
    }
}

#[test]
fn spans_point_at_the_source() {
    let text = "MODEL Tank\n  EQUATION\n    $h = -q ;\nEND\n";
    let parsed = parse(FileId(7), text);
    let Item::Model(m) = &parsed.ast.items[0] else {
        panic!("a model")
    };
    assert_eq!(&text[m.name.span.range()], "Tank");
    assert_eq!(m.name.span.file, FileId(7));
    let ModelSection::Equation(s) = &m.sections[0] else {
        panic!("equations")
    };
    assert_eq!(&text[s.keyword_span.range()], "EQUATION");
    let EquationKind::Simple { lhs, rhs } = &s.items[0].kind else {
        panic!("simple")
    };
    assert_eq!(&text[s.items[0].span.range()], "$h = -q ;");
    assert_eq!(&text[lhs.span.range()], "$h");
    assert_eq!(&text[rhs.span.range()], "-q");
}
