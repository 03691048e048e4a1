//! Simulation results: variable names, times and values, and writers a user can open in any
//! tool. Files are written atomically (a temporary file in the target directory, then a
//! rename), so a reader never sees half a file and an earlier result is never half-replaced.
//! The simulator appends to its trajectory as it goes, so the points up to a failure survive.
//!
//! Writing is a [`TrajectoryView`] (the columns to write, by index: no copy of the table):
//! numbers are the shortest text that parses back bit-identical ([`text`]), formatted in parts
//! on several threads and written in order straight into the temporary file ([`ordered`]).
//! A closed-loop run can instead stream its CSV rows to a writer thread as they become final
//! ([`CsvStream`]), so that little is left to do when the run ends.

mod ordered;
mod stream;
mod text;

pub use stream::{CsvFinish, CsvStream};

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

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

    /// Drop every row (the names stay; the memory is kept for new rows).
    pub fn clear(&mut self) {
        self.times.clear();
        self.values.clear();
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

    /// Add the columns `names` to every row: `fill(k, t, extra)` writes row `k`'s new values
    /// (one per name, in order; `extra` holds NaN on entry), for `k` in increasing order. The
    /// table is widened in place (no second copy of it).
    pub fn append_columns(
        &mut self,
        names: Vec<String>,
        mut fill: impl FnMut(usize, f64, &mut [f64]),
    ) {
        let (old, added) = (self.names.len(), names.len());
        let new = old + added;
        let rows = self.len();
        self.names.extend(names);
        if added == 0 {
            for (k, &t) in self.times.iter().enumerate() {
                fill(k, t, &mut []);
            }
            return;
        }
        self.values.reserve_exact(rows * added);
        self.values.resize(rows * new, f64::NAN);
        // From the last row down, each row moves to its wider place above the ones not yet
        // moved (row k's new start k·new is at or past its old start k·old).
        for k in (0..rows).rev() {
            self.values.copy_within(k * old..(k + 1) * old, k * new);
            self.values[k * new + old..(k + 1) * new].fill(f64::NAN);
        }
        for (k, &t) in self.times.iter().enumerate() {
            fill(k, t, &mut self.values[k * new + old..(k + 1) * new]);
        }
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

    /// The named columns (in the given order) for writing; unknown names are an error.
    pub fn view(&self, names: &[&str]) -> Result<TrajectoryView<'_>, SimError> {
        let mut columns = Vec::with_capacity(names.len());
        for n in names {
            columns.push(
                self.column_index(n)
                    .ok_or_else(|| SimError::InvalidArgument {
                        message: format!("no variable called {n} in the results"),
                    })?,
            );
        }
        Ok(TrajectoryView {
            source: self,
            columns,
        })
    }

    /// Every column, for writing.
    pub fn as_view(&self) -> TrajectoryView<'_> {
        TrajectoryView {
            source: self,
            columns: (0..self.names.len()).collect(),
        }
    }

    /// A copy with only the named columns (in the given order); unknown names are an error.
    pub fn select(&self, names: &[&str]) -> Result<Trajectory, SimError> {
        let view = self.view(names)?;
        let mut out = Trajectory::new(names.iter().map(|s| s.to_string()).collect());
        out.times.extend_from_slice(&self.times);
        out.values.reserve(self.len() * view.columns.len());
        for k in 0..self.len() {
            let row = self.row(k);
            out.values.extend(view.columns.iter().map(|&j| row[j]));
        }
        Ok(out)
    }

    /// CSV text: a `time` column first, then one column per name.
    pub fn to_csv(&self) -> String {
        self.as_view().to_csv()
    }

    /// JSON text: `{"names": [...], "time": [...], "values": {"name": [...], ...}}`.
    pub fn to_json(&self) -> String {
        self.as_view().to_json()
    }

    /// Write CSV atomically to `path`.
    pub fn write_csv(&self, path: &Path) -> Result<(), SimError> {
        self.as_view().write_csv(path)
    }

    /// Write JSON atomically to `path`.
    pub fn write_json(&self, path: &Path) -> Result<(), SimError> {
        self.as_view().write_json(path)
    }
}

/// Some columns of a [`Trajectory`], in a chosen order, to write without copying the table.
#[derive(Debug, Clone)]
pub struct TrajectoryView<'t> {
    source: &'t Trajectory,
    /// Indices into a row of `source`, in output order.
    columns: Vec<usize>,
}

