//! Error messages do not depend on what other threads parse at the same time.
//!
//! pest's error detail (the literal tokens of "expected …" lists) is one process-wide switch
//! that the recovering driver needs on and a plain pest parse needs off. Parsing files with
//! errors on several threads at once, while other threads run plain pest parses of clean
//! files, must give every thread exactly the diagnostics a lone parse gives.

mod common;

use common::generated::generated_model;
use common::{crate_dir, gpm_files};
use gmpc_lang::{Diagnostic, FileId, parse, parse_with_pest_only};

/// Everything a user sees of a diagnostic, as one string.
fn render(diagnostics: &[Diagnostic]) -> String {
    diagnostics
        .iter()
        .map(|d| {
            let secondary: Vec<String> = d
                .secondary
                .iter()
                .map(|l| format!("{:?} {}", l.span, l.message))
                .collect();
            format!(
                "{} {:?} {} | {} | {} | {}",
                d.code.0,
                d.primary.span,
                d.message,
                d.primary.message,
                d.hint.as_deref().unwrap_or(""),
                secondary.join("; ")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The invalid corpus (UTF-8 files) plus files whose messages list literal tokens.
fn bad_files() -> Vec<String> {
    let mut files: Vec<String> = gpm_files(&crate_dir().join("tests/corpus/invalid"))
        .iter()
        .filter_map(|p| String::from_utf8(std::fs::read(p).expect("read corpus file")).ok())
        .collect();
    files.extend(
        [
            "MODEL M\n  VARIABLE x AS T\n  EQUATION\n    x 3 ;\nEND\n",
            "PROCESS P\n  UNIT m AS M\n  ASSIGN\n    m.x 1 ;\nEND\n",
            "MODEL M\n  TOPOLOGY\n    a.Out b.In ;\nEND\n",
            "TYPE\n  T = 1 : 0 2\nEND\n",
            "MODEL M\n  EQUATION\n    FOR i := 1 3 DO x(i) = 1 ; END\nEND\n",
        ]
        .map(str::to_owned),
    );
    files
}

#[test]
fn messages_are_the_same_when_files_are_parsed_on_many_threads_at_once() {
    let files = bad_files();
    let expected: Vec<String> = files
        .iter()
        .map(|text| render(&parse(FileId(0), text).diagnostics))
        .collect();
    assert!(
        expected.iter().any(|e| e.contains("or '='"))
            && expected.iter().any(|e| e.contains("':='")),
        "the files must exercise messages built from pest's detailed attempts:\n{}",
        expected.join("\n")
    );
    let clean = generated_model(2_000);
    std::thread::scope(|scope| {
        for worker in 0..6 {
            let (files, expected) = (&files, &expected);
            scope.spawn(move || {
                for round in 0..12 {
                    for k in 0..files.len() {
                        let i = (k + worker * 5 + round) % files.len();
                        let got = render(&parse(FileId(0), &files[i]).diagnostics);
                        assert_eq!(
                            got, expected[i],
                            "thread {worker}, round {round}: file {i} gave other messages\n{}",
                            files[i]
                        );
                    }
                }
            });
        }
        for _ in 0..2 {
            let clean = &clean;
            scope.spawn(move || {
                for _ in 0..20 {
                    let parsed = parse_with_pest_only(FileId(0), clean);
                    assert!(parsed.diagnostics.is_empty(), "{:?}", parsed.diagnostics);
                }
            });
        }
    });
}
