//! A CSV results file written while the run goes on: formatting the ~10⁶ numbers of a long
//! closed-loop run at its end cost as long as a twentieth of the run, on the critical path.
//! The simulation is single-threaded, so a second thread can format the rows as they become
//! final and write them into the temporary file; at the end only the last rows, a flush and the
//! rename are left.
//!
//! The caller hands over rows ([`CsvStream::push`]); they are gathered into batches (the
//! output columns only) sent to the writer thread, which formats them exactly as the writer of
//! a whole table does ([`super::text::push_csv_line`]) and returns the batch buffers for reuse.
//! The writer syncs the file every [`SYNC_BYTES`], so that the final `fsync` does not have to
//! write the whole file. The result stays atomic: the rows go into a temporary file next to the
//! target (`.<name>.<random>.tmp`), which the writer renames over it once told that every row
//! is there ([`CsvStream::finish_in_background`]: the last rows, the sync and the rename — which
//! frees the blocks of the file it replaces, ~10 ms for 33 MB — overlap what the caller does
//! next). Dropping the stream unfinished deletes the temporary file; so does
//! [`super::discard_unfinished_files`] before an exit without unwinding (a process killed
//! outright, SIGKILL, leaves it behind, hidden and named after the target). An IO error stops
//! the writer; the finish returns it.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

use super::text;
use crate::SimError;

/// Values (times included) in one batch handed to the writer thread.
const BATCH_VALUES: usize = 16 * 1024;
/// The writer writes its text to the file in pieces of about this size.
const WRITE_BYTES: usize = 256 * 1024;
/// The writer syncs the file to disk after about this much text.
const SYNC_BYTES: usize = 1 << 20;

/// A CSV file being written by a second thread (see the module docs).
pub struct CsvStream {
    path: PathBuf,
    /// Per output column, its index in a pushed row.
    columns: Vec<usize>,
    /// Rows not yet sent: `t`, then the output columns.
    batch: Vec<f64>,
    /// `None` once the writer has stopped (an IO error).
    to_writer: Option<mpsc::Sender<Message>>,
    /// Batches the writer is done with.
    spare: mpsc::Receiver<Vec<f64>>,
    /// `None` once finished.
    writer: Option<JoinHandle<Result<(), SimError>>>,
    rows: usize,
}

/// What the writer thread is told.
enum Message {
    /// Rows to append.
    Rows(Vec<f64>),
    /// Every row is there: rename the file into place. Without it (the channel closes), the
    /// temporary file is discarded.
    Finish,
}

/// A stream whose writer is writing its last rows and renaming the file.
pub struct CsvFinish {
    path: PathBuf,
    writer: Option<JoinHandle<Result<(), SimError>>>,
}

impl CsvFinish {
    /// Wait until the file is in place (or the error that stopped it).
    pub fn wait(self) -> Result<(), SimError> {
        match self.writer.map(JoinHandle::join) {
            Some(Ok(result)) => result,
            _ => Err(super::io_error(
                &self.path,
                &io::Error::other("the results writing thread stopped"),
            )),
        }
    }
}

impl CsvStream {
    /// Start writing `path`: the header is `time`, then `names`; a row pushed later has its
    /// output column `i` at index `columns[i]`. Fails when the temporary file cannot be created.
    pub fn create(path: &Path, names: &[&str], columns: Vec<usize>) -> Result<CsvStream, SimError> {
        if names.len() != columns.len() {
            return Err(SimError::InvalidArgument {
                message: format!(
                    "{} column names for {} columns of a results file",
                    names.len(),
                    columns.len()
                ),
            });
        }
        let file = super::temporary_next_to(path)?;
        let header = text::csv_header(names.iter().copied());
        let (to_writer, batches) = mpsc::channel();
        let (give_back, spare) = mpsc::channel();
        let width = columns.len() + 1;
        let target = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("gmpc results".into())
            .spawn(move || write_batches(file, &target, header, width, &batches, &give_back))
            .map_err(|e| super::io_error(path, &e))?;
        Ok(CsvStream {
            path: path.to_path_buf(),
            columns,
            batch: Vec::with_capacity(BATCH_VALUES),
            to_writer: Some(to_writer),
            spare,
            writer: Some(writer),
            rows: 0,
        })
    }

    /// Columns of a row after `time`.
    pub fn columns(&self) -> usize {
        self.columns.len()
    }

    /// Rows pushed so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Append the row at time `t` (`row` holds at least every index of `columns`).
    pub fn push(&mut self, t: f64, row: &[f64]) {
        self.batch.push(t);
        self.batch.extend(self.columns.iter().map(|&j| row[j]));
        self.rows += 1;
        if self.batch.len() + self.columns.len() >= BATCH_VALUES {
            self.send();
        }
    }

    /// Hand the pending rows to the writer.
    fn send(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let next = self
            .spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH_VALUES));
        let full = std::mem::replace(&mut self.batch, next);
        self.batch.clear();
        self.tell(Message::Rows(full));
    }

    fn tell(&mut self, message: Message) {
        let stopped = self
            .to_writer
            .as_ref()
            .is_none_or(|tx| tx.send(message).is_err());
        if stopped {
            // The writer stopped on an IO error, which the finish reports.
            self.to_writer = None;
        }
    }

    /// Every row is pushed: the writer writes the last ones, syncs the file and renames it over
    /// the target while the caller goes on.
    pub fn finish_in_background(mut self) -> CsvFinish {
        self.send();
        self.tell(Message::Finish);
        self.to_writer = None;
        CsvFinish {
            path: std::mem::take(&mut self.path),
            writer: self.writer.take(),
        }
    }

    /// [`Self::finish_in_background`] and wait for it.
    pub fn finish(self) -> Result<(), SimError> {
        self.finish_in_background().wait()
    }
}

impl Drop for CsvStream {
    /// Unfinished: stop the writer; its temporary file is deleted with it.
    fn drop(&mut self) {
        self.to_writer = None;
        if let Some(writer) = self.writer.take() {
            // Discarding cannot fail in a way worth reporting: the file is not kept either way.
            writer.join().ok();
        }
    }
}

/// The writer thread: format the batches of `width` values per row in order, write them
/// behind `header`, sync every [`SYNC_BYTES`], give each batch back; at [`Message::Finish`]
/// rename the file to `target`, else (the channel closed first) discard it.
fn write_batches(
    mut file: super::Temporary,
    target: &Path,
    header: Vec<u8>,
    width: usize,
    messages: &mpsc::Receiver<Message>,
    give_back: &mpsc::Sender<Vec<f64>>,
) -> Result<(), SimError> {
    let io = |e: io::Error| super::io_error(target, &e);
    let mut out = header;
    out.reserve(WRITE_BYTES);
    let mut digits = zmij::Buffer::new();
    let mut unsynced = 0;
    for message in messages {
        let batch = match message {
            Message::Rows(batch) => batch,
            Message::Finish => {
                file.write_all(&out).map_err(io)?;
                return super::persist(file, target);
            }
        };
        for row in batch.chunks_exact(width) {
            text::push_csv_line(&mut out, row[0], row[1..].iter().copied(), &mut digits);
        }
        // The caller may be gone (finished): the batch is dropped then.
        give_back.send(batch).ok();
        if out.len() >= WRITE_BYTES {
            file.write_all(&out).map_err(io)?;
            unsynced += out.len();
            out.clear();
            if unsynced >= SYNC_BYTES {
                file.sync_data().map_err(io)?;
                unsynced = 0;
            }
        }
    }
    // Dropped unfinished: the temporary file goes with `file`.
    Ok(())
}
