//! `gmpc check FILE...`: reads and parses each file and reports every diagnostic. Exit code 0
//! when no file has errors (warnings allowed), 1 when some file has errors, 2 when a file
//! cannot be read. A file that parses cleanly and declares PROCESSes is then compiled (each
//! PROCESS): resolution, flattening, units and structure diagnostics are reported too.

use crate::render::{self, Format};
use gmpc_lang::{Diagnostic, FileId, SourceMap};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `gmpc check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    /// The `.gpm` files to check.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// How to print diagnostics.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
}

/// A file read into the source map, with its parse result.
pub struct Loaded {
    /// The parse result (for a file that is not UTF-8: no items and the `E012` diagnostic).
    pub parsed: gmpc_lang::Parsed,
}

/// Reads `path` into `map` and parses it. IO errors are returned as a message for exit code 2;
/// invalid UTF-8 is a diagnostic (the file is registered with its lossy text for rendering).
pub fn load(map: &mut SourceMap, path: &Path) -> Result<Loaded, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let name = path.display().to_string();
    let next_id =
        FileId(u32::try_from(map.files().len()).map_err(|_| "too many files".to_owned())?);
    match gmpc_lang::decode(next_id, &bytes) {
        Ok(text) => {
            let parsed = gmpc_lang::parse(next_id, text);
            map.add(name, text);
            Ok(Loaded { parsed })
        }
        Err(diagnostic) => {
            let id = map.add(name, String::from_utf8_lossy(&bytes).into_owned());
            let parsed = gmpc_lang::Parsed {
                ast: gmpc_lang::ast::File {
                    items: Vec::new(),
                    span: gmpc_lang::Span::new(id, 0, 0),
                },
                diagnostics: vec![*diagnostic],
            };
            Ok(Loaded { parsed })
        }
    }
}

/// Compiles every PROCESS of the file at `path` (a file without one: resolves its USEs only)
/// and returns the compiler's diagnostics (parse
/// diagnostics excluded: they are already reported), with spans rewritten to `map`'s file ids.
fn compile_processes(
    map: &mut SourceMap,
    path: &Path,
    ast: &gmpc_lang::ast::File,
) -> Vec<Diagnostic> {
    let processes: Vec<&str> = ast
        .items
        .iter()
        .filter_map(|i| match i {
            gmpc_lang::ast::Item::Process(p) => Some(p.name.name.as_str()),
            _ => None,
        })
        .collect();
    let Ok(lib) = super::compile::load_library(path) else {
        return Vec::new();
    };
    // Without a PROCESS nothing is compiled, but a USE that names no file is still an error.
    let mut out: Vec<Diagnostic> = if processes.is_empty() {
        lib.use_diagnostics()
    } else {
        Vec::new()
    };
    for name in processes {
        let found = match gmpc_compiler::compile(&lib, Some(name)) {
            Ok(compiled) => compiled.warnings,
            Err(diagnostics) => diagnostics,
        };
        for d in found {
            if !lib.parse_diagnostics().contains(&d) && !out.contains(&d) {
                out.push(d);
            }
        }
    }
    // The library numbers its files from 0; register them in `map` by name and renumber.
    let ids: Vec<FileId> = lib
        .sources()
        .files()
        .iter()
        .map(|f| match map.files().iter().find(|m| m.name == f.name) {
            Some(m) => m.id,
            None => map.add(f.name.clone(), f.text.clone()),
        })
        .collect();
    let remap = |span: &mut gmpc_lang::Span| span.file = ids[span.file.0 as usize];
    for d in &mut out {
        remap(&mut d.primary.span);
        for l in &mut d.secondary {
            remap(&mut l.span);
        }
    }
    out
}

/// Runs `gmpc check`.
pub fn run(args: &CheckArgs) -> ExitCode {
    let mut map = SourceMap::new();
    let mut diagnostics: Vec<Diagnostic> = Vec::new();
    let mut io_failed = false;
    for path in &args.files {
        match load(&mut map, path) {
            Ok(loaded) => {
                let clean = !loaded.parsed.has_errors();
                diagnostics.extend(loaded.parsed.diagnostics);
                if clean {
                    diagnostics.extend(compile_processes(&mut map, path, &loaded.parsed.ast));
                }
            }
            Err(message) => {
                eprintln!("error: {message}");
                io_failed = true;
            }
        }
    }
    if let Err(e) = render::emit(&map, &diagnostics, args.format) {
        eprintln!("error: cannot write diagnostics: {e}");
        return ExitCode::from(2);
    }
    let errors = diagnostics.iter().filter(|d| d.is_error()).count();
    if args.format == Format::Human {
        let files = map.files().len();
        let warnings = diagnostics.len() - errors;
        eprintln!(
            "checked {}: {}, {}",
            render::plural(files, "file", "files"),
            render::plural(errors, "error", "errors"),
            render::plural(warnings, "warning", "warnings")
        );
    }
    if io_failed {
        ExitCode::from(2)
    } else if errors > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
