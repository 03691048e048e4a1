//! The compiler corpus: `corpus/valid/*.gpm` compile with no diagnostic at all;
//! `corpus/invalid/*.gpm` report exactly the diagnostics annotated inline — `# error: CODE text`
//! (or `# warning: …`) on the line above the line the diagnostic points at, `text` being a
//! substring of the message or hint — and nothing else (the format of `lang/tests/corpus.rs`).

use gmpc_compiler::{Library, compile};
use gmpc_lang::{Diagnostic, LineIndex};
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

#[derive(Debug)]
struct Expected {
    line: u32,
    severity: &'static str,
    code: String,
    text: String,
}

fn is_annotation(line: &str) -> bool {
    let t = line.trim_start();
    t.starts_with("# error:") || t.starts_with("# warning:")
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
                let mut target = i + 1;
                while lines.get(target).is_some_and(|l| is_annotation(l)) {
                    target += 1;
                }
                out.push(Expected {
                    line: (target + 1) as u32,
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
        let index = LineIndex::new(&text);
        let mut expected = expectations(&text);
        assert!(!expected.is_empty(), "{}: no annotations", path.display());
        let mut unexpected = Vec::new();
        for d in &diags {
            let (line, _) = index.line_col(&text, d.primary.span.start);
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
                "{}:\n  missing: {expected:?}\n  unexpected: {unexpected:?}",
                path.display()
            ));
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
