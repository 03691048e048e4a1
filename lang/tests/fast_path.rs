//! The direct parser (the fast path of `parse`) against the pest path it replaces for clean
//! files (`parse_with_pest_only`): on every example, standard-library file, corpus file and
//! the benchmark model, and on randomly edited copies of them, both give the same tree — spans
//! included — and the same diagnostics. The edits that keep a file valid (comments and odd
//! whitespace between tokens, keyword case) must mostly still be taken by the direct parser,
//! or the speed-up would be silently lost.

mod common;

use common::generated::generated_model;
use common::{crate_dir, gpm_files};
use gmpc_lang::{FileId, Parsed, parse, parse_with_pest_only};
use proptest::prelude::*;

/// Asserts that both paths give the same tree, printed text and diagnostics for `text`.
fn assert_same(text: &str, what: &str) -> Parsed {
    let fast = parse(FileId(0), text);
    let pest = parse_with_pest_only(FileId(0), text);
    assert_eq!(
        fast.diagnostics, pest.diagnostics,
        "{what}: the diagnostics differ\n{text}"
    );
    assert_eq!(
        gmpc_lang::print::print(&fast.ast),
        gmpc_lang::print::print(&pest.ast),
        "{what}: the printed trees differ\n{text}"
    );
    if fast.ast != pest.ast {
        // Spans are the usual culprit: show the first differing node.
        let a = format!("{:#?}", fast.ast);
        let b = format!("{:#?}", pest.ast);
        let line = a
            .lines()
            .zip(b.lines())
            .position(|(x, y)| x != y)
            .unwrap_or(0);
        let context = |s: &str| {
            s.lines()
                .skip(line.saturating_sub(12))
                .take(16)
                .collect::<Vec<_>>()
                .join("\n")
        };
        panic!(
            "{what}: the trees differ at line {line} of their debug output\n\
             --- direct:\n{}\n--- pest:\n{}\n--- text:\n{text}",
            context(&a),
            context(&b)
        );
    }
    fast
}

/// The valid `.gpm` files: examples, standard library and the valid corpus.
fn valid_files() -> Vec<(String, String)> {
    let dir = crate_dir();
    let mut paths = gpm_files(&dir.join("../examples"));
    paths.extend(gpm_files(&dir.join("../stdlib")));
    paths.extend(gpm_files(&dir.join("tests/corpus/valid")));
    paths
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("read a valid file");
            (p.display().to_string(), text)
        })
        .collect()
}

#[test]
fn examples_stdlib_and_corpus_give_the_same_tree_on_both_paths() {
    let files = valid_files();
    assert!(files.len() >= 15, "examples, stdlib or corpus missing");
    for (name, text) in &files {
        let parsed = assert_same(text, name);
        assert!(
            parsed.diagnostics.is_empty(),
            "{name}: {:?}",
            parsed.diagnostics
        );
        assert!(
            gmpc_lang::bench_direct_only(text).is_some(),
            "{name}: the direct parser declines a valid file"
        );
    }
}

#[test]
fn the_invalid_corpus_gives_the_same_diagnostics_on_both_paths() {
    for path in gpm_files(&crate_dir().join("tests/corpus/invalid")) {
        let bytes = std::fs::read(&path).expect("read an invalid file");
        if let Ok(text) = std::str::from_utf8(&bytes) {
            let parsed = assert_same(text, &path.display().to_string());
            assert!(parsed.has_errors() || !parsed.diagnostics.is_empty());
        }
    }
}

#[test]
fn the_benchmark_model_gives_the_same_tree_on_both_paths() {
    let text = generated_model(3_000);
    assert_same(&text, "generated model");
    assert_eq!(gmpc_lang::bench_direct_only(&text), Some(2));
}

