//! [`Library`]: the parsed files of one compilation — the user's file and every file it `USE`s.
//!
//! Why here and not in the CLI: resolution needs one place that owns every syntax tree and knows
//! which file a `USE "lib.gpm"` refers to. The library does no IO (the architecture keeps IO in
//! the `gmpc` binary): the caller adds file texts, asks [`Library::missing_uses`] which imported
//! files it still has to load, and adds those too. The standard library (`stdlib/`) is embedded
//! here ([`STDLIB`], `include_str!`): adding a file that `USE`s `"stdlib/…"` adds those texts too.

use gmpc_lang::ast::{self, Item};
use gmpc_lang::{Code, Diagnostic, FileId, SourceMap, Span};

/// The standard model library (`stdlib/*.gpm`), embedded in the binary: a `USE "stdlib/…"`
/// resolves to these texts wherever the importing file is, without reading the disk.
pub const STDLIB: &[(&str, &str)] = &[
    ("stdlib/types.gpm", include_str!("../../stdlib/types.gpm")),
    ("stdlib/thermo.gpm", include_str!("../../stdlib/thermo.gpm")),
    ("stdlib/units.gpm", include_str!("../../stdlib/units.gpm")),
    (
        "stdlib/control.gpm",
        include_str!("../../stdlib/control.gpm"),
    ),
    ("stdlib/cstr.gpm", include_str!("../../stdlib/cstr.gpm")),
];

/// The embedded stdlib file a `USE` path names (`stdlib/x.gpm`, also as `./stdlib/x.gpm`).
pub fn stdlib_file(path: &str) -> Option<&'static (&'static str, &'static str)> {
    let wanted = path.trim_start_matches("./");
    STDLIB.iter().find(|(name, _)| *name == wanted)
}

/// The hint of an `E100` for `path`: a `stdlib/…` path (or the bare name of a stdlib file)
/// gets the closest embedded stdlib names, since those are not read from the disk; any other
/// path is looked for next to the importing file.
fn use_hint(path: &str) -> String {
    let wanted = path.trim_start_matches("./");
    let names = || STDLIB.iter().map(|(name, _)| *name);
    let listed = || names().collect::<Vec<_>>().join(", ");
    if let Some(name) = wanted.strip_prefix("stdlib/") {
        let short = names().map(|n| n.trim_start_matches("stdlib/"));
        return match crate::resolve::did_you_mean(name, short) {
            Some(best) => format!(
                "did you mean `stdlib/{best}`? The standard library is built in: {}",
                listed()
            ),
            None => format!("the standard library is built in and has {}", listed()),
        };
    }
    match names().find(|n| n.strip_prefix("stdlib/") == Some(wanted)) {
        Some(name) => format!(
            "USE paths are relative to the importing file; the built-in standard library file is \
             `{name}`"
        ),
        None => "USE paths are relative to the importing file".into(),
    }
}

/// A `USE` names a file that was not added to the library.
pub const UNKNOWN_USE: Code = Code("E100");

/// The parsed files of one compilation.
#[derive(Debug, Default)]
pub struct Library {
    sources: SourceMap,
    files: Vec<ast::File>,
    parse_diagnostics: Vec<Diagnostic>,
}

impl Library {
    /// An empty library.
    pub fn new() -> Library {
        Library::default()
    }

    /// A library of one file (the common case: `gmpc check model.gpm` without `USE`).
    pub fn single(name: impl Into<String>, text: impl Into<String>) -> Library {
        let mut lib = Library::new();
        lib.add(name, text);
        lib
    }

    /// Parses `text` as file `name` and adds it. Parse diagnostics are kept
    /// ([`Library::parse_diagnostics`]).
    pub fn add(&mut self, name: impl Into<String>, text: impl Into<String>) -> FileId {
        let id = self.sources.add(name, text);
        let parsed = gmpc_lang::parse(id, &self.sources.get(id).text);
        self.parse_diagnostics.extend(parsed.diagnostics);
        let embedded: Vec<&'static (&'static str, &'static str)> = parsed
            .ast
            .items
            .iter()
            .filter_map(|item| match item {
                Item::Use(u) => stdlib_file(&u.path.value),
                _ => None,
            })
            .collect();
        self.files.push(parsed.ast);
        for (name, text) in embedded {
            if self.find_file(name).is_none() {
                self.add(*name, *text);
            }
        }
        id
    }

    /// The source texts (for rendering diagnostics).
    pub fn sources(&self) -> &SourceMap {
        &self.sources
    }

    /// The syntax trees, in the order the files were added.
    pub fn files(&self) -> &[ast::File] {
        &self.files
    }

    /// Diagnostics of the parser, for all files.
    pub fn parse_diagnostics(&self) -> &[Diagnostic] {
        &self.parse_diagnostics
    }

