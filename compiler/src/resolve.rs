//! Resolution of top-level names: `TYPE`s, `PORT_TYPE`s, `MODEL`s and `PROCESS`es of every file
//! of a [`Library`], `EXTENDS` chains (single inheritance, cycles diagnosed), duplicate names, and
//! the did-you-mean helper every "unknown name" diagnostic uses.
//!
//! Why separate from flattening: these checks are about declarations, not instances, so they run
//! once per model however many times it is instantiated, and their errors (`E101`–`E105`) point at
//! the declaration.

use crate::library::Library;
use gmpc_lang::ast::{Item, Model, PortType, Process, TypeDef};
use gmpc_lang::{Code, Diagnostic, Span};
use indexmap::IndexMap;

/// Diagnostic codes of resolution.
pub mod codes {
    use gmpc_lang::Code;
    /// A name that is not declared (variable, parameter, unit, port, type, model, …).
    pub const UNDEFINED_NAME: Code = Code("E101");
    /// A name declared twice in the same scope (also a clash with an inherited name).
    pub const DUPLICATE: Code = Code("E102");
    /// `EXTENDS` chains that return to their start, or run deeper than
    /// [`MAX_EXTENDS_DEPTH`](super::MAX_EXTENDS_DEPTH) models.
    pub const CYCLIC_EXTENDS: Code = Code("E103");
    /// No PROCESS to compile, or the requested one does not exist.
    pub const NO_PROCESS: Code = Code("E104");
    /// A name used as the wrong kind of thing (a model where a type is expected, …).
    pub const WRONG_KIND: Code = Code("E105");
}

/// The most models one `EXTENDS` chain may hold (the model and its bases). Real chains are a few
/// models deep; without a bound a generated chain of 10 000 took minutes, every model's chain
/// being walked and checked for cycles (cubic in the depth).
pub const MAX_EXTENDS_DEPTH: usize = 64;

/// The declarations of all files, by name.
#[derive(Debug, Default)]
pub struct Declarations<'a> {
    /// Variable types.
    pub types: IndexMap<&'a str, &'a TypeDef>,
    /// Port types.
    pub port_types: IndexMap<&'a str, &'a PortType>,
    /// Models.
    pub models: IndexMap<&'a str, &'a Model>,
    /// Processes.
    pub processes: IndexMap<&'a str, &'a Process>,
}

impl<'a> Declarations<'a> {
    /// Collects every top-level declaration; duplicates (in any file) are `E102`.
    pub fn collect(library: &'a Library, diags: &mut Vec<Diagnostic>) -> Declarations<'a> {
        let mut decls = Declarations::default();
        let mut seen: IndexMap<&'a str, Span> = IndexMap::new();
        let mut declare = |name: &'a str, span: Span, diags: &mut Vec<Diagnostic>| -> bool {
            if let Some(first) = seen.get(name) {
                diags.push(
                    Diagnostic::error(
                        codes::DUPLICATE,
                        span,
                        format!("`{name}` is declared twice"),
                    )
                    .with_label("second declaration")
                    .with_secondary(*first, "first declared here"),
                );
                false
            } else {
                seen.insert(name, span);
                true
            }
        };
        for item in library.items() {
            match item {
                Item::Use(_) => {}
                Item::Types(block) => {
                    for t in &block.types {
                        if declare(&t.name.name, t.name.span, diags) {
                            decls.types.insert(&t.name.name, t);
                        }
                    }
                }
                Item::PortType(p) => {
                    if declare(&p.name.name, p.name.span, diags) {
                        decls.port_types.insert(&p.name.name, p);
                    }
                }
                Item::Model(m) => {
                    if declare(&m.name.name, m.name.span, diags) {
                        decls.models.insert(&m.name.name, m);
                    }
                }
                Item::Process(p) => {
                    if declare(&p.name.name, p.name.span, diags) {
                        decls.processes.insert(&p.name.name, p);
                    }
                }
            }
        }
        decls
    }

