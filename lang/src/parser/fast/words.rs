//! Word classification for the direct parser: a maximal run of `[A-Za-z0-9_]` is either a name
//! or one keyword (case-insensitive); [`Word::is_name`] says which keywords are contextual (names
//! except where a rule asks for them). This is what the grammar's `!keyword ~ ASCII_ALPHA`
//! guard and the `kw_*` tokens (`^"END" ~ !ident_char`) decide letter by letter; here it is
//! one lookup per word. The list is `keywords::KEYWORDS` plus `keywords::DEFERRED` (a test
//! checks that every reserved word, and nothing else, classifies as a keyword).

use crate::ast;

/// What a word is. Reserved words that the grammar never dispatches on (the deferred ones)
/// are [`Word::Deferred`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Word {
    /// Not reserved: an identifier.
    Name,
    /// A reserved word of a later version (`WHILE`, `PARTIAL`, …).
    Deferred,
    /// A keyword function (`EXP`, `MIN`, `OLD`, …).
    Builtin(ast::Builtin),
    Use,
    Type,
    PortType,
    Model,
    Process,
    End,
    Extends,
    Parameter,
    Variable,
    Port,
    Unit,
    Set,
    Equation,
    Topology,
    As,
    Array,
    Of,
    Real,
    Integer,
    Logical,
    Default,
    Lower,
    Upper,
    Inlet,
    Outlet,
    For,
    To,
    Step,
    Do,
    If,
    Then,
    Else,
    Within,
    Sigma,
    Product,
    Time,
    And,
    Or,
    Not,
    True,
    False,
    Assign,
    Preset,
    Initial,
    SteadyState,
    SolutionParameters,
    Controller,
    Schedule,
    Sequence,
    Continue,
    Until,
    Reset,
    Linearise,
    Inputs,
    Outputs,
    File,
    Activate,
    Deactivate,
    Message,
    Stop,
    Selector,
    Case,
    When,
    Switch,
    InitialSelector,
    Sample,
    Prediction,
    Controlled,
    Control,
    Manipulated,
    Disturbance,
    Target,
    Weight,
    Rate,
    MoveWeight,
    Soft,
    Options,
}

impl Word {
    /// Whether the word can be a name (`ident`): not reserved, or a contextual keyword
    /// (`keywords::CONTEXTUAL`), which is a keyword only where a rule asks for it.
    pub(super) fn is_name(self) -> bool {
        matches!(
            self,
            Word::Name
                | Word::Inlet
                | Word::Outlet
                | Word::Default
                | Word::Lower
                | Word::Upper
                | Word::Step
                | Word::Rate
                | Word::Weight
                | Word::MoveWeight
                | Word::Soft
                | Word::Target
                | Word::Inputs
                | Word::Outputs
                | Word::File
                | Word::Sample
                | Word::Control
                | Word::Product
        )
    }
}

/// The longest reserved word (`DISTRIBUTION_DOMAIN`).
const LONGEST: usize = 19;

/// Classifies `word` (a maximal `[A-Za-z0-9_]` run starting with a letter or `_`).
pub(super) fn classify(word: &[u8]) -> Word {
    let Some(&first) = word.first() else {
        return Word::Name;
    };
    // No reserved word starts with these (the grammar's `ident_start_not_keyword`); most short
    // names in models (`x`, `k`, `y1`) stop here.
    if word.len() > LONGEST
        || !matches!(
            first.to_ascii_uppercase(),
            b'A'..=b'F' | b'I' | b'L'..=b'P' | b'R'..=b'W'
        )
    {
        return Word::Name;
    }
    let mut upper = [0u8; LONGEST];
    let upper = &mut upper[..word.len()];
    for (u, &c) in upper.iter_mut().zip(word) {
        *u = c.to_ascii_uppercase();
    }
    reserved(upper)
}

