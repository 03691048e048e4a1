//! Text produced in parts on several threads and written in order: a results file of a long
//! run is ~10⁷ numbers, and formatting them is most of the cost of writing it.
//!
//! Worker `w` of `n` formats the parts `w, w + n, w + 2n, …` into its own buffers (at most
//! three alive per worker, recycled through a return channel: no allocation per part once
//! they have grown); the calling thread takes the parts in order and writes them, so the
//! writing overlaps the formatting. A write error stops the workers (their next hand-over
//! fails) and is returned.

use std::io::{self, Write};
use std::sync::mpsc;

/// At most this many formatting threads (the machine's parallelism decides below that).
const MAX_WORKERS: usize = 8;
/// Fewer parts than this are formatted on the calling thread.
const MIN_PARALLEL_PARTS: usize = 4;

/// Write the parts `0..parts` to `out` in order; `fill(p, buf)` appends the text of part `p`
/// to `buf` (which it finds empty).
pub(super) fn write_ordered(
    out: &mut dyn Write,
    parts: usize,
    fill: &(dyn Fn(usize, &mut Vec<u8>) + Sync),
) -> io::Result<()> {
    let workers = if parts < MIN_PARALLEL_PARTS {
        1
    } else {
        std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(MAX_WORKERS)
            .min(parts)
    };
    if workers <= 1 {
        let mut buf = Vec::new();
        for p in 0..parts {
            buf.clear();
            fill(p, &mut buf);
            out.write_all(&buf)?;
        }
        return Ok(());
    }
    std::thread::scope(|scope| {
        let mut lanes = Vec::with_capacity(workers);
        for w in 0..workers {
            let (full_tx, full_rx) = mpsc::sync_channel::<Vec<u8>>(1);
            let (empty_tx, empty_rx) = mpsc::channel::<Vec<u8>>();
            scope.spawn(move || {
                for p in (w..parts).step_by(workers) {
                    let mut buf = empty_rx.try_recv().unwrap_or_default();
                    buf.clear();
                    fill(p, &mut buf);
                    if full_tx.send(buf).is_err() {
                        return; // the writer stopped on an error
                    }
                }
            });
            lanes.push((full_rx, empty_tx));
        }
        for p in 0..parts {
            let (full, empty) = &lanes[p % workers];
            let buf = full
                .recv()
                .map_err(|_| io::Error::other("a results formatting thread stopped"))?;
            out.write_all(&buf)?;
            // A worker past its last part has dropped its receiver: nothing to recycle then.
            empty.send(buf).ok();
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part_text(p: usize, buf: &mut Vec<u8>) {
        // Parts of very different sizes, so that workers finish out of order.
        for _ in 0..(p * 7919) % 300 {
            buf.extend_from_slice(format!("{p};").as_bytes());
        }
        buf.push(b'\n');
    }

    #[test]
    fn parts_come_out_in_order_whatever_the_thread_count() {
        let mut expected = Vec::new();
        for p in 0..500 {
            part_text(p, &mut expected);
        }
        for parts in [0, 1, 3, 4, 5, 500] {
            let mut out = Vec::new();
            write_ordered(&mut out, parts, &part_text).unwrap();
            let mut want = Vec::new();
            for p in 0..parts {
                part_text(p, &mut want);
            }
            assert_eq!(out, want, "{parts} parts");
        }
    }

    /// A sink that fails after `room` bytes.
    struct Full {
        room: usize,
    }

    impl Write for Full {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if buf.len() > self.room {
                return Err(io::Error::other("disk full"));
            }
            self.room -= buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_write_error_stops_the_workers_and_is_returned() {
        let mut sink = Full { room: 10_000 };
        let e = write_ordered(&mut sink, 10_000, &part_text).unwrap_err();
        assert_eq!(e.to_string(), "disk full");
    }
}
