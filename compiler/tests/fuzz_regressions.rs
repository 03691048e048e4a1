//! Inputs that crashed or hung the front half (found by the `fuzz/` targets and by hand, brief
//! "bad input never panics"), each kept as the diagnostic it must now give. Every test builds
//! its model text in memory: no files, no randomness.

use gmpc_compiler::{Library, compile};
use gmpc_lang::Diagnostic;

/// A chain of `n` models, `M0` (one state) to `M{n-1}`, each holding the previous one as a UNIT
/// (`units`) or extending it (`!units`), and a PROCESS instantiating the last.
fn chain(n: usize, units: bool) -> String {
    let mut s = String::from(
        "TYPE\n  X = 1.0 : -10.0 : 10.0 UNIT = \"m\"\nEND\n\
         MODEL M0\n  PARAMETER k AS REAL DEFAULT 1.0 UNIT = \"1/s\"\n  VARIABLE x AS X\n  \
         EQUATION $x = -k * x ;\nEND\n",
    );
    for i in 1..n {
        if units {
            s += &format!("MODEL M{i}\n  UNIT s AS M{}\nEND\n", i - 1);
        } else {
            s += &format!("MODEL M{i} EXTENDS M{}\nEND\n", i - 1);
        }
    }
    s += &format!("PROCESS P\n  UNIT T AS M{}\nEND\n", n - 1);
    s
}

fn errors(text: &str) -> Vec<Diagnostic> {
    let lib = Library::single("chain.gpm", text);
    match compile(&lib, None) {
        Ok(_) => Vec::new(),
        Err(d) => d.into_iter().filter(Diagnostic::is_error).collect(),
    }
}

/// The 1-based line of a diagnostic's primary span in `text`.
fn line(text: &str, d: &Diagnostic) -> usize {
    text[..d.primary.span.start as usize].matches('\n').count() + 1
}

#[test]
fn units_nested_64_deep_compile_and_65_are_an_e107_at_the_innermost_unit() {
    assert_eq!(errors(&chain(64, true)), Vec::new());
    let text = chain(65, true);
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:?}");
    let d = &found[0];
    assert_eq!(d.code.0, "E107");
    assert_eq!(d.message, "UNITs nested deeper than 64 levels");
    assert_eq!(
        d.primary.message,
        "`M0` is instantiated here, 64 UNITs down"
    );
    // `UNIT s AS M0` is in M1, the model declared on lines 9-11.
    assert_eq!(&text[d.primary.span.range()], "s");
    assert_eq!(line(&text, d), 10);
    assert!(d.hint.as_deref().unwrap().contains("a few levels deep"));
}

#[test]
fn ten_thousand_nested_units_are_the_e107_not_a_stack_overflow() {
    // Overflowed the main thread's 8 MB stack in release before the depth limit (and this
    // test thread's 2 MB far sooner).
    let found = errors(&chain(10_000, true));
    assert!(!found.is_empty());
    assert!(
        found
            .iter()
            .all(|d| d.code.0 == "E107" || d.code.0 == "E101")
    );
    assert_eq!(found.iter().filter(|d| d.code.0 == "E107").count(), 1);
}

#[test]
fn an_extends_chain_of_64_compiles_and_of_65_is_one_e103_at_the_cut() {
    assert_eq!(errors(&chain(64, false)), Vec::new());
    let text = chain(65, false);
    let found = errors(&text);
    assert_eq!(found.len(), 1, "{found:?}");
    let d = &found[0];
    assert_eq!(d.code.0, "E103");
    assert_eq!(d.message, "EXTENDS chain deeper than 64 models");
    assert_eq!(
        d.primary.message,
        "the chain of `M64` reaches its 64th base here"
    );
    // The cut is the `EXTENDS M0` of M1.
    assert_eq!(&text[d.primary.span.range()], "M0");
    assert_eq!(line(&text, d), 9);
}

#[test]
fn ten_thousand_chained_extends_are_one_e103() {
    // Took minutes before the bound: every model's chain walked and cycle-checked, cubic.
    let found = errors(&chain(10_000, false));
    assert_eq!(found.iter().filter(|d| d.code.0 == "E103").count(), 1);
}
