//! Bytes → `gmpc_lang::decode` → `gmpc_lang::parse`, the way `gmpc check` reads a file. Parsing
//! promises never to panic (every problem is a diagnostic); a panic, a stack overflow or an
//! out-of-memory here is a bug. Also checks that the fast path and the pest path agree on
//! whether the file has errors, since `parse` relies on the two giving one result.
#![no_main]

use gmpc_lang::{FileId, decode, parse, parse_with_pest_only};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = decode(FileId(0), data) else {
        return;
    };
    let fast = parse(FileId(0), text);
    for d in &fast.diagnostics {
        for label in std::iter::once(&d.primary).chain(&d.secondary) {
            let (start, end) = (label.span.start as usize, label.span.end as usize);
            // The renderer slices the text at spans: each must be in the file, on char bounds.
            assert!(
                start <= end && text.is_char_boundary(start) && text.is_char_boundary(end),
                "diagnostic span not a slice of the file: {d:?}"
            );
        }
    }
    let pest = parse_with_pest_only(FileId(0), text);
    assert_eq!(
        fast.has_errors(),
        pest.has_errors(),
        "fast and pest paths disagree"
    );
});