#[test]
fn spans_keep_the_trailing_comments_pest_gives_them() {
    // Rules that end in an optional part or a repetition end after the trivia that follows
    // them (trimmed of whitespace, not of comments); an expression with an operator ends at
    // its last operand; a dotted path with indices ends at its `)`.
    let text = "MODEL M # m\n PARAMETER # none\n VARIABLE\n  x AS T DEFAULT 1 # c\n  \
                y AS T DEFAULT 1 + 2 # d\n  z AS T DEFAULT a.b(1) # e\n  w AS T # f\n  ; \
                EQUATION x = a.b # g\n ; y = a(1) { h } ; z = $q # i\n ; IF a = b # j\n \
                THEN ELSE # k\n END\n UNIT { l }\nEND # tail\n";
    let parsed = assert_same(text, "comments");
    assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
    let spanned = |needle: &str| text.find(needle).expect("needle") + needle.len();
    let gmpc_lang::ast::Item::Model(m) = &parsed.ast.items[0] else {
        panic!("a model")
    };
    // `PARAMETER` with no declarations ends after its comment.
    let gmpc_lang::ast::ModelSection::Parameter(parameters) = &m.sections[0] else {
        panic!("a PARAMETER section")
    };
    assert_eq!(parameters.span.end as usize, spanned("# none"));
    // The attribute `DEFAULT 1 # c` ends after its comment, `DEFAULT 1 + 2 # d` at the `2`;
    // a declaration without `;` ends after the trivia that follows it.
    let gmpc_lang::ast::ModelSection::Variable(variables) = &m.sections[1] else {
        panic!("a VARIABLE section")
    };
    let attr_end = |i: usize| variables.items[i].attrs[0].span.end as usize;
    assert_eq!(attr_end(0), spanned("DEFAULT 1 # c"));
    assert_eq!(attr_end(1), spanned("DEFAULT 1 + 2"));
    assert_eq!(
        variables.items[1].span.end as usize,
        spanned("DEFAULT 1 + 2 # d")
    );
}

#[test]
fn operators_calls_and_paths_in_every_combination_agree() {
    let operands = [
        "x",
        "a.b",
        "a(1, i+1).c",
        "y (2)",
        "$x",
        "$ a . b",
        "TIME",
        "true",
        "FALSE",
        "1",
        "2.5",
        ".5",
        "1e3",
        "1.E-2",
        "3E+2",
        "SIN(x)",
        "MIN()",
        "max(a , b)",
        "SIGMA(v)",
        "PRODUCT ( w )",
        "Product",
        "product.q(2)",
        "Product {c} (w)",
        "Sample(1)",
        "control",
        "In(i).F",
        "\"s\"\"t\"",
        "(p)",
        "( q = r )",
        "OLD(z)",
        "1e",
        "x.5",
        "MIN x",
    ];
    let operators = [
        "+", "-", "*", "/", "^", "<", "<=", ">", ">=", "<>", "=", "AND", "or", "->", "- >",
    ];
    let prefixes = ["", "-", "+", "NOT ", "- -", "not", "-NOT "];
    let gaps = ["", " ", "\n", " # c\n", "{c}", "\t", "\u{b}"];
    let mut n = 0usize;
    for (i, a) in operands.iter().enumerate() {
        for (j, op) in operators.iter().enumerate() {
            let b = operands[(i * 7 + j * 3) % operands.len()];
            let c = operands[(i + j * 5 + 1) % operands.len()];
            let pre = prefixes[(i + j) % prefixes.len()];
            let gap = gaps[(i * 3 + j) % gaps.len()];
            let op2 = operators[(i + 2 * j + 1) % operators.len()];
            let e = format!("{pre}{a}{gap}{op}{gap}{b} {op2} {c}");
            let text = format!(
                "MODEL M EQUATION\n x = {e} ;\n IF {e} THEN y = {e}{gap}; END\nEND\n\
                 PROCESS P CONTROLLER C MANIPULATED u LOWER {e}{gap}TARGET t := {e}{gap};\
                 END SCHEDULE SEQUENCE CONTINUE UNTIL {e}{gap}CONTINUE FOR {e}{gap}END END\n"
            );
            let parsed = assert_same(&text, "expression");
            n += usize::from(parsed.diagnostics.is_empty());
        }
    }
    // Many of the combinations are valid, so the direct parser's tree was compared.
    assert!(n > 50, "only {n} valid combinations");
}

#[test]
fn the_deepest_expressions_the_pre_scan_allows_agree_without_overflow() {
    // 999 right-associative powers of negated operands inside 60 parentheses: the deepest
    // recursion of either path (the pre-scan refuses more than 1000 operators or 64 levels).
    let chain = vec!["-a"; 1000].join("^");
    let text = format!(
        "MODEL M EQUATION x = {}{chain}{} ; END",
        "(".repeat(60),
        ")".repeat(60)
    );
    let parsed = assert_same(&text, "deep expression");
    assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
    assert_eq!(gmpc_lang::bench_direct_only(&text), Some(1));
}

/// A small deterministic generator (the tests must not depend on a seed file).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 33) as usize) % n.max(1)
    }
}

