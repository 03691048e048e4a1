//! Parses the files named on the command line, each `GMPC_PARSE_REPEAT` times (default 1), and
//! prints the number of items and diagnostics: the driver for instruction counts of the front
//! end on real models (`valgrind --tool=callgrind --toggle-collect='gmpc_lang::parse*'
//! target/release/examples/parse_files examples/flash.gpm stdlib/*.gpm`, BENCHMARKS.md).
//! `--pest` parses with the pest path only (the grammar and its recovering driver).

use gmpc_lang::{FileId, parse, parse_with_pest_only};

fn main() {
    let mut pest_only = false;
    let mut files = Vec::new();
    for arg in std::env::args().skip(1) {
        if arg == "--pest" {
            pest_only = true;
        } else {
            files.push(arg);
        }
    }
    let repeat: usize = std::env::var("GMPC_PARSE_REPEAT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    for (k, path) in files.iter().enumerate() {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{path}: {e}");
                std::process::exit(2);
            }
        };
        for _ in 0..repeat {
            let parsed = if pest_only {
                parse_with_pest_only(FileId(k as u32), &text)
            } else {
                parse(FileId(k as u32), &text)
            };
            if repeat == 1 {
                println!(
                    "{path}: {} items, {} diagnostics",
                    parsed.ast.items.len(),
                    parsed.diagnostics.len()
                );
            }
        }
    }
}