/// Every reserved word, upper case, sorted by bytes (searched by [`reserved`]).
const RESERVED: &[(&[u8], Word)] = &[
    (b"ABS", Word::Builtin(ast::Builtin::Abs)),
    (b"ACTIVATE", Word::Activate),
    (b"AND", Word::And),
    (b"ARRAY", Word::Array),
    (b"AS", Word::As),
    (b"ASSIGN", Word::Assign),
    (b"BOUNDARY", Word::Deferred),
    (b"CASE", Word::Case),
    (b"CONTINUE", Word::Continue),
    (b"CONTROL", Word::Control),
    (b"CONTROLLED", Word::Controlled),
    (b"CONTROLLER", Word::Controller),
    (b"COS", Word::Builtin(ast::Builtin::Cos)),
    (b"DEACTIVATE", Word::Deactivate),
    (b"DEFAULT", Word::Default),
    (b"DISTRIBUTION", Word::Deferred),
    (b"DISTRIBUTION_DOMAIN", Word::Deferred),
    (b"DISTURBANCE", Word::Disturbance),
    (b"DO", Word::Do),
    (b"ELSE", Word::Else),
    (b"END", Word::End),
    (b"EQUATION", Word::Equation),
    (b"ESTIMATION", Word::Deferred),
    (b"EXP", Word::Builtin(ast::Builtin::Exp)),
    (b"EXTENDS", Word::Extends),
    (b"FALSE", Word::False),
    (b"FILE", Word::File),
    (b"FOR", Word::For),
    (b"FOREIGN_OBJECT", Word::Deferred),
    (b"IF", Word::If),
    (b"INITIAL", Word::Initial),
    (b"INITIALSELECTOR", Word::InitialSelector),
    (b"INLET", Word::Inlet),
    (b"INPUTS", Word::Inputs),
    (b"INTEGER", Word::Integer),
    (b"INTEGRAL", Word::Deferred),
    (b"LINEARISE", Word::Linearise),
    (b"LOG", Word::Builtin(ast::Builtin::Log)),
    (b"LOG10", Word::Builtin(ast::Builtin::Log10)),
    (b"LOGICAL", Word::Logical),
    (b"LOWER", Word::Lower),
    (b"MANIPULATED", Word::Manipulated),
    (b"MAX", Word::Builtin(ast::Builtin::Max)),
    (b"MESSAGE", Word::Message),
    (b"MIN", Word::Builtin(ast::Builtin::Min)),
    (b"MODEL", Word::Model),
    (b"MOVE_WEIGHT", Word::MoveWeight),
    (b"NOT", Word::Not),
    (b"OF", Word::Of),
    (b"OLD", Word::Builtin(ast::Builtin::Old)),
    (b"OPTIMISATION", Word::Deferred),
    (b"OPTIONS", Word::Options),
    (b"OR", Word::Or),
    (b"ORDERED_SET", Word::Deferred),
    (b"OUTLET", Word::Outlet),
    (b"OUTPUTS", Word::Outputs),
    (b"PARALLEL", Word::Deferred),
    (b"PARAMETER", Word::Parameter),
    (b"PARTIAL", Word::Deferred),
    (b"PORT", Word::Port),
    (b"PORT_TYPE", Word::PortType),
    (b"PREDICTION", Word::Prediction),
    (b"PRESET", Word::Preset),
    (b"PROCESS", Word::Process),
    (b"PRODUCT", Word::Product),
    (b"RATE", Word::Rate),
    (b"REAL", Word::Real),
    (b"REASSIGN", Word::Deferred),
    (b"REINITIAL", Word::Deferred),
    (b"RESET", Word::Reset),
    (b"RESTORE", Word::Deferred),
    (b"SAMPLE", Word::Sample),
    (b"SAVE", Word::Deferred),
    (b"SCHEDULE", Word::Schedule),
    (b"SELECTOR", Word::Selector),
    (b"SEQUENCE", Word::Sequence),
    (b"SET", Word::Set),
    (b"SGN", Word::Builtin(ast::Builtin::Sgn)),
    (b"SIGMA", Word::Sigma),
    (b"SIN", Word::Builtin(ast::Builtin::Sin)),
    (b"SOFT", Word::Soft),
    (b"SOLUTIONPARAMETERS", Word::SolutionParameters),
    (b"SQRT", Word::Builtin(ast::Builtin::Sqrt)),
    (b"STEADY_STATE", Word::SteadyState),
    (b"STEP", Word::Step),
    (b"STOP", Word::Stop),
    (b"SWITCH", Word::Switch),
    (b"TAN", Word::Builtin(ast::Builtin::Tan)),
    (b"TANH", Word::Builtin(ast::Builtin::Tanh)),
    (b"TARGET", Word::Target),
    (b"TASK", Word::Deferred),
    (b"THEN", Word::Then),
    (b"TIME", Word::Time),
    (b"TO", Word::To),
    (b"TOPOLOGY", Word::Topology),
    (b"TRUE", Word::True),
    (b"TYPE", Word::Type),
    (b"UNIT", Word::Unit),
    (b"UNTIL", Word::Until),
    (b"UPPER", Word::Upper),
    (b"USE", Word::Use),
    (b"VARIABLE", Word::Variable),
    (b"WEIGHT", Word::Weight),
    (b"WHEN", Word::When),
    (b"WHILE", Word::Deferred),
    (b"WITHIN", Word::Within),
];

