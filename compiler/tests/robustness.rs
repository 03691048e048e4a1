//! Bad input never panics: every example and valid corpus file, mutated by deleting, truncating
//! and duplicating pieces at many deterministic positions, compiles to a result or to
//! diagnostics, never to a panic; and every diagnostic points inside its file.

use gmpc_compiler::{Library, compile};
use std::path::Path;

fn sources() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for dir in [root.join("../examples"), root.join("tests/corpus/valid")] {
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .expect("directory")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == "gpm"))
            .collect();
        files.sort();
        for f in files {
            out.push((
                f.display().to_string(),
                std::fs::read_to_string(&f).expect("read"),
            ));
        }
    }
    out
}

/// Deterministic mutations: delete a slice, truncate, duplicate a slice.
fn mutations(text: &str) -> Vec<String> {
    let bytes = text.as_bytes();
    let n = bytes.len();
    let mut out = Vec::new();
    let boundary = |mut i: usize| {
        while i < n && !text.is_char_boundary(i) {
            i += 1;
        }
        i
    };
    for k in 0..60 {
        let at = boundary(k * n / 60);
        let len = 1 + (k * 7) % 23;
        let end = boundary((at + len).min(n));
        out.push(format!("{}{}", &text[..at], &text[end..]));
        out.push(text[..at].to_string());
        out.push(format!("{}{}", &text[..end], &text[at..]));
    }
    out
}

#[test]
fn mutated_sources_give_diagnostics_not_panics() {
    for (name, text) in sources() {
        for (k, mutated) in mutations(&text).into_iter().enumerate() {
            let result = std::panic::catch_unwind(|| {
                let lib = Library::single("mutated.gpm", mutated.clone());
                let diags = match compile(&lib, None) {
                    Ok(c) => c.warnings,
                    Err(d) => d,
                };
                for d in &diags {
                    assert!(
                        (d.primary.span.end as usize) <= mutated.len(),
                        "span out of the file: {d:?}"
                    );
                }
            });
            assert!(result.is_ok(), "{name}, mutation {k} panicked:\n{mutated}");
        }
    }
}

#[test]
fn self_referencing_set_is_a_diagnostic() {
    let text = r#"
TYPE
  Num = 1.0 : -1E9 : 1E9
END
MODEL M
  PARAMETER k, k2 AS REAL DEFAULT 1
  VARIABLE x AS Num
  EQUATION x = k ;
END
MODEL Top
  UNIT a AS M
  SET a.k := a.k2 ;
END
PROCESS P
  UNIT t AS Top
END
"#;
    let lib = Library::single("self.gpm", text);
    let errors = compile(&lib, None).expect_err("a SET cannot read the unit it sets");
    assert_eq!(errors[0].code.as_str(), "E109", "{errors:#?}");
}
