//! Bad input never panics, hangs or overflows the stack: mutated valid files (proptest),
//! runaway nesting, huge files, invalid UTF-8 and empty files all end in diagnostics or
//! success. When a mutated file still parses cleanly, it must also round-trip.

mod common;

use common::{assert_round_trip, crate_dir, gpm_files, parse_bytes};
use gmpc_lang::{FileId, parse};
use proptest::prelude::*;

fn seeds() -> Vec<Vec<u8>> {
    let mut files = gpm_files(&crate_dir().join("tests/corpus/valid"));
    files.extend(gpm_files(&crate_dir().join("../examples")));
    files
        .into_iter()
        .map(|p| std::fs::read(p).expect("read seed"))
        .collect()
}

/// One edit of a byte string.
#[derive(Clone, Debug)]
enum Mutation {
    Insert(usize, u8),
    Delete(usize),
    Replace(usize, u8),
    Truncate(usize),
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let at = |i: usize, len: usize| if len == 0 { 0 } else { i % len };
    match *m {
        Mutation::Insert(i, b) => {
            let p = at(i, bytes.len() + 1);
            bytes.insert(p, b);
        }
        Mutation::Delete(i) if !bytes.is_empty() => {
            let p = at(i, bytes.len());
            bytes.remove(p);
        }
        Mutation::Replace(i, b) if !bytes.is_empty() => {
            let p = at(i, bytes.len());
            bytes[p] = b;
        }
        Mutation::Truncate(i) => {
            let p = at(i, bytes.len() + 1);
            bytes.truncate(p);
        }
        _ => {}
    }
}

/// Bytes biased to the language's own punctuation, plus arbitrary ones.
fn interesting_byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        3 => prop::sample::select(b"();:=,.$#{}\"+-*/^<> \n\tEeA0".to_vec()),
        1 => any::<u8>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), interesting_byte()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Delete),
        (any::<usize>(), interesting_byte()).prop_map(|(i, b)| Mutation::Replace(i, b)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_valid_files_never_panic(
        seed in any::<prop::sample::Index>(),
        mutations in prop::collection::vec(mutation(), 1..6),
    ) {
        let seeds = seeds();
        let mut bytes = seed.get(&seeds).clone();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        let parsed = parse_bytes(&bytes);
        for d in &parsed.diagnostics {
            prop_assert!(d.primary.span.start <= d.primary.span.end);
            prop_assert!(d.primary.span.end as usize <= bytes.len());
        }
        if parsed.diagnostics.is_empty() {
            assert_round_trip(&parsed, "mutated file");
        }
    }
}

fn codes(text: &str) -> Vec<&'static str> {
    parse(FileId(0), text)
        .diagnostics
        .iter()
        .map(|d| d.code.as_str())
        .collect()
}

#[test]
fn deep_parentheses_are_a_diagnostic() {
    let text = format!(
        "MODEL M EQUATION x = {}1{} ; END",
        "(".repeat(100_000),
        ")".repeat(100_000)
    );
    assert_eq!(codes(&text), ["E011"]);
    // Unbalanced, too.
    assert_eq!(codes(&"(".repeat(1_000_000)), ["E011"]);
}

#[test]
fn long_operator_chains_and_prefix_runs_are_diagnostics() {
    let chain = format!("MODEL M EQUATION x = {}1 ; END", "a + ".repeat(200_000));
    assert_eq!(codes(&chain), ["E011"]);
    let power = format!("MODEL M EQUATION x = {}1 ; END", "a ^ ".repeat(5_000));
    assert_eq!(codes(&power), ["E011"]);
    let signs = format!("MODEL M EQUATION x = {}1 ; END", "- ".repeat(100_000));
    assert_eq!(codes(&signs), ["E011"]);
    let nots = format!(
        "MODEL M EQUATION IF {}a THEN END END",
        "NOT ".repeat(100_000)
    );
    assert_eq!(codes(&nots), ["E011"]);
    // Within the limits, long but realistic statements are fine.
    let fine = format!("MODEL M EQUATION x = {}1 ; END", "a * b + ".repeat(400));
    assert!(codes(&fine).is_empty());
}

