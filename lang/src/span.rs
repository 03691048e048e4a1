//! Source positions. Every syntax-tree node carries a [`Span`]: the file it came from and a byte
//! range into that file's text. Line and column are derived only when a diagnostic is rendered
//! (see [`crate::source::LineIndex`]), so spans stay two integers and cheap to copy.

use crate::source::FileId;
use serde::Serialize;

/// A byte range `start..end` in one source file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct Span {
    /// The file the range points into.
    pub file: FileId,
    /// Byte offset of the first byte.
    pub start: u32,
    /// Byte offset one past the last byte (`start == end` for an empty position).
    pub end: u32,
}

impl Span {
    /// A span from byte offsets. Offsets above `u32::MAX` are clamped; the front end refuses
    /// files that large before parsing, so clamping never happens in practice.
    pub fn new(file: FileId, start: usize, end: usize) -> Span {
        let clamp = |x: usize| u32::try_from(x).unwrap_or(u32::MAX);
        Span {
            file,
            start: clamp(start),
            end: clamp(end.max(start)),
        }
    }

    /// The smallest span covering both `self` and `other` (same file assumed).
    pub fn to(self, other: Span) -> Span {
        Span {
            file: self.file,
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }

    /// The byte range as `usize`s, for slicing the source text.
    pub fn range(self) -> std::ops::Range<usize> {
        self.start as usize..self.end as usize
    }

    /// Length in bytes.
    pub fn len(self) -> u32 {
        self.end - self.start
    }

    /// True for an empty (zero-width) span.
    pub fn is_empty(self) -> bool {
        self.start == self.end
    }
}
