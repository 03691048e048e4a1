//! Simulation results: variable names, times and values, and writers a user can open in any
//! tool. Files are written atomically (a temporary file in the target directory, then a
//! rename), so a reader never sees half a file and an earlier result is never half-replaced.
//! The simulator appends to its trajectory as it goes, so the points up to a failure survive.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use crate::SimError;

/// A table of results: one row per time, one column per name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    names: Vec<String>,
    times: Vec<f64>,
    /// Row-major: `values[k * names.len() + j]` is column `j` at `times[k]`.
    values: Vec<f64>,
}

impl Trajectory {
    pub fn new(names: Vec<String>) -> Self {
        Self {
            names,
            times: Vec::new(),
            values: Vec::new(),
        }
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn times(&self) -> &[f64] {
        &self.times
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Append a row; `row` has one value per name.
    pub fn push(&mut self, t: f64, row: &[f64]) {
        debug_assert_eq!(row.len(), self.names.len());
        self.times.push(t);
        self.values.extend_from_slice(row);
    }

    /// Append a row assembled from several slices (e.g. variables, then inputs).
    pub fn push_parts(&mut self, t: f64, parts: &[&[f64]]) {
        self.times.push(t);
        for p in parts {
            self.values.extend_from_slice(p);
        }
        debug_assert_eq!(self.values.len(), self.times.len() * self.names.len());
    }

    /// The row at index `k`.
    pub fn row(&self, k: usize) -> &[f64] {
        let w = self.names.len();
        &self.values[k * w..(k + 1) * w]
    }

    /// Index of the column called `name`.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The column called `name`, as a vector over time.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let j = self.column_index(name)?;
        Some((0..self.len()).map(|k| self.row(k)[j]).collect())
    }

    /// A copy with only the named columns (in the given order); unknown names are an error.
    pub fn select(&self, names: &[&str]) -> Result<Trajectory, SimError> {
        let mut idx = Vec::with_capacity(names.len());
        for n in names {
            idx.push(
                self.column_index(n)
                    .ok_or_else(|| SimError::InvalidArgument {
                        message: format!("no variable called {n} in the results"),
                    })?,
            );
        }
        let mut out = Trajectory::new(names.iter().map(|s| s.to_string()).collect());
        for k in 0..self.len() {
            let row = self.row(k);
            out.times.push(self.times[k]);
            out.values.extend(idx.iter().map(|&j| row[j]));
        }
        Ok(out)
    }

    /// CSV text: a `time` column first, then one column per name.
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(16 * (self.len() + 1) * (self.names.len() + 1));
        s.push_str("time");
        for n in &self.names {
            s.push(',');
            s.push_str(&csv_field(n));
        }
        s.push('\n');
        for k in 0..self.len() {
            s.push_str(&self.times[k].to_string());
            for v in self.row(k) {
                s.push(',');
                s.push_str(&v.to_string());
            }
            s.push('\n');
        }
        s
    }

    /// JSON text: `{"names": [...], "time": [...], "values": {"name": [...], ...}}`.
    pub fn to_json(&self) -> String {
        let mut values = serde_json::Map::new();
        for (j, n) in self.names.iter().enumerate() {
            let col: Vec<serde_json::Value> = (0..self.len())
                .map(|k| json_number(self.row(k)[j]))
                .collect();
            values.insert(n.clone(), serde_json::Value::Array(col));
        }
        let doc = serde_json::json!({
            "names": self.names,
            "time": self.times.iter().map(|&t| json_number(t)).collect::<Vec<_>>(),
            "values": values,
        });
        doc.to_string()
    }

    /// Write CSV atomically to `path`.
    pub fn write_csv(&self, path: &Path) -> Result<(), SimError> {
        write_atomic(path, self.to_csv().as_bytes())
    }

    /// Write JSON atomically to `path`.
    pub fn write_json(&self, path: &Path) -> Result<(), SimError> {
        write_atomic(path, self.to_json().as_bytes())
    }
}

/// Non-finite numbers are not JSON: they are written as null.
fn json_number(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Write `bytes` to a temporary file next to `path`, flush it, then rename it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    let io = |e: std::io::Error| SimError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(io)?;
    tmp.write_all(bytes).map_err(io)?;
    // Temporary files are created owner-only (0600); a results file is an ordinary document.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::Permissions::from_mode(0o644);
        tmp.as_file().set_permissions(mode).map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}