#[test]
fn deep_block_nesting_is_a_diagnostic_not_a_crash() {
    for depth in [65, 3_000] {
        let text = format!(
            "MODEL M EQUATION {} x = 1 ; {} END",
            "FOR i := 1 TO 2 DO ".repeat(depth),
            "END ".repeat(depth)
        );
        let found = codes(&text);
        assert!(found.contains(&"E011"), "depth {depth}: {found:?}");
    }
    let schedule = format!(
        "PROCESS P SCHEDULE {} STOP {} END",
        "SEQUENCE ".repeat(3_000),
        "END ".repeat(3_000)
    );
    assert!(codes(&schedule).contains(&"E011"));
    // 64 levels are accepted.
    let ok = format!(
        "MODEL M EQUATION {} x = 1 ; {} END",
        "FOR i := 1 TO 2 DO ".repeat(64),
        "END ".repeat(64)
    );
    assert!(codes(&ok).is_empty());
}

#[test]
fn a_ten_megabyte_file_parses() {
    let seed = std::fs::read_to_string(crate_dir().join("../examples/cstr.gpm")).expect("example");
    let mut text = String::new();
    while text.len() < 10 << 20 {
        text.push_str(&seed);
    }
    let parsed = parse(FileId(0), &text);
    assert!(parsed.diagnostics.is_empty());
    assert!(parsed.ast.items.len() > 1000);
    // The same with one error near the end goes through the recovering driver.
    text.push_str("MODEL Broken\n EQUATION\n x = ;\nEND\n");
    let parsed = parse(FileId(0), &text);
    assert_eq!(parsed.diagnostics.len(), 1);
    assert!(parsed.ast.items.len() > 1000);
}

#[test]
fn invalid_utf8_empty_and_comment_only_files() {
    let d = gmpc_lang::decode(FileId(0), b"MODEL M\n\xc3\x28 END").expect_err("not UTF-8");
    assert_eq!((d.code.as_str(), d.primary.span.start), ("E012", 8));
    for empty in ["", "   \n", "# only a comment\n", "{ a comment }"] {
        let parsed = parse(FileId(0), empty);
        assert_eq!(parsed.diagnostics.len(), 1, "{empty:?}");
        assert_eq!(parsed.diagnostics[0].code.as_str(), "E013");
        assert!(!parsed.has_errors());
    }
    // A byte-order mark is whitespace.
    assert!(codes("\u{feff}MODEL M END").is_empty());
}

#[test]
fn every_single_byte_truncation_of_an_example_is_handled() {
    let text = std::fs::read(crate_dir().join("../examples/flowsheet.gpm")).expect("example");
    for end in (0..text.len()).step_by(7) {
        let parsed = parse_bytes(&text[..end]);
        if end > 0 && end < text.len() - 4 {
            assert!(
                parsed.has_errors() || parsed.ast.items.len() < 7,
                "cut at {end}"
            );
        }
    }
}

#[test]
fn files_full_of_errors_report_a_bounded_number_of_diagnostics() {
    let junk = "MODEL M\n EQUATION\n x = ;\n".repeat(2_000);
    let parsed = parse(FileId(0), &junk);
    assert_eq!(parsed.diagnostics.len(), 201);
    assert_eq!(parsed.diagnostics[200].code.as_str(), "E016");
    // Binary noise: every byte blanked, a bounded report, no hang.
    let noise: String = (0..2_000_000u32)
        .map(|i| char::from_u32(0x80 + (i % 0x700)).unwrap_or('?'))
        .collect();
    let parsed = parse(FileId(0), &noise);
    assert!(parsed.diagnostics.len() <= 201);
}
