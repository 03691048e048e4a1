//! The reserved words of the language. Keywords are case-insensitive and may not be used as
//! names in any letter case; the deferred ones are reserved now for features of later versions.
//! The grammar (`parser/grammar.pest`) holds the same lists; a test checks they agree.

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
];

/// Keywords reserved for later versions, upper case.
pub const DEFERRED: &[&str] = &[
    "SELECTOR",
    "CASE",
    "WHEN",
    "SWITCH",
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
];

/// Section keywords of a `PROCESS`.
pub const PROCESS_SECTIONS: &[&str] = &[
    "UNIT",
    "SET",
    "ASSIGN",
    "PRESET",
    "INITIAL",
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

/// True if `word` is reserved (v1 or deferred).
pub fn is_reserved(word: &str) -> bool {
    is_keyword(word) || is_deferred(word)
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
        assert!(is_deferred("when") && !is_keyword("when"));
        assert!(!is_reserved("Flowrate"));
    }
}
