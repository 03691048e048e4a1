//! The keywords of the language, case-insensitive. Most are reserved: they start items,
//! sections, statements or expressions, where a name could also stand, so they may not be names
//! in any letter case; the deferred ones are reserved now for features of later versions.
//!
//! The [`CONTEXTUAL`] ones are keywords only where the grammar expects them and names everywhere
//! else, because process engineers name things `Inlet`, `Outlet`, `Flow`, `Rate` or `Target`:
//! they appear only after a fixed keyword (`AS INLET`), after a complete expression or path
//! (attributes `DEFAULT`/`LOWER`/`UPPER`, controller attributes, `STEP`), or at the start of a
//! statement where no name can start one (`INPUTS`/`OUTPUTS`/`FILE` in `LINEARISE`), so reading
//! them as names elsewhere is unambiguous. (`x AS T` followed by `Default AS T` is a second
//! declaration: an attribute keyword is one only when an expression follows it.) `SAMPLE` and
//! `CONTROL` start a CONTROLLER item, where no name can stand except inside `OPTIONS`, whose
//! specifications are told apart by the `:=` after their path. `PRODUCT` is the reduction only
//! when `(` follows it at the start of an operand; a name `Product` is never indexed there,
//! because an *array* may not be named `PRODUCT` (`E005` at its declaration), so `Product(…)`
//! can only be the reduction.
//!
//! `TIME` stays reserved: it is a value on its own, so a name `Time` in an expression would be
//! the same text as the built-in time — no position tells them apart.
//!
//! The grammar (`parser/grammar.pest`) holds the same lists; tests check they agree.

/// Keywords of v1, upper case.
pub const KEYWORDS: &[&str] = &[
    "PORT_TYPE",
    "TYPE",
    "MODEL",
    "PROCESS",
    "USE",
    "END",
    "EXTENDS",
    "PARAMETER",
    "VARIABLE",
    "PORT",
    "UNIT",
    "SET",
    "EQUATION",
    "TOPOLOGY",
    "AS",
    "ARRAY",
    "OF",
    "REAL",
    "INTEGER",
    "LOGICAL",
    "DEFAULT",
    "LOWER",
    "UPPER",
    "INLET",
    "OUTLET",
    "FOR",
    "TO",
    "STEP",
    "DO",
    "IF",
    "THEN",
    "ELSE",
    "WITHIN",
    "SIGMA",
    "PRODUCT",
    "MIN",
    "MAX",
    "EXP",
    "LOG10",
    "LOG",
    "SQRT",
    "ABS",
    "SGN",
    "SIN",
    "COS",
    "TANH",
    "TAN",
    "TIME",
    "AND",
    "OR",
    "NOT",
    "TRUE",
    "FALSE",
    "ASSIGN",
    "PRESET",
    "INITIAL",
    "STEADY_STATE",
    "SOLUTIONPARAMETERS",
    "CONTROLLER",
    "SCHEDULE",
    "SEQUENCE",
    "CONTINUE",
    "UNTIL",
    "RESET",
    "OLD",
    "LINEARISE",
    "INPUTS",
    "OUTPUTS",
    "FILE",
    "ACTIVATE",
    "DEACTIVATE",
    "MESSAGE",
    "STOP",
    "SAMPLE",
    "PREDICTION",
    "CONTROLLED",
    "CONTROL",
    "MANIPULATED",
    "DISTURBANCE",
    "TARGET",
    "WEIGHT",
    "RATE",
    "MOVE_WEIGHT",
    "SOFT",
    "OPTIONS",
    "SELECTOR",
    "CASE",
    "WHEN",
    "SWITCH",
    "INITIALSELECTOR",
];

/// Keywords reserved for later versions, upper case.
pub const DEFERRED: &[&str] = &[
    "DISTRIBUTION_DOMAIN",
    "DISTRIBUTION",
    "PARTIAL",
    "INTEGRAL",
    "BOUNDARY",
    "PARALLEL",
    "WHILE",
    "TASK",
    "REASSIGN",
    "REINITIAL",
    "SAVE",
    "RESTORE",
    "OPTIMISATION",
    "ESTIMATION",
    "FOREIGN_OBJECT",
    "ORDERED_SET",
    "FLOW",
    "STREAM",
];

/// Keywords that are names outside the place the grammar expects them (v1 and deferred).
pub const CONTEXTUAL: &[&str] = &[
    "INLET",
    "OUTLET",
    "DEFAULT",
    "LOWER",
    "UPPER",
    "STEP",
    "RATE",
    "WEIGHT",
    "MOVE_WEIGHT",
    "SOFT",
    "TARGET",
    "INPUTS",
    "OUTPUTS",
    "FILE",
    "SAMPLE",
    "CONTROL",
    "PRODUCT",
    "FLOW",
    "STREAM",
];

/// Top-level item keywords.
pub const ITEMS: &[&str] = &["USE", "TYPE", "PORT_TYPE", "MODEL", "PROCESS"];

/// Section keywords of a `MODEL`.
pub const MODEL_SECTIONS: &[&str] = &[
    "PARAMETER",
    "VARIABLE",
    "PORT",
    "UNIT",
    "SET",
    "EQUATION",
    "TOPOLOGY",
    "SELECTOR",
];

/// Section keywords of a `PROCESS`.
pub const PROCESS_SECTIONS: &[&str] = &[
    "UNIT",
    "SET",
    "ASSIGN",
    "PRESET",
    "INITIAL",
    "INITIALSELECTOR",
    "SOLUTIONPARAMETERS",
    "CONTROLLER",
    "SCHEDULE",
];

/// True if `word` is a v1 keyword (any letter case).
pub fn is_keyword(word: &str) -> bool {
    KEYWORDS.iter().any(|k| k.eq_ignore_ascii_case(word))
}