    /// The `EXTENDS` chain of `model`, base first, ending with `model` itself. A cycle or an
    /// unknown base is diagnosed (once per model) and the chain stops there.
    pub fn chain(&self, model: &'a Model, diags: &mut Vec<Diagnostic>) -> Vec<&'a Model> {
        let mut chain = vec![model];
        let mut current = model;
        while let Some(base) = &current.extends {
            if chain.len() == MAX_EXTENDS_DEPTH {
                too_deep(model, base.span, diags);
                break;
            }
            match self.models.get(base.name.as_str()) {
                Some(&b) if chain.iter().any(|m| std::ptr::eq(*m, b)) => {
                    let names: Vec<&str> = chain.iter().map(|m| m.name.name.as_str()).collect();
                    diags.push(
                        Diagnostic::error(
                            codes::CYCLIC_EXTENDS,
                            model.extends.as_ref().map_or(base.span, |b| b.span),
                            format!("cyclic EXTENDS: {} -> {}", names.join(" -> "), base.name),
                        )
                        .with_label("this base leads back to the model")
                        .with_secondary(base.span, "the cycle closes here")
                        .with_hint("EXTENDS is single inheritance and must form a chain"),
                    );
                    break;
                }
                Some(&b) => {
                    chain.push(b);
                    current = b;
                }
                None => {
                    diags.push(undefined(
                        "model",
                        &base.name,
                        base.span,
                        self.models.keys().copied(),
                    ));
                    break;
                }
            }
        }
        chain.reverse();
        chain
    }
}

/// The `E103` of an EXTENDS chain cut at [`MAX_EXTENDS_DEPTH`] models, at the base `at` where
/// it was cut; once per compilation (every model above the cut would repeat it).
fn too_deep(model: &Model, at: Span, diags: &mut Vec<Diagnostic>) {
    let message = format!("EXTENDS chain deeper than {MAX_EXTENDS_DEPTH} models");
    if diags.iter().any(|d| d.message == message) {
        return;
    }
    diags.push(
        Diagnostic::error(codes::CYCLIC_EXTENDS, at, message)
            .with_label(format!(
                "the chain of `{}` reaches its {MAX_EXTENDS_DEPTH}th base here",
                model.name.name
            ))
            .with_hint("EXTENDS chains are a few models deep: use UNITs for composition"),
    );
}

/// An `E101` "undefined name" diagnostic with a did-you-mean hint from `candidates`. `what` is
/// the kind looked for (`model`, `PORT_TYPE`, …); `name` alone, for a name in an expression,
/// which may be any member or loop index.
pub fn undefined<'c>(
    what: &str,
    name: &str,
    span: Span,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Diagnostic {
    let label = if what == "name" {
        "not a variable, parameter, port, unit or loop index declared here".to_string()
    } else {
        format!("no {what} `{name}` is declared")
    };
    let d = Diagnostic::error(
        codes::UNDEFINED_NAME,
        span,
        format!("undefined {what} `{name}`"),
    )
    .with_label(label);
    with_did_you_mean(d, name, candidates)
}

/// An `E101` for a member path: `owner` (a unit or port, as written) has no member `name`.
pub fn undefined_member<'c>(
    owner: &str,
    name: &str,
    span: Span,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Diagnostic {
    let d = Diagnostic::error(
        codes::UNDEFINED_NAME,
        span,
        format!("`{owner}` has no member `{name}`"),
    )
    .with_label(format!("not declared in `{owner}`"));
    with_did_you_mean(d, name, candidates)
}

fn with_did_you_mean<'c>(
    d: Diagnostic,
    name: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Diagnostic {
    match did_you_mean(name, candidates) {
        Some(best) => d.with_hint(format!("did you mean `{best}`?")),
        None => d,
    }
}

/// A diagnostic with `code` at `span`.
pub fn error(code: Code, span: Span, message: impl Into<String>) -> Diagnostic {
    Diagnostic::error(code, span, message)
}

/// The candidate closest to `name` by edit distance (case-insensitive), if close enough: at most
/// one edit for short names, a third of the length for longer ones. A one-letter name is one
/// edit from every other short name, so an edit is only suggested when a single candidate is
/// that close (`N` with only a model `M`; not `W` among `A`, `h` and `kw`).
pub fn did_you_mean<'c>(
    name: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Option<String> {
    let limit = (name.chars().count() / 3).max(1);
    let lower = name.to_lowercase();
    let close: Vec<(usize, &str)> = candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (edit_distance(&lower, &c.to_lowercase()), c))
        .filter(|(d, _)| *d <= limit)
        .collect();
    let &(best, choice) = close.iter().min_by_key(|(d, c)| (*d, c.len()))?;
    let ties = close.iter().filter(|(d, _)| *d == best).count();
    if name.chars().count() == 1 && best > 0 && ties > 1 {
        return None;
    }
    Some(choice.to_string())
}

/// Levenshtein distance in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_insertions_deletions_substitutions() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("Tf", "Tf"), 0);
    }

    #[test]
    fn did_you_mean_prefers_the_closest_candidate() {
        let names = ["Temperature", "Tc", "T", "Ca"];
        assert_eq!(
            did_you_mean("Temprature", names),
            Some("Temperature".into())
        );
        assert_eq!(did_you_mean("Tx", names), Some("T".into()));
        assert_eq!(did_you_mean("Pressure", names), None);
    }

    #[test]
    fn a_one_letter_name_gets_an_edit_suggested_only_when_it_is_unambiguous() {
        assert_eq!(did_you_mean("W", ["A", "k", "hw", "Fout"]), None);
        assert_eq!(did_you_mean("N", ["M"]), Some("M".into()));
        assert_eq!(did_you_mean("h", ["A", "H", "k"]), Some("H".into()));
        assert_eq!(did_you_mean("hh", ["h", "A"]), Some("h".into()));
    }
}
