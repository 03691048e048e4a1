//! The text of one number, name or row of a results file, appended to a reused byte buffer
//! (no allocation per value).
//!
//! Numbers are the shortest decimal text that parses back to the same `f64` (Żmij, the
//! algorithm serde_json uses): `0.1`, `1e-7`, `1.2345678901234567e+20`. In CSV a whole number
//! drops its `.0` (`0`, `1`, `-0`, `43210`), as Rust's `Display` writes it, and the non-finite
//! values are spelled `NaN`, `inf`, `-inf` (what every CSV reader of the project, and Python's
//! `float()`, accepts). JSON has no non-finite numbers: they are `null`.

use std::ops::Range;

/// Append the CSV text of `v`.
pub(super) fn push_csv_number(out: &mut Vec<u8>, v: f64, digits: &mut zmij::Buffer) {
    if v.is_finite() {
        let s = digits.format_finite(v);
        let s = s.strip_suffix(".0").unwrap_or(s);
        out.extend_from_slice(s.as_bytes());
    } else if v.is_nan() {
        out.extend_from_slice(b"NaN");
    } else if v > 0.0 {
        out.extend_from_slice(b"inf");
    } else {
        out.extend_from_slice(b"-inf");
    }
}

/// Append one CSV line: `t`, then `values`, comma-separated (the one spelling of a row, for
/// the file written at the end and the one written while the run goes on).
pub(super) fn push_csv_line(
    out: &mut Vec<u8>,
    t: f64,
    values: impl IntoIterator<Item = f64>,
    digits: &mut zmij::Buffer,
) {
    push_csv_number(out, t, digits);
    for v in values {
        out.push(b',');
        push_csv_number(out, v, digits);
    }
    out.push(b'\n');
}

/// The CSV header line: `time`, then `names` (quoted where they must be).
pub(super) fn csv_header<'n>(names: impl Iterator<Item = &'n str>) -> Vec<u8> {
    let mut header = b"time".to_vec();
    for n in names {
        header.push(b',');
        push_csv_field(&mut header, n);
    }
    header.push(b'\n');
    header
}

/// Append the JSON text of `v` (`null` when it is not finite).
pub(super) fn push_json_number(out: &mut Vec<u8>, v: f64, digits: &mut zmij::Buffer) {
    if v.is_finite() {
        out.extend_from_slice(digits.format_finite(v).as_bytes());
    } else {
        out.extend_from_slice(b"null");
    }
}

/// Append `name` as one CSV field: quoted (with doubled quotes) when it holds a separator,
/// a quote or a line break.
pub(super) fn push_csv_field(out: &mut Vec<u8>, name: &str) {
    if name.contains([',', '"', '\n', '\r']) {
        out.push(b'"');
        for part in name.split_inclusive('"') {
            out.extend_from_slice(part.as_bytes());
            if part.ends_with('"') {
                out.push(b'"');
            }
        }
        out.push(b'"');
    } else {
        out.extend_from_slice(name.as_bytes());
    }
}

/// Append `s` as a JSON string literal.
pub(super) fn push_json_string(out: &mut Vec<u8>, s: &str) {
    out.push(b'"');
    for c in s.chars() {
        match c {
            '"' => out.extend_from_slice(b"\\\""),
            '\\' => out.extend_from_slice(b"\\\\"),
            '\n' => out.extend_from_slice(b"\\n"),
            '\r' => out.extend_from_slice(b"\\r"),
            '\t' => out.extend_from_slice(b"\\t"),
            c if (c as u32) < 0x20 => {
                const HEX: &[u8; 16] = b"0123456789abcdef";
                let b = c as u8;
                out.extend_from_slice(b"\\u00");
                out.push(HEX[usize::from(b >> 4)]);
                out.push(HEX[usize::from(b & 0xf)]);
            }
            c => {
                let mut utf8 = [0u8; 4];
                out.extend_from_slice(c.encode_utf8(&mut utf8).as_bytes());
            }
        }
    }
    out.push(b'"');
}

/// The table a writer reads: times, row-major values of `width` columns, and the columns to
/// write (indices into a row, in output order).
#[derive(Clone, Copy)]
pub(super) struct Table<'t> {
    pub times: &'t [f64],
    pub values: &'t [f64],
    pub width: usize,
    pub columns: &'t [usize],
}

impl Table<'_> {
    /// Append the CSV lines of `rows`.
    pub(super) fn push_csv_rows(&self, out: &mut Vec<u8>, rows: Range<usize>) {
        let mut digits = zmij::Buffer::new();
        for k in rows {
            let row = &self.values[k * self.width..(k + 1) * self.width];
            let values = self.columns.iter().map(|&j| row[j]);
            push_csv_line(out, self.times[k], values, &mut digits);
        }
    }

    /// Append the JSON members `"name": [values over time]` of the output columns `range`
    /// (a leading comma unless the range starts at the first column). The columns are first
    /// gathered row by row into one contiguous block (reading a column down a row-major table
    /// would touch one cache line per value).
    pub(super) fn push_json_columns(
        &self,
        out: &mut Vec<u8>,
        names: &[String],
        range: Range<usize>,
    ) {
        let rows = self.times.len();
        let columns = &self.columns[range.clone()];
        let mut block = vec![0.0; columns.len() * rows];
        for k in 0..rows {
            let row = &self.values[k * self.width..(k + 1) * self.width];
            for (c, &j) in columns.iter().enumerate() {
                block[c * rows + k] = row[j];
            }
        }
        let mut digits = zmij::Buffer::new();
        for (local, c) in range.enumerate() {
            if c > 0 {
                out.push(b',');
            }
            push_json_string(out, &names[self.columns[c]]);
            out.extend_from_slice(b":[");
            let column = &block[local * rows..(local + 1) * rows];
            for (k, &v) in column.iter().enumerate() {
                if k > 0 {
                    out.push(b',');
                }
                push_json_number(out, v, &mut digits);
            }
            out.push(b']');
        }
    }
}
