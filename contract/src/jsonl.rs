//! One JSON object per line, each written whole.
//!
//! A line is formatted in memory and handed to the kernel in one `write` on a file opened with
//! `O_APPEND`, so a process killed between two events never leaves half a line behind, and
//! several writers never interleave inside a line. Nothing is buffered in user space: what was
//! logged before a SIGKILL is on disk.
//!
//! The in-process simulation, whose logs only its own process writes, opens them
//! [`JsonlLog::open_batched`]: whole lines collect in memory and go to the kernel together, at
//! most [`BATCH_BYTES`] or [`BATCH_WALL`] of wall time behind. The file still only ever ends on
//! a whole line (a `write` of complete lines), and a flight writes its 60,000 telemetry lines in
//! a hundred `write`s instead of 60,000.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// A batched log hands its lines to the kernel once they fill this many bytes ...
pub const BATCH_BYTES: usize = 1 << 16;
/// ... or once the oldest has waited this long.
pub const BATCH_WALL: Duration = Duration::from_millis(100);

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
    /// The line being written, or in a batched log the whole lines not yet written.
    line: Vec<u8>,
    /// A batched log: when its buffer was last handed to the kernel.
    batched: Option<Instant>,
}

impl JsonlLog {
    /// Opens (creating) `path` for appending; every line is written at once.
    pub fn open(path: &Path) -> io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self { file, line: Vec::with_capacity(512), batched: None })
    }

    /// Opens (creating) `path` for appending, its lines written in batches (module docs). Call
    /// [`Self::flush`] at the end to see an error; dropping the log flushes without reporting.
    pub fn open_batched(path: &Path) -> io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self { file, line: Vec::with_capacity(BATCH_BYTES + 4096), batched: Some(Instant::now()) })
    }

    /// Appends one object (anything that serializes to a JSON object).
    pub fn write<T: serde::Serialize>(&mut self, value: &T) -> io::Result<()> {
        self.write_with(|line| serde_json::to_writer(line, value))
    }

    /// Appends one object that `json` appends to the buffer it is given, as one whole line
    /// (for a writer that knows its object's bytes faster than `Serialize` makes them:
    /// [`crate::records::AgentLineRef::write_json`]). On an error nothing of it is kept.
    pub fn write_with(&mut self, json: impl FnOnce(&mut Vec<u8>) -> serde_json::Result<()>) -> io::Result<()> {
        let Some(since) = self.batched else {
            self.line.clear();
            json(&mut self.line).map_err(io::Error::other)?;
            self.line.push(b'\n');
            return self.file.write_all(&self.line);
        };
        let whole = self.line.len();
        if let Err(e) = json(&mut self.line) {
            // What did serialize of this line is not kept: the buffer holds whole lines only.
            self.line.truncate(whole);
            return Err(io::Error::other(e));
        }
        self.line.push(b'\n');
        if self.line.len() >= BATCH_BYTES || since.elapsed() >= BATCH_WALL {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands the lines a batched log holds to the kernel (nothing to do for an unbatched one).
    pub fn flush(&mut self) -> io::Result<()> {
        if self.batched.is_some() {
            self.batched = Some(Instant::now());
            let r = self.file.write_all(&self.line);
            self.line.clear();
            r?;
        }
        Ok(())
    }
}

impl Drop for JsonlLog {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_batched_log_writes_the_same_whole_lines_and_holds_back_at_most_a_batch() {
        let dir = std::env::temp_dir().join(format!("uav-jsonl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let (plain, batched) = (dir.join("plain.jsonl"), dir.join("batched.jsonl"));
        let mut a = super::JsonlLog::open(&plain).expect("open");
        let mut b = super::JsonlLog::open_batched(&batched).expect("open");
        let line = |i: u64| serde_json::json!({"tick": i, "event": "telemetry", "c": i as f64 / 3.0});
        let mut written = 0;
        for i in 0..5_000u64 {
            a.write(&line(i)).expect("write");
            b.write(&line(i)).expect("write");
            let on_disk = std::fs::read(&batched).expect("read");
            // Always whole lines, never further behind than a batch.
            assert!(on_disk.is_empty() || on_disk.ends_with(b"\n"));
            assert!(std::fs::metadata(&plain).expect("meta").len() as usize - on_disk.len() <= super::BATCH_BYTES);
            written = written.max(on_disk.len());
        }
        assert!(written > 0, "5,000 lines fill more than one batch");
        drop(b);
        assert_eq!(std::fs::read(&plain).expect("read"), std::fs::read(&batched).expect("read"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn stamps_print_as_the_decimal_they_mean() {
        let t = 2340.0 * 0.02;
        assert_eq!(serde_json::to_string(&t).expect("json"), "46.800000000000004");
        assert_eq!(serde_json::to_string(&super::stamp(t)).expect("json"), "46.8");
        assert_eq!(super::stamp(9.415000000000001), 9.415);
    }
}