    /// `USE` paths (as written) that name no file of the library yet, with the importing file.
    /// A `USE "x.gpm"` matches a file whose name is `x.gpm` or ends in `/x.gpm`.
    pub fn missing_uses(&self) -> Vec<(FileId, String)> {
        let mut missing = Vec::new();
        for (file, u) in self.uses() {
            if self.find_file(&u.path.value).is_none()
                && !missing.iter().any(|(_, p)| p == &u.path.value)
            {
                missing.push((file, u.path.value.clone()));
            }
        }
        missing
    }

    /// `E100` for every `USE` that names no file of the library.
    pub fn use_diagnostics(&self) -> Vec<Diagnostic> {
        self.uses()
            .filter(|(_, u)| self.find_file(&u.path.value).is_none())
            .map(|(_, u)| {
                Diagnostic::error(UNKNOWN_USE, u.path.span, "imported file not found")
                    .with_label(format!("no file `{}` was loaded", u.path.value))
                    .with_hint(use_hint(&u.path.value))
            })
            .collect()
    }

    fn uses(&self) -> impl Iterator<Item = (FileId, &ast::Use)> {
        self.files.iter().enumerate().flat_map(|(i, f)| {
            f.items.iter().filter_map(move |item| match item {
                Item::Use(u) => Some((FileId(i as u32), u)),
                _ => None,
            })
        })
    }

    fn find_file(&self, path: &str) -> Option<FileId> {
        let wanted = path.trim_start_matches("./");
        self.sources
            .files()
            .iter()
            .find(|f| f.name == wanted || f.name.ends_with(&format!("/{wanted}")))
            .map(|f| f.id)
    }

    /// All items of all files, with the file they come from, in file order.
    pub fn items(&self) -> impl Iterator<Item = &Item> {
        self.files.iter().flat_map(|f| f.items.iter())
    }

    /// Where a diagnostic about the whole library points: the first item of the first file
    /// (or its start when it has none).
    pub fn origin(&self) -> Span {
        self.files
            .first()
            .and_then(|f| f.items.iter().find(|i| !matches!(i, Item::Use(_))))
            .map_or(Span::new(FileId(0), 0, 0), |i| {
                let s = i.span();
                Span::new(s.file, s.start as usize, s.start as usize)
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stdlib_use_adds_the_embedded_file_and_its_own_uses_once() {
        let lib = Library::single("anywhere/flow.gpm", "USE \"stdlib/units.gpm\" ;\n");
        let names: Vec<&str> = lib
            .sources()
            .files()
            .iter()
            .map(|f| f.name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "anywhere/flow.gpm",
                "stdlib/units.gpm",
                "stdlib/types.gpm",
                "stdlib/thermo.gpm"
            ]
        );
        assert!(lib.missing_uses().is_empty());
        assert!(lib.parse_diagnostics().is_empty());
        assert!(lib.use_diagnostics().is_empty());
    }

    /// The hint of the single E100 of a file that USEs `path`.
    fn hint_of(path: &str) -> String {
        let lib = Library::single("dir/main.gpm", format!("USE \"{path}\" ;\n"));
        let d = lib.use_diagnostics();
        assert_eq!(d.len(), 1, "{d:?}");
        d[0].hint.clone().unwrap()
    }

    #[test]
    fn an_unknown_stdlib_use_suggests_the_closest_embedded_files() {
        let all = "stdlib/types.gpm, stdlib/thermo.gpm, stdlib/units.gpm, stdlib/control.gpm, \
                   stdlib/cstr.gpm";
        assert_eq!(
            hint_of("stdlib/contrl.gpm"),
            format!("did you mean `stdlib/control.gpm`? The standard library is built in: {all}")
        );
        assert!(hint_of("./stdlib/unit.gpm").starts_with("did you mean `stdlib/units.gpm`?"));
        assert_eq!(
            hint_of("stdlib/valves.gpm"),
            format!("the standard library is built in and has {all}")
        );
        assert!(
            hint_of("control.gpm")
                .ends_with("the built-in standard library file is `stdlib/control.gpm`")
        );
        assert_eq!(
            hint_of("mine/valves.gpm"),
            "USE paths are relative to the importing file"
        );
    }

    #[test]
    fn every_embedded_stdlib_file_parses_and_resolves_its_uses() {
        for (name, _) in STDLIB {
            let lib = Library::single("main.gpm", format!("USE \"{name}\" ;\n"));
            assert!(lib.parse_diagnostics().is_empty(), "{name}");
            assert!(lib.use_diagnostics().is_empty(), "{name}");
        }
        assert!(stdlib_file("./stdlib/control.gpm").is_some());
        assert!(stdlib_file("stdlib/nothing.gpm").is_none());
    }
}
