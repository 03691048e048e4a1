//! Source files and their identities. A [`SourceMap`] owns the text of every file of a run and
//! hands out [`FileId`]s; spans refer to files by id only. [`LineIndex`] turns byte offsets into
//! 1-based line and column numbers when (and only when) a diagnostic is shown.

use serde::Serialize;

/// Identifies one file of a [`SourceMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct FileId(pub u32);

/// One source file: a display name (usually the path as given) and its text.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// The id under which the file is registered.
    pub id: FileId,
    /// The name shown in diagnostics.
    pub name: String,
    /// The full text.
    pub text: String,
    /// Line starts, computed once when the file is added.
    pub line_index: LineIndex,
}

/// All files of one run, indexed by [`FileId`].
#[derive(Clone, Debug, Default)]
pub struct SourceMap {
    files: Vec<SourceFile>,
}

impl SourceMap {
    /// An empty map.
    pub fn new() -> SourceMap {
        SourceMap::default()
    }

    /// Registers a file and returns its id.
    pub fn add(&mut self, name: impl Into<String>, text: impl Into<String>) -> FileId {
        let id = FileId(u32::try_from(self.files.len()).expect("invariant: fewer than 2^32 files"));
        let text = text.into();
        let line_index = LineIndex::new(&text);
        self.files.push(SourceFile {
            id,
            name: name.into(),
            text,
            line_index,
        });
        id
    }

    /// The file with this id.
    ///
    /// # Panics
    /// If the id was not handed out by this map (a caller bug).
    pub fn get(&self, id: FileId) -> &SourceFile {
        &self.files[id.0 as usize]
    }

    /// All files in the order they were added.
    pub fn files(&self) -> &[SourceFile] {
        &self.files
    }
}

/// Byte offsets of line starts, for offset → (line, column) conversion by binary search.
#[derive(Clone, Debug, Default)]
pub struct LineIndex {
    line_starts: Vec<u32>,
}

impl LineIndex {
    /// Scans `text` for `\n` line breaks (a `\r\n` ending counts as one break).
    pub fn new(text: &str) -> LineIndex {
        let mut line_starts = vec![0];
        line_starts.extend(
            text.bytes()
                .enumerate()
                .filter(|&(_, b)| b == b'\n')
                .map(|(i, _)| u32::try_from(i + 1).unwrap_or(u32::MAX)),
        );
        LineIndex { line_starts }
    }

    /// 1-based line and 1-based column (counted in characters) of byte `offset` in `text`
    /// (the text this index was built from). Offsets past the end map to the end.
    pub fn line_col(&self, text: &str, offset: u32) -> (u32, u32) {
        let offset = offset.min(u32::try_from(text.len()).unwrap_or(u32::MAX));
        let line = self.line_starts.partition_point(|&s| s <= offset) - 1;
        let start = self.line_starts[line] as usize;
        let mut end = offset as usize;
        while end > start && !text.is_char_boundary(end) {
            end -= 1;
        }
        let column = text[start..end].chars().count() + 1;
        (line as u32 + 1, column as u32)
    }

    /// Number of lines (a final line without `\n` counts).
    pub fn line_count(&self) -> usize {
        self.line_starts.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one_and_in_characters() {
        let text = "ab\ncé d\n";
        let index = LineIndex::new(text);
        assert_eq!(index.line_col(text, 0), (1, 1));
        assert_eq!(index.line_col(text, 3), (2, 1));
        // 'é' is two bytes; 'd' is the fourth character of line 2.
        assert_eq!(index.line_col(text, 7), (2, 4));
        assert_eq!(index.line_col(text, 100), (3, 1));
    }
}
