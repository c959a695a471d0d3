//! One JSON object per line, each written whole.
//!
//! A line is formatted in memory and handed to the kernel in one `write` on a file opened with
//! `O_APPEND`, so a process killed between two events never leaves half a line behind, and
//! several writers never interleave inside a line. Nothing is buffered in user space: what was
//! logged before a SIGKILL is on disk.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::Path;

/// A simulated time as logged: rounded to the nanosecond, so `tick * dt` prints as `46.8`
/// rather than `46.800000000000004`.
pub fn stamp(t: f64) -> f64 {
    if t.is_finite() {
        (t * 1e9).round() / 1e9
    } else {
        t
    }
}

/// An append-only JSONL log.
#[derive(Debug)]
pub struct JsonlLog {
    file: File,
    line: Vec<u8>,
}

impl JsonlLog {
    /// Opens (creating) `path` for appending.
    pub fn open(path: &Path) -> io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self { file, line: Vec::with_capacity(512) })
    }

    /// Appends one object (anything that serializes to a JSON object).
    pub fn write<T: serde::Serialize>(&mut self, value: &T) -> io::Result<()> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, value).map_err(io::Error::other)?;
        self.line.push(b'\n');
        self.file.write_all(&self.line)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn stamps_print_as_the_decimal_they_mean() {
        let t = 2340.0 * 0.02;
        assert_eq!(serde_json::to_string(&t).expect("json"), "46.800000000000004");
        assert_eq!(serde_json::to_string(&super::stamp(t)).expect("json"), "46.8");
        assert_eq!(super::stamp(9.415000000000001), 9.415);
    }
}
