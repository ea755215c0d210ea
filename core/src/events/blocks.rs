//! Fixed-size words read in blocks from the binary part of an event file, with the byte
//! offset kept for error messages and a clear error when the file ends inside a word.

use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use super::EventError;

/// Bytes read per block.
const BLOCK_BYTES: usize = 256 * 1024;

/// Reads whole words of `word_bytes` from a file, a block at a time.
pub(crate) struct WordBlocks {
    path: PathBuf,
    reader: BufReader<std::fs::File>,
    word_bytes: usize,
    /// Byte offset in the file of the next block.
    offset: u64,
    /// File length (bytes).
    len: u64,
    buffer: Vec<u8>,
}

impl WordBlocks {
    /// Continues `reader` (positioned at byte `offset` of `path`) in words of `word_bytes`.
    pub fn new(
        path: &Path,
        reader: BufReader<std::fs::File>,
        offset: u64,
        word_bytes: usize,
    ) -> Self {
        let len = reader.get_ref().metadata().map_or(0, |m| m.len());
        Self {
            len,
            path: path.to_path_buf(),
            reader,
            word_bytes,
            offset,
            buffer: vec![0; BLOCK_BYTES / word_bytes * word_bytes],
        }
    }

    /// The part of the file read so far, in [0, 1].
    pub fn fraction_read(&self) -> f64 {
        if self.len == 0 {
            1.0
        } else {
            (self.offset as f64 / self.len as f64).min(1.0)
        }
    }

    /// The next block of whole words (empty at the end of the file) and the file offset
    /// of its first byte.
    pub fn next(&mut self) -> Result<(&[u8], u64), EventError> {
        let mut filled = 0;
        while filled < self.buffer.len() {
            let n = self
                .reader
                .read(&mut self.buffer[filled..])
                .map_err(|source| EventError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            if n == 0 {
                break;
            }
            filled += n;
        }
        let partial = filled % self.word_bytes;
        if partial != 0 {
            return Err(EventError::Format {
                path: self.path.clone(),
                offset: self.offset + (filled - partial) as u64,
                what: format!(
                    "{partial} trailing bytes: the file ends inside a word of {} bytes",
                    self.word_bytes
                ),
            });
        }
        let start = self.offset;
        self.offset += filled as u64;
        Ok((&self.buffer[..filled], start))
    }
}