/// The text of one part of a file is about this long (rows of CSV, columns of JSON): small
/// enough to keep a few per formatting thread, large enough that handing them over is cheap.
const PART_BYTES: usize = 256 * 1024;
/// A rough length of one number and its separator, to size the parts.
const BYTES_PER_NUMBER: usize = 22;
/// The fewest columns in one part of a JSON file.
const JSON_COLUMNS: usize = 8;

impl<'t> TrajectoryView<'t> {
    /// The names of the columns written (after `time`).
    pub fn names(&self) -> impl Iterator<Item = &'t str> + '_ {
        self.columns.iter().map(|&j| self.source.names[j].as_str())
    }

    /// Rows (times).
    pub fn len(&self) -> usize {
        self.source.len()
    }

    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    fn table(&self) -> text::Table<'_> {
        text::Table {
            times: &self.source.times,
            values: &self.source.values,
            width: self.source.names.len(),
            columns: &self.columns,
        }
    }

    /// CSV text: a `time` column first, then the view's columns.
    pub fn to_csv(&self) -> String {
        let mut out = Vec::new();
        // Writing to memory cannot fail.
        self.csv_into(&mut out).ok();
        bytes_to_string(out)
    }

    /// JSON text: `{"names": [...], "time": [...], "values": {"name": [...], ...}}`, the
    /// columns in the view's order, non-finite numbers `null`.
    pub fn to_json(&self) -> String {
        let mut out = Vec::new();
        self.json_into(&mut out).ok();
        bytes_to_string(out)
    }

    /// Write CSV atomically to `path`.
    pub fn write_csv(&self, path: &Path) -> Result<(), SimError> {
        write_atomic_with(path, &mut |file| self.csv_into(file))
    }

    /// Write JSON atomically to `path`.
    pub fn write_json(&self, path: &Path) -> Result<(), SimError> {
        write_atomic_with(path, &mut |file| self.json_into(file))
    }

    fn csv_into(&self, out: &mut dyn Write) -> std::io::Result<()> {
        out.write_all(&text::csv_header(self.names()))?;
        let rows = self.len();
        let per_part = (PART_BYTES / (BYTES_PER_NUMBER * (self.columns.len() + 1))).max(1);
        let table = self.table();
        ordered::write_ordered(out, rows.div_ceil(per_part), &|p, buf| {
            let first = p * per_part;
            table.push_csv_rows(buf, first..(first + per_part).min(rows));
        })
    }

    fn json_into(&self, out: &mut dyn Write) -> std::io::Result<()> {
        let mut head = b"{\"names\":[".to_vec();
        for (c, n) in self.names().enumerate() {
            if c > 0 {
                head.push(b',');
            }
            text::push_json_string(&mut head, n);
        }
        head.extend_from_slice(b"],\"time\":[");
        let mut digits = zmij::Buffer::new();
        for (k, &t) in self.source.times.iter().enumerate() {
            if k > 0 {
                head.push(b',');
            }
            text::push_json_number(&mut head, t, &mut digits);
        }
        head.extend_from_slice(b"],\"values\":{");
        out.write_all(&head)?;
        let n_columns = self.columns.len();
        // At least a few columns per part, so that gathering them reads whole cache lines.
        let per_part = (PART_BYTES / (BYTES_PER_NUMBER * self.len().max(1))).max(JSON_COLUMNS);
        let table = self.table();
        let names = &self.source.names;
        ordered::write_ordered(out, n_columns.div_ceil(per_part), &|p, buf| {
            let first = p * per_part;
            table.push_json_columns(buf, names, first..(first + per_part).min(n_columns));
        })?;
        out.write_all(b"}}")
    }
}

/// The writers only join valid UTF-8 (names are `String`s, the rest ASCII).
fn bytes_to_string(bytes: Vec<u8>) -> String {
    String::from_utf8(bytes).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
}

/// Write `bytes` to a temporary file next to `path`, flush it, then rename it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    write_atomic_with(path, &mut |file| file.write_all(bytes))
}

/// As [`write_atomic`], the contents written by `write` (into an unbuffered file: write large
/// pieces).
fn write_atomic_with(
    path: &Path,
    write: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), SimError> {
    let mut tmp = temporary_next_to(path)?;
    write(tmp.file_mut()).map_err(|e| io_error(path, &e))?;
    persist(tmp, path)
}

