//! Deterministic C literals: doubles in Rust's shortest round-trip `{:e}` form (so the C value
//! is bit-identical), infinities as `HUGE_VAL`, and `static const` arrays wrapped at a fixed
//! width. C forbids zero-length arrays, so an empty array gets one unused zero entry.

use std::fmt::Write;

/// A C double literal that parses back to exactly `x`.
pub(super) fn double(x: f64) -> String {
    if x == f64::INFINITY {
        "HUGE_VAL".to_string()
    } else if x == f64::NEG_INFINITY {
        "(-HUGE_VAL)".to_string()
    } else {
        // `{:e}` prints the shortest digits that round-trip, e.g. `-2.5e-1`, `0e0`.
        format!("{x:e}")
    }
}

fn array<T>(out: &mut String, ctype: &str, name: &str, values: &[T], fmt: impl Fn(&T) -> String) {
    let len = values.len().max(1);
    let _ = write!(out, "static const {ctype} {name}[{len}] = {{");
    if values.is_empty() {
        out.push_str(" 0 };\n");
        return;
    }
    for (i, v) in values.iter().enumerate() {
        if i % 4 == 0 {
            out.push_str("\n    ");
        } else {
            out.push(' ');
        }
        out.push_str(&fmt(v));
        out.push(',');
    }
    out.push_str("\n};\n");
}

/// `static const double NAME[n] = { … };`.
pub(super) fn doubles(out: &mut String, name: &str, values: &[f64]) {
    array(out, "double", name, values, |&x| double(x));
}

/// `static const int NAME[n] = { … };`.
pub(super) fn ints(out: &mut String, name: &str, values: &[usize]) {
    array(out, "int", name, values, |x| x.to_string());
}

/// A string made safe for a C block comment (no `*/`, no control characters).
pub(super) fn comment_text(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect::<String>()
        .replace("*/", "* /")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_round_trip_exactly() {
        for x in [
            0.1,
            -2.5e-300,
            1.0 / 3.0,
            6.02214076e23,
            f64::MIN_POSITIVE,
            5e-324,
            -0.0,
        ] {
            let s = double(x);
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{s}");
        }
        assert_eq!(double(f64::INFINITY), "HUGE_VAL");
        assert_eq!(double(f64::NEG_INFINITY), "(-HUGE_VAL)");
    }

    #[test]
    fn empty_arrays_get_a_placeholder() {
        let mut s = String::new();
        ints(&mut s, "X", &[]);
        assert_eq!(s, "static const int X[1] = { 0 };\n");
    }

    #[test]
    fn comments_cannot_be_closed_early() {
        assert_eq!(comment_text("a*/b\n"), "a* /b ");
    }
}
