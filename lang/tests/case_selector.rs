//! CASE / SELECTOR / SWITCH TO / INITIALSELECTOR: the tree the parser builds (spans
//! included), that the words are keywords now (no `E015`), and recovery around them.

use gmpc_lang::ast::{EquationKind, ExprKind, Item, ModelSection, ProcessSection};
use gmpc_lang::{FileId, Span, parse};

/// The text of `span` in `src`.
fn at(src: &str, span: Span) -> &str {
    &src[span.start as usize..span.end as usize]
}

const MODEL: &str = "MODEL T
  VARIABLE h AS L
  SELECTOR
    Mode AS (Filling, Draining) DEFAULT Filling
  EQUATION
    CASE Mode OF
      WHEN Filling :
        $h = 1 ;
        SWITCH TO Draining IF h > 2 ;
      WHEN Draining :
        $h = -1 ;
        SWITCH TO Filling IF h < 1 ;
    END
END
PROCESS P
  UNIT t AS T
  INITIALSELECTOR t.Mode := Draining ;
END
";

fn model(items: &[Item]) -> &gmpc_lang::ast::Model {
    items
        .iter()
        .find_map(|i| match i {
            Item::Model(m) => Some(m),
            _ => None,
        })
        .expect("a model")
}

#[test]
fn the_tree_holds_states_branches_and_transitions_at_their_spans() {
    let parsed = parse(FileId(0), MODEL);
    assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
    let m = model(&parsed.ast.items);
    let sel = m
        .sections
        .iter()
        .find_map(|s| match s {
            ModelSection::Selector(s) => Some(s),
            _ => None,
        })
        .expect("a SELECTOR section");
    let d = &sel.items[0];
    assert_eq!(d.names[0].name, "Mode");
    let states: Vec<&str> = d.states.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(states, ["Filling", "Draining"]);
    assert_eq!(d.default.as_ref().map(|s| s.name.as_str()), Some("Filling"));
    assert_eq!(
        at(MODEL, d.span),
        "Mode AS (Filling, Draining) DEFAULT Filling"
    );
    let eqs = m
        .sections
        .iter()
        .find_map(|s| match s {
            ModelSection::Equation(s) => Some(s),
            _ => None,
        })
        .expect("an EQUATION section");
    let EquationKind::Case { selector, branches } = &eqs.items[0].kind else {
        panic!("not a CASE: {:?}", eqs.items[0].kind);
    };
    assert_eq!(selector.dotted(), "Mode");
    assert_eq!(branches.len(), 2);
    assert_eq!(branches[1].state.name, "Draining");
    assert_eq!(branches[0].equations.len(), 1);
    let s = &branches[0].switches[0];
    assert_eq!(s.to.name, "Draining");
    assert_eq!(at(MODEL, s.span), "SWITCH TO Draining IF h > 2 ;");
    assert_eq!(at(MODEL, s.condition.span), "h > 2");
    let text = at(MODEL, eqs.items[0].span);
    assert!(
        text.starts_with("CASE Mode OF") && text.ends_with("END"),
        "{text}"
    );
    let Item::Process(p) = &parsed.ast.items[1] else {
        panic!("no process");
    };
    let ProcessSection::InitialSelector(init) = &p.sections[1] else {
        panic!("no INITIALSELECTOR: {:?}", p.sections[1]);
    };
    let gmpc_lang::ast::SpecKind::Assign { target, value } = &init.items[0].kind else {
        panic!("not an assignment");
    };
    assert_eq!(target.dotted(), "t.Mode");
    assert!(matches!(&value.kind, ExprKind::Path(v) if v.dotted() == "Draining"));
}

#[test]
fn the_words_are_keywords_not_names_and_not_deferred() {
    let src = "MODEL M\n  VARIABLE when AS L\nEND\n";
    let parsed = parse(FileId(0), src);
    let codes: Vec<&str> = parsed.diagnostics.iter().map(|d| d.code.as_str()).collect();
    assert_eq!(codes, ["E005"], "{:?}", parsed.diagnostics);
    assert!(
        parsed.diagnostics[0]
            .message
            .contains("`when` is a keyword")
    );
}

#[test]
fn a_broken_switch_inside_a_case_is_reported_and_the_rest_still_parses() {
    // The SWITCH's `IF` opens no block: recovery skips the CASE to its own END and the next
    // equation and model parse.
    let src = "MODEL M
  EQUATION
    CASE Mode OF
      WHEN A :
        x = 1 ;
        SWITCH TO IF x > 1 ;
      WHEN B :
        x = 2 ;
    END
    y = 3 ;
END
MODEL N
END
";
    let parsed = parse(FileId(0), src);
    let errors: Vec<_> = parsed.diagnostics.iter().filter(|d| d.is_error()).collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert_eq!(at(src, errors[0].primary.span), "IF", "{errors:?}");
    let m = model(&parsed.ast.items);
    let ModelSection::Equation(eqs) = &m.sections[0] else {
        panic!("no equations");
    };
    assert_eq!(
        eqs.items.len(),
        1,
        "only `y = 3 ;` survives: {:?}",
        eqs.items
    );
    assert_eq!(parsed.ast.items.len(), 2);
}

#[test]
fn a_when_without_case_is_a_syntax_error_not_a_deferred_keyword() {
    let parsed = parse(
        FileId(0),
        "MODEL M\n  EQUATION\n    WHEN A : x = 1 ;\nEND\n",
    );
    assert!(parsed.diagnostics.iter().any(|d| d.is_error()));
    assert!(
        parsed.diagnostics.iter().all(|d| d.code.as_str() != "E015"),
        "{:?}",
        parsed.diagnostics
    );
}
