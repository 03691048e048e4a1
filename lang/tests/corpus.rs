//! The data-driven corpus: every construct of the grammar parses cleanly and round-trips
//! through the printer (`corpus/valid/`, and the examples); every diagnostic kind appears
//! exactly where the inline `# error: CODE [text]` annotations (on the line above) say, and
//! nowhere else (`corpus/invalid/`).

mod annotations;
mod common;

use common::{assert_round_trip, crate_dir, gpm_files, parse_bytes};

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

#[test]
fn invalid_corpus_reports_exactly_the_annotated_diagnostics() {
    let files = gpm_files(&crate_dir().join("tests/corpus/invalid"));
    assert!(files.len() >= 14, "the invalid corpus is missing");
    let mut failures = Vec::new();
    for path in files {
        let bytes = std::fs::read(&path).expect("read corpus file");
        let lossy = String::from_utf8_lossy(&bytes);
        if let Err(e) = annotations::check(&lossy, &parse_bytes(&bytes).diagnostics) {
            failures.push(format!("{}:\n  {e}", path.display()));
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