fn io_error(path: &Path, e: &std::io::Error) -> SimError {
    SimError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The temporary files being written, by path: what [`discard_unfinished_files`] removes.
static UNFINISHED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A results file being written: a temporary file deleted when dropped unpersisted, listed in
/// [`UNFINISHED`] while it exists, and renamed to `target` when complete; or, for a target that
/// is not a regular file, the target itself.
struct Temporary {
    file: Sink,
    /// Where the finished file is renamed to: the output path, or the file a symbolic link
    /// there points to (renaming over the link would replace it).
    target: PathBuf,
    /// Dropped after `file` (field order): the path leaves the list once the file is gone or
    /// renamed. `None` for a [`Sink::Direct`] target, which is never deleted.
    listed: Option<Listed>,
}

/// Where a results file's bytes go.
enum Sink {
    /// A hidden file next to the target, renamed over it when complete.
    Temporary(tempfile::NamedTempFile),
    /// The target itself, when it exists and is not a regular file: a device such as
    /// `/dev/null`, a FIFO, a terminal. Renaming over one would replace it with a regular
    /// file (as root, `--out /dev/null` would have turned `/dev/null` into a file).
    Direct(std::fs::File),
}

impl Temporary {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.file_mut().write_all(bytes)
    }

    fn file_mut(&mut self) -> &mut std::fs::File {
        match &mut self.file {
            Sink::Temporary(t) => t.as_file_mut(),
            Sink::Direct(f) => f,
        }
    }

    /// Sync what was written to disk (a temporary file only: devices and FIFOs have nothing
    /// to sync, and `fsync` fails on some of them).
    fn sync_data(&self) -> std::io::Result<()> {
        match &self.file {
            Sink::Temporary(t) => t.as_file().sync_data(),
            Sink::Direct(_) => Ok(()),
        }
    }
}

/// A path in [`UNFINISHED`] until dropped.
struct Listed(PathBuf);

impl Listed {
    fn new(path: &Path) -> Self {
        let path = path.to_path_buf();
        unfinished().push(path.clone());
        Self(path)
    }
}

impl Drop for Listed {
    fn drop(&mut self) {
        let mut list = unfinished();
        if let Some(i) = list.iter().position(|p| *p == self.0) {
            list.swap_remove(i);
        }
    }
}

fn unfinished() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while the list was held leaves it valid (pushes and removals are whole).
    UNFINISHED.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Delete every results file still being written (their temporary files) and return how many
/// were deleted. For a process about to exit without unwinding (a second Ctrl-C): the files'
/// own clean-up would not run. The list stays locked until the process ends, so that no file
/// is added (or renamed out of the list) in between; call it only right before exiting.
pub fn discard_unfinished_files() -> usize {
    let list = unfinished();
    let removed = list
        .iter()
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count();
    // Held until the exit: a writer finishing now waits instead of renaming a deleted file.
    std::mem::forget(list);
    removed
}

/// A new temporary file in `path`'s directory, `.<name>.<random>.tmp` (hidden, and named after
/// its target should a killed process leave it behind). A symbolic link is followed to its
/// file; an existing target that is not a regular file (a device, a FIFO) is opened for writing
/// instead, and written in place.
fn temporary_next_to(path: &Path) -> Result<Temporary, SimError> {
    let target = match std::fs::metadata(path) {
        Ok(meta) if !meta.is_file() && !meta.is_dir() => {
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| io_error(path, &e))?;
            return Ok(Temporary {
                file: Sink::Direct(file),
                target: path.to_path_buf(),
                listed: None,
            });
        }
        // A link to an existing file: the file is replaced, the link kept.
        Ok(_) if path.is_symlink() => {
            std::fs::canonicalize(path).map_err(|e| io_error(path, &e))?
        }
        _ => path.to_path_buf(),
    };
    let path = target.as_path();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().map_or_else(
        || "results".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let file = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| io_error(path, &e))?;
    let listed = Some(Listed::new(file.path()));
    Ok(Temporary {
        file: Sink::Temporary(file),
        target,
        listed,
    })
}

/// Make the written temporary file `tmp` an ordinary document, sync it and rename it to its
/// target (`path` as the user gave it names the errors); a direct target is complete as it is.
fn persist(tmp: Temporary, path: &Path) -> Result<(), SimError> {
    let Temporary {
        file,
        target,
        listed,
    } = tmp;
    let tmp = match file {
        Sink::Temporary(tmp) => tmp,
        Sink::Direct(_) => return Ok(()),
    };
    let io = |e: std::io::Error| io_error(path, &e);
    // Temporary files are created owner-only (0600); a results file is an ordinary document.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::Permissions::from_mode(0o644);
        tmp.as_file().set_permissions(mode).map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(&target).map_err(|e| io(e.error))?;
    drop(listed);
    Ok(())
}