/// The first 16 bytes of `word`, big-endian and zero-padded: comparing keys compares the
/// words byte by byte (a shorter word first), so the sorted [`RESERVED`] gives sorted keys.
const fn key(word: &[u8]) -> u128 {
    let mut key = 0u128;
    let mut i = 0;
    while i < 16 {
        key <<= 8;
        if i < word.len() {
            key |= word[i] as u128;
        }
        i += 1;
    }
    key
}

/// The keys of [`RESERVED`], in the same order: one integer comparison per search step.
const KEYS: [u128; RESERVED.len()] = {
    let mut keys = [0u128; RESERVED.len()];
    let mut i = 0;
    while i < RESERVED.len() {
        keys[i] = key(RESERVED[i].0);
        i += 1;
    }
    keys
};

/// The reserved word spelt `upper` (upper case), or [`Word::Name`]. Words longer than 16
/// bytes share a key with their prefix, so a hit is confirmed on the whole word.
fn reserved(upper: &[u8]) -> Word {
    match KEYS.binary_search(&key(upper)) {
        Ok(i) if RESERVED[i].0 == upper => RESERVED[i].1,
        _ => Word::Name,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keywords::{DEFERRED, KEYWORDS, is_contextual, is_keyword, is_reserved};

    #[test]
    fn the_table_is_sorted_and_holds_exactly_the_reserved_words() {
        assert!(
            RESERVED.windows(2).all(|w| w[0].0 < w[1].0),
            "RESERVED is not sorted"
        );
        // Every keyword the grammar dispatches on, and the deferred ones that are not names.
        let mut listed: Vec<&[u8]> = KEYWORDS
            .iter()
            .chain(DEFERRED.iter().filter(|k| !is_contextual(k)))
            .map(|k| k.as_bytes())
            .collect();
        listed.sort_unstable();
        let table: Vec<&[u8]> = RESERVED.iter().map(|(w, _)| *w).collect();
        assert_eq!(table, listed);
        let longest = listed.iter().map(|w| w.len()).max().unwrap_or(0);
        assert_eq!(longest, LONGEST);
    }

    #[test]
    fn every_reserved_word_and_nothing_else_is_a_keyword() {
        for kw in KEYWORDS.iter().chain(DEFERRED) {
            for spelling in [kw.to_string(), kw.to_lowercase()] {
                let word = classify(spelling.as_bytes());
                assert_eq!(word.is_name(), is_contextual(kw), "{spelling}");
                assert_eq!(word == Word::Name, !is_keyword(kw) && is_contextual(kw));
            }
            // A keyword as a prefix or a suffix of a longer word is a name.
            for longer in [
                format!("{kw}X"),
                format!("{kw}_"),
                format!("{kw}1"),
                format!("X{kw}"),
            ] {
                assert_eq!(classify(longer.as_bytes()), Word::Name, "{longer}");
            }
        }
        for kw in DEFERRED.iter().filter(|k| !is_contextual(k)) {
            assert_eq!(classify(kw.as_bytes()), Word::Deferred, "{kw}");
        }
        for b in ast::Builtin::ALL {
            assert_eq!(classify(b.keyword().as_bytes()), Word::Builtin(*b));
        }
        // The last three share the 16-byte search key of a long reserved word.
        for name in [
            "x",
            "_a",
            "Feed",
            "Ends",
            "LOGx",
            "E",
            "A",
            "SIGMA_",
            "z9",
            "k",
            "SOLUTIONPARAMETE",
            "DISTRIBUTION_DOM",
            "SOLUTIONPARAMETERZ",
        ] {
            assert_eq!(classify(name.as_bytes()), Word::Name, "{name}");
            assert!(!is_reserved(name));
        }
    }

    #[test]
    fn classification_agrees_with_the_keyword_lists_on_every_short_word() {
        // Every word of up to three letters from a small alphabet, in both cases.
        let letters = b"ADEFILNOSTRXa_";
        let mut words = Vec::new();
        for &a in letters {
            words.push(vec![a]);
            for &b in letters {
                words.push(vec![a, b]);
                for &c in letters {
                    words.push(vec![a, b, c]);
                }
            }
        }
        for w in words.iter().filter(|w| w[0] != b'_' || w.len() > 1) {
            let text = std::str::from_utf8(w).expect("ASCII");
            assert_eq!(
                !classify(w).is_name(),
                is_reserved(text),
                "{text}: classify and keywords.rs disagree"
            );
        }
    }
}
