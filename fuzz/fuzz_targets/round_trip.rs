//! Parse → print → parse: for a file that parses without errors, the canonical printer's output
//! must parse cleanly to the same tree (modulo spans), and printing must be idempotent — the
//! promise of `gmpc_lang::print` that `gmpc compile --emit` and the formatter rely on.
#![no_main]

use gmpc_lang::{FileId, ast, decode, parse, print::print};
use libfuzzer_sys::fuzz_target;

/// The tree as JSON with every span removed (as `lang/tests/common::without_spans`).
fn without_spans(file: &ast::File) -> serde_json::Value {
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

fuzz_target!(|data: &[u8]| {
    let Ok(text) = decode(FileId(0), data) else {
        return;
    };
    let parsed = parse(FileId(0), text);
    if parsed.has_errors() {
        return;
    }
    let printed = print(&parsed.ast);
    let reparsed = parse(FileId(0), &printed);
    assert!(
        !reparsed.has_errors(),
        "printed source does not parse: {:?}\n{printed}",
        reparsed.diagnostics
    );
    assert_eq!(
        without_spans(&parsed.ast),
        without_spans(&reparsed.ast),
        "print then parse changed the tree\n{printed}"
    );
    assert_eq!(printed, print(&reparsed.ast), "printing is not idempotent");
});
