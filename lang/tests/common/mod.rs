//! Helpers shared by the lang integration tests.
#![allow(dead_code)]

pub mod generated;

use gmpc_lang::{FileId, Parsed, ast};
use std::path::{Path, PathBuf};

/// Parses bytes the way the CLI does: decode, then parse.
pub fn parse_bytes(bytes: &[u8]) -> Parsed {
    match gmpc_lang::decode(FileId(0), bytes) {
        Ok(text) => gmpc_lang::parse(FileId(0), text),
        Err(d) => Parsed {
            ast: ast::File {
                items: Vec::new(),
                span: gmpc_lang::Span::new(FileId(0), 0, 0),
            },
            diagnostics: vec![*d],
        },
    }
}

/// The tree as JSON with every span removed, for comparisons modulo spans.
pub fn without_spans(file: &ast::File) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| !k.ends_with("span"));
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(file).expect("the AST serialises");
    strip(&mut v);
    v
}

/// Asserts that printing `parsed` and parsing the result gives the same tree (modulo spans),
/// and that printing is idempotent.
pub fn assert_round_trip(parsed: &Parsed, what: &str) {
    let printed = gmpc_lang::print::print(&parsed.ast);
    let reparsed = gmpc_lang::parse(FileId(0), &printed);
    assert!(
        reparsed.diagnostics.is_empty() || parsed.ast.items.is_empty(),
        "{what}: printed source does not parse cleanly: {:?}\n{printed}",
        reparsed.diagnostics
    );
    assert_eq!(
        without_spans(&parsed.ast),
        without_spans(&reparsed.ast),
        "{what}: print then parse changed the tree\n{printed}"
    );
    assert_eq!(
        printed,
        gmpc_lang::print::print(&reparsed.ast),
        "{what}: printing is not idempotent"
    );
}

/// The `.gpm` files of a directory, sorted.
pub fn gpm_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "gpm"))
        .collect();
    files.sort();
    files
}

/// The lang crate's directory.
pub fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
