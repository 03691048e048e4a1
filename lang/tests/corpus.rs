//! The data-driven corpus: every construct of the grammar parses cleanly and round-trips
//! through the printer (`corpus/valid/`, and the examples); every diagnostic kind appears
//! exactly where the inline `# error: CODE [text]` annotations (on the line above) say, and
//! nowhere else (`corpus/invalid/`).

mod common;

use common::{assert_round_trip, crate_dir, gpm_files, parse_bytes};
use gmpc_lang::LineIndex;

#[test]
fn valid_corpus_parses_without_diagnostics_and_round_trips() {
    let files = gpm_files(&crate_dir().join("tests/corpus/valid"));
    assert!(files.len() >= 5, "the valid corpus is missing");
    for path in files {
        let bytes = std::fs::read(&path).expect("read corpus file");
        let parsed = parse_bytes(&bytes);
        assert!(
            parsed.diagnostics.is_empty(),
            "{}: {:#?}",
            path.display(),
            parsed.diagnostics
        );
        assert!(!parsed.ast.items.is_empty(), "{}: no items", path.display());
        assert_round_trip(&parsed, &path.display().to_string());
    }
}

#[test]
fn examples_parse_without_diagnostics_and_round_trip() {
    let files = gpm_files(&crate_dir().join("../examples"));
    assert!(files.len() >= 2, "the examples are missing");
    for path in files {
        let bytes = std::fs::read(&path).expect("read example");
        let parsed = parse_bytes(&bytes);
        assert!(
            parsed.diagnostics.is_empty(),
            "{}: {:#?}",
            path.display(),
            parsed.diagnostics
        );
        assert_round_trip(&parsed, &path.display().to_string());
    }
}

/// One expected diagnostic: `# error: E002 text` (or `# warning: …`) on the line above the
/// line the diagnostic points at.
#[derive(Debug)]
struct Expected {
    line: u32,
    severity: &'static str,
    code: String,
    text: String,
}

fn expectations(text: &str) -> Vec<Expected> {
    let lines: Vec<&str> = text.split('\n').collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        for severity in ["error", "warning"] {
            if let Some(rest) = trimmed.strip_prefix(&format!("# {severity}:")) {
                let rest = rest.trim();
                let (code, text) = rest.split_once(' ').unwrap_or((rest, ""));
                // The target is the next line that is not itself an annotation.
                let mut target = i + 1;
                while lines.get(target).is_some_and(|l| {
                    let t = l.trim_start();
                    t.starts_with("# error:") || t.starts_with("# warning:")
                }) {
                    target += 1;
                }
                out.push(Expected {
                    line: u32::try_from(target + 1).expect("small file"),
                    severity,
                    code: code.to_owned(),
                    text: text.trim().to_owned(),
                });
            }
        }
    }
    out
}

#[test]
fn invalid_corpus_reports_exactly_the_annotated_diagnostics() {
    let files = gpm_files(&crate_dir().join("tests/corpus/invalid"));
    assert!(files.len() >= 14, "the invalid corpus is missing");
    let mut failures = Vec::new();
    for path in files {
        let bytes = std::fs::read(&path).expect("read corpus file");
        let lossy = String::from_utf8_lossy(&bytes);
        let index = LineIndex::new(&lossy);
        let parsed = parse_bytes(&bytes);
        let mut expected = expectations(&lossy);
        assert!(!expected.is_empty(), "{}: no annotations", path.display());
        let mut unexpected = Vec::new();
        for d in &parsed.diagnostics {
            let (line, _) = index.line_col(&lossy, d.primary.span.start);
            let severity = if d.is_error() { "error" } else { "warning" };
            let full = format!("{} {}", d.message, d.hint.as_deref().unwrap_or(""));
            let found = expected.iter().position(|e| {
                e.line == line
                    && e.code == d.code.as_str()
                    && e.severity == severity
                    && full.contains(&e.text)
            });
            match found {
                Some(i) => {
                    expected.remove(i);
                }
                None => unexpected.push(format!("line {line}: {} {}", d.code, full)),
            }
        }
        if !expected.is_empty() || !unexpected.is_empty() {
            failures.push(format!(
                "{}:\n  missing: {:?}\n  unexpected: {:?}",
                path.display(),
                expected,
                unexpected
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_parse_code_is_exercised_by_the_invalid_corpus() {
    let dir = crate_dir().join("tests/corpus/invalid");
    let mut all = String::new();
    for path in gpm_files(&dir) {
        all.push_str(&String::from_utf8_lossy(
            &std::fs::read(path).expect("read"),
        ));
    }
    for (code, _) in gmpc_lang::diagnostic::codes::ALL {
        // E014 (a file over 4 GiB) cannot live in a corpus; E016 (more than 200 diagnostics)
        // is tested in robustness.rs.
        if matches!(code.as_str(), "E014" | "E016") {
            continue;
        }
        assert!(
            all.contains(&format!(": {code}")),
            "no corpus file annotates {code}"
        );
    }
}