/// Inserts `gap` next to existing whitespace at or after `at` (never inside a token), or flips
/// the case of the letter at or after `at`.
fn edit(text: &mut String, at: usize, gap: &str) {
    let bytes = text.as_bytes();
    let from = at % (bytes.len() + 1);
    if gap == "case" {
        if let Some(p) = (from..bytes.len()).find(|&p| bytes[p].is_ascii_alphabetic()) {
            let flipped = (bytes[p] ^ 0x20) as char;
            text.replace_range(p..=p, flipped.encode_utf8(&mut [0; 4]));
        }
        return;
    }
    if let Some(p) = (from..bytes.len()).find(|&p| matches!(bytes[p], b' ' | b'\n')) {
        text.insert_str(p, gap);
    }
}

#[test]
fn comments_whitespace_and_keyword_case_between_tokens_keep_the_direct_parser() {
    let gaps = [
        " ",
        "\n",
        "\t",
        "\r\n",
        "\u{b}",
        "\u{c}",
        "# note\n",
        "#\n",
        "{ note }",
        "{}",
        "{ multi\n line }",
        " # x { y\n",
        "case",
    ];
    let files = valid_files();
    let mut rng = Lcg(7);
    let (mut valid, mut direct) = (0usize, 0usize);
    for (name, text) in &files {
        for _ in 0..12 {
            let mut edited = text.clone();
            for _ in 0..1 + rng.below(4) {
                edit(
                    &mut edited,
                    rng.below(text.len() + 1),
                    gaps[rng.below(gaps.len())],
                );
            }
            let parsed = assert_same(&edited, name);
            if parsed.diagnostics.is_empty() {
                valid += 1;
                direct += usize::from(gmpc_lang::bench_direct_only(&edited).is_some());
            }
        }
    }
    // An edit inside a comment or string can break the file (a newline ends a `#` comment, a
    // `}` closes a `{` one); the others keep it valid, and then the direct parser must take it.
    assert!(valid >= 100, "only {valid} edited files stayed valid");
    assert_eq!(
        direct, valid,
        "the direct parser declined valid edited files"
    );
}

#[test]
fn deleted_duplicated_and_swapped_lines_agree_on_both_paths() {
    // Line edits keep many files valid in new shapes (a section without declarations, a
    // declaration without `;` before another section, a statement moved into another block).
    let files = valid_files();
    let mut rng = Lcg(11);
    let (mut valid, mut direct) = (0usize, 0usize);
    for (name, text) in &files {
        for _ in 0..12 {
            let mut lines: Vec<&str> = text.lines().collect();
            for _ in 0..1 + rng.below(3) {
                let (i, j) = (rng.below(lines.len()), rng.below(lines.len()));
                match rng.below(3) {
                    0 => {
                        lines.remove(i);
                    }
                    1 => lines.insert(i, lines[j]),
                    _ => lines.swap(i, j),
                }
                if lines.is_empty() {
                    break;
                }
            }
            let edited = lines.join("\n");
            let parsed = assert_same(&edited, name);
            if parsed.diagnostics.is_empty() {
                valid += 1;
                direct += usize::from(gmpc_lang::bench_direct_only(&edited).is_some());
            }
        }
    }
    assert!(valid >= 20, "only {valid} edited files stayed valid");
    assert_eq!(
        direct, valid,
        "the direct parser declined valid edited files"
    );
}

/// One random byte edit (as in robustness.rs).
fn byte_edit() -> impl Strategy<Value = (usize, u8, u8)> {
    let bytes = prop_oneof![
        3 => prop::sample::select(b"();:=,.$#{}\"+-*/^<> \n\tEeA0_".to_vec()),
        1 => any::<u8>(),
    ];
    (any::<usize>(), bytes, 0u8..3)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Damaged files: whatever the damage, both paths agree (the direct parser must decline
    /// every file pest rejects, and build the same tree for every file pest accepts).
    #[test]
    fn damaged_files_agree_on_both_paths(
        seed in any::<prop::sample::Index>(),
        edits in prop::collection::vec(byte_edit(), 1..5),
    ) {
        let files = valid_files();
        let (name, text) = seed.get(&files);
        let mut bytes = text.clone().into_bytes();
        for &(at, b, kind) in &edits {
            let p = at % (bytes.len() + 1);
            match kind {
                0 => bytes.insert(p, b),
                1 if p < bytes.len() => { bytes.remove(p); }
                _ if p < bytes.len() => bytes[p] = b,
                _ => {}
            }
        }
        if let Ok(edited) = std::str::from_utf8(&bytes) {
            assert_same(edited, name);
        }
    }
}
