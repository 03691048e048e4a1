//! The table of unit symbols and SI prefixes, and "did you mean" suggestions.
//!
//! Why a table: one place lists every accepted symbol with its dimension, scale to SI, whether SI
//! prefixes apply and (for °C, °F) its affine offset; the parser and the suggestion search both use
//! it. Exact symbols win over prefix splits, so `min` is minutes, `cd` candela, `Pa` pascal and `d`
//! a day, while `mm`, `kmol`, `dm` and `hPa` are prefixed.

use super::dimension::Dimension;

/// One unit symbol.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Symbol {
    pub name: &'static str,
    pub dimension: Dimension,
    /// SI value of one unit.
    pub scale: f64,
    /// Affine offset added after scaling (°C, °F); zero for ordinary units.
    pub offset: f64,
    pub prefixable: bool,
}

const fn sym(name: &'static str, exps: [i16; 7], scale: f64, prefixable: bool) -> Symbol {
    Symbol {
        name,
        dimension: Dimension::from_integers(exps),
        scale,
        offset: 0.0,
        prefixable,
    }
}

const fn affine(name: &'static str, scale: f64, offset: f64) -> Symbol {
    Symbol {
        name,
        dimension: Dimension::TEMPERATURE,
        scale,
        offset,
        prefixable: false,
    }
}

const PA: [i16; 7] = [-1, 1, -2, 0, 0, 0, 0];
const J: [i16; 7] = [2, 1, -2, 0, 0, 0, 0];
const ONE: [i16; 7] = [0; 7];

/// All symbols (exponent order m, kg, s, A, K, mol, cd).
pub(crate) const SYMBOLS: &[Symbol] = &[
    sym("m", [1, 0, 0, 0, 0, 0, 0], 1.0, true),
    sym("g", [0, 1, 0, 0, 0, 0, 0], 1e-3, true),
    sym("s", [0, 0, 1, 0, 0, 0, 0], 1.0, true),
    sym("A", [0, 0, 0, 1, 0, 0, 0], 1.0, true),
    sym("K", [0, 0, 0, 0, 1, 0, 0], 1.0, true),
    sym("mol", [0, 0, 0, 0, 0, 1, 0], 1.0, true),
    sym("cd", [0, 0, 0, 0, 0, 0, 1], 1.0, true),
    sym("Hz", [0, 0, -1, 0, 0, 0, 0], 1.0, true),
    sym("N", [1, 1, -2, 0, 0, 0, 0], 1.0, true),
    sym("Pa", PA, 1.0, true),
    sym("J", J, 1.0, true),
    sym("W", [2, 1, -3, 0, 0, 0, 0], 1.0, true),
    sym("C", [0, 0, 1, 1, 0, 0, 0], 1.0, true),
    sym("V", [2, 1, -3, -1, 0, 0, 0], 1.0, true),
    sym("ohm", [2, 1, -3, -2, 0, 0, 0], 1.0, true),
    sym("Ω", [2, 1, -3, -2, 0, 0, 0], 1.0, true),
    sym("S", [-2, -1, 3, 2, 0, 0, 0], 1.0, true),
    sym("L", [3, 0, 0, 0, 0, 0, 0], 1e-3, true),
    sym("l", [3, 0, 0, 0, 0, 0, 0], 1e-3, true),
    sym("t", [0, 1, 0, 0, 0, 0, 0], 1e3, true),
    sym("bar", PA, 1e5, true),
    sym("atm", PA, 101_325.0, false),
    sym("mmHg", PA, 133.322_387_415, false),
    sym("psi", PA, 6_894.757_293_168, false),
    sym("cal", J, 4.184, true),
    sym("min", [0, 0, 1, 0, 0, 0, 0], 60.0, false),
    sym("h", [0, 0, 1, 0, 0, 0, 0], 3_600.0, false),
    sym("hr", [0, 0, 1, 0, 0, 0, 0], 3_600.0, false),
    sym("d", [0, 0, 1, 0, 0, 0, 0], 86_400.0, false),
    sym("day", [0, 0, 1, 0, 0, 0, 0], 86_400.0, false),
    sym("rad", ONE, 1.0, true),
    sym("sr", ONE, 1.0, false),
    sym("%", ONE, 1e-2, false),
    sym("ppm", ONE, 1e-6, false),
    affine("degC", 1.0, 273.15),
    affine("°C", 1.0, 273.15),
    affine("degF", 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0),
    affine("°F", 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0),
];

/// SI prefixes; `da` first so it wins over `d`.
pub(crate) const PREFIXES: &[(&str, f64)] = &[
    ("da", 1e1),
    ("Y", 1e24),
    ("Z", 1e21),
    ("E", 1e18),
    ("P", 1e15),
    ("T", 1e12),
    ("G", 1e9),
    ("M", 1e6),
    ("k", 1e3),
    ("h", 1e2),
    ("d", 1e-1),
    ("c", 1e-2),
    ("m", 1e-3),
    ("µ", 1e-6),
    ("μ", 1e-6),
    ("u", 1e-6),
    ("n", 1e-9),
    ("p", 1e-12),
    ("f", 1e-15),
    ("a", 1e-18),
];

/// Resolves a symbol, exact names first, then prefix + prefixable symbol.
/// Returns the symbol and the prefix factor.
pub(crate) fn lookup(name: &str) -> Option<(Symbol, f64)> {
    if let Some(s) = SYMBOLS.iter().find(|s| s.name == name) {
        return Some((*s, 1.0));
    }
    PREFIXES.iter().find_map(|&(prefix, factor)| {
        let rest = name.strip_prefix(prefix)?;
        SYMBOLS
            .iter()
            .find(|s| s.prefixable && s.name == rest)
            .map(|s| (*s, factor))
    })
}

/// The closest known spelling to `name`, if it is close enough to be a plausible typo.
pub(crate) fn suggest(name: &str) -> Option<String> {
    const COMMON_PREFIXES: [&str; 6] = ["k", "M", "m", "c", "u", "G"];
    let mut candidates: Vec<String> = SYMBOLS.iter().map(|s| s.name.to_string()).collect();
    for s in SYMBOLS.iter().filter(|s| s.prefixable) {
        for p in COMMON_PREFIXES {
            candidates.push(format!("{p}{}", s.name));
        }
    }
    if let Some(c) = candidates
        .iter()
        .find(|c| c.to_lowercase() == name.to_lowercase())
    {
        return Some(c.clone());
    }
    let limit = if name.chars().count() <= 3 { 1 } else { 2 };
    candidates
        .iter()
        .map(|c| (edit_distance(name, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c.clone())
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_symbols_beat_prefix_splits() {
        assert_eq!(lookup("min").unwrap().0.name, "min");
        assert_eq!(lookup("cd").unwrap().0.name, "cd");
        assert_eq!(lookup("Pa").unwrap().0.name, "Pa");
        assert_eq!(lookup("d").unwrap().0.name, "d");
        let (s, f) = lookup("dm").unwrap();
        assert_eq!((s.name, f), ("m", 1e-1));
        let (s, f) = lookup("dam").unwrap();
        assert_eq!((s.name, f), ("m", 1e1));
        let (s, f) = lookup("hPa").unwrap();
        assert_eq!((s.name, f), ("Pa", 1e2));
        assert!(lookup("kmin").is_none(), "minutes take no prefix");
        assert!(lookup("kdegC").is_none());
    }

    #[test]
    fn suggestions() {
        assert_eq!(suggest("Kmol").as_deref(), Some("kmol"));
        assert_eq!(suggest("mols").as_deref(), Some("mol"));
        assert_eq!(suggest("kelvinx"), None);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }
}