/// True if `word` is a deferred keyword (any letter case).
pub fn is_deferred(word: &str) -> bool {
    DEFERRED.iter().any(|k| k.eq_ignore_ascii_case(word))
}

/// True if `word` is a contextual keyword (any letter case): a name outside its place.
pub fn is_contextual(word: &str) -> bool {
    CONTEXTUAL.iter().any(|k| k.eq_ignore_ascii_case(word))
}

/// True if `word` is reserved (a v1 or deferred keyword that is not contextual): never a name.
pub fn is_reserved(word: &str) -> bool {
    (is_keyword(word) || is_deferred(word)) && !is_contextual(word)
}

/// What a reserved word does, for the message that refuses it as a name.
pub fn role(word: &str) -> &'static str {
    let upper = word.to_ascii_uppercase();
    let w = upper.as_str();
    let is = |list: &[&str]| list.contains(&w);
    if is_deferred(w) {
        "is reserved for a later version of the language"
    } else if is(ITEMS) {
        "starts an item"
    } else if is(MODEL_SECTIONS) || is(PROCESS_SECTIONS) {
        "starts a section"
    } else if crate::ast::Builtin::from_keyword(w).is_some() {
        "is a built-in function"
    } else if is(&["SIGMA", "PRODUCT"]) {
        "is a reduction (`SIGMA(e)`, `PRODUCT(e)`)"
    } else if is(&["CASE", "WHEN", "SWITCH"]) {
        "is part of the CASE syntax"
    } else if is(&["AND", "OR", "NOT"]) {
        "is an operator"
    } else if is(&["TRUE", "FALSE", "TIME"]) {
        "is a value"
    } else if is(&[
        "SEQUENCE",
        "CONTINUE",
        "UNTIL",
        "RESET",
        "LINEARISE",
        "ACTIVATE",
        "DEACTIVATE",
        "MESSAGE",
        "STOP",
    ]) {
        "is a SCHEDULE task keyword"
    } else if is(&[
        "SAMPLE",
        "PREDICTION",
        "CONTROL",
        "MANIPULATED",
        "CONTROLLED",
        "DISTURBANCE",
        "OPTIONS",
    ]) {
        "starts a CONTROLLER item"
    } else {
        "is part of the statement syntax"
    }
}

/// The candidate closest to `word` (case-insensitive) if it is a plausible misspelling:
/// edit distance 1 for short words, 2 from five letters, or a plural.
pub fn suggest(word: &str, candidates: &[&'static str]) -> Option<&'static str> {
    let upper = word.to_ascii_uppercase();
    let limit = if upper.len() >= 5 { 2 } else { 1 };
    candidates
        .iter()
        .map(|&c| (edit_distance(&upper, c), c))
        .filter(|&(d, c)| d > 0 && (d <= limit || upper.strip_suffix('S') == Some(c)))
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// Levenshtein distance with adjacent transpositions (optimal string alignment), on bytes.
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len().abs_diff(b.len()) > 3 {
        return usize::MAX;
    }
    let mut rows = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in rows.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in rows[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut d = (rows[i - 1][j] + 1)
                .min(rows[i][j - 1] + 1)
                .min(rows[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d = d.min(rows[i - 2][j - 2] + 1);
            }
            rows[i][j] = d;
        }
    }
    rows[a.len()][b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions_catch_plurals_typos_and_transpositions() {
        assert_eq!(suggest("EQUATIONS", MODEL_SECTIONS), Some("EQUATION"));
        assert_eq!(suggest("Variables", MODEL_SECTIONS), Some("VARIABLE"));
        assert_eq!(suggest("PARAMTER", MODEL_SECTIONS), Some("PARAMETER"));
        assert_eq!(suggest("MODLE", ITEMS), Some("MODEL"));
        assert_eq!(suggest("Feed", MODEL_SECTIONS), None);
        assert_eq!(suggest("EQUATION", MODEL_SECTIONS), None);
    }

    #[test]
    fn reserved_words_are_case_insensitive() {
        assert!(is_keyword("equation") && is_keyword("Sigma"));
        assert!(is_deferred("while") && !is_keyword("while"));
        assert!(is_keyword("when") && !is_deferred("Case"));
        assert!(!is_reserved("Flowrate"));
        assert!(is_reserved("Time") && is_reserved("when") && is_reserved("SIGMA"));
        assert!(!is_reserved("Product") && !is_reserved("sample") && !is_reserved("Control"));
    }

    #[test]
    fn contextual_keywords_are_keywords_but_not_reserved() {
        for w in CONTEXTUAL {
            assert!(is_keyword(w) || is_deferred(w), "{w} is no keyword");
            assert!(
                !is_reserved(w) && !is_reserved(&w.to_ascii_lowercase()),
                "{w}"
            );
        }
        assert!(is_contextual("Outlet") && is_contextual("flow") && is_contextual("Product"));
        assert!(!is_contextual("time") && !is_contextual("Controller"));
    }

    #[test]
    fn every_reserved_word_has_a_role() {
        assert_eq!(role("Product"), "is a reduction (`SIGMA(e)`, `PRODUCT(e)`)");
        assert_eq!(role("time"), "is a value");
        assert_eq!(role("Equation"), "starts a section");
        assert_eq!(role("Sample"), "starts a CONTROLLER item");
        assert_eq!(role("exp"), "is a built-in function");
        assert_eq!(
            role("While"),
            "is reserved for a later version of the language"
        );
        assert_eq!(role("Selector"), "starts a section");
        assert_eq!(role("InitialSelector"), "starts a section");
        assert_eq!(role("When"), "is part of the CASE syntax");
        assert_eq!(role("AS"), "is part of the statement syntax");
    }
}
