//! The compiler corpus: `corpus/valid/*.gpm` compile with no diagnostic at all;
//! `corpus/invalid/*.gpm` report exactly the diagnostics annotated inline — `# error: CODE text`
//! (or `# warning: …`) on the line above the line the diagnostic points at, `text` being a
//! substring of the message or hint — and nothing else (the format of `lang/tests/corpus.rs`).

#[path = "../../lang/tests/annotations/mod.rs"]
mod annotations;

use gmpc_compiler::{Library, compile};
use gmpc_lang::Diagnostic;
use std::path::{Path, PathBuf};

fn gpm_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "gpm"))
        .collect();
    files.sort();
    files
}

fn corpus(kind: &str) -> Vec<PathBuf> {
    gpm_files(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/corpus")
            .join(kind),
    )
}

fn diagnostics(path: &Path) -> (String, Vec<Diagnostic>) {
    let text = std::fs::read_to_string(path).expect("read corpus file");
    let lib = Library::single(path.display().to_string(), text.clone());
    let diags = match compile(&lib, None) {
        Ok(c) => c.warnings,
        Err(d) => d,
    };
    (text, diags)
}

#[test]
fn valid_corpus_compiles_without_diagnostics() {
    let files = corpus("valid");
    assert!(files.len() >= 3, "the valid corpus is missing");
    for path in files {
        let (_, diags) = diagnostics(&path);
        assert!(diags.is_empty(), "{}: {diags:#?}", path.display());
    }
}

#[test]
fn invalid_corpus_reports_exactly_the_annotated_diagnostics() {
    let files = corpus("invalid");
    assert!(files.len() >= 15, "the invalid corpus is missing");
    let mut failures = Vec::new();
    for path in files {
        let (text, diags) = diagnostics(&path);
        if let Err(e) = annotations::check(&text, &diags) {
            failures.push(format!("{}:\n  {e}", path.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_compiler_code_is_exercised_by_the_invalid_corpus() {
    let mut all = String::new();
    for path in corpus("invalid") {
        all.push_str(&std::fs::read_to_string(path).expect("read"));
    }
    let codes = gmpc_compiler::flatten::codes::ALL
        .iter()
        .chain(gmpc_compiler::dae::codes::ALL);
    let missing: Vec<&str> = codes
        .map(|(c, _)| c.as_str())
        .filter(|c| !all.contains(&format!(": {c}")))
        .collect();
    assert!(missing.is_empty(), "no corpus file annotates {missing:?}");
}
