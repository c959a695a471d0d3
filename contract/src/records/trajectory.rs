//! `trajectory.csv`: the plant's ground truth, one row per flying body per sample time (uav 0 is
//! the target). The plant and `simulate` write it through [`TrajectoryWriter`]; the analysis, the
//! checker, the plots, the live view, `status`, the soak and the tests read it through
//! [`read_trajectory`] or, line by line from a growing file, [`parse_trajectory_line`].

use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use super::RecordError;

/// The header of `trajectory.csv`.
pub const TRAJECTORY_HEADER: &str = "t,uav,px,py,vx,vy";

/// One row of `trajectory.csv`: a body's state at a sample time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    /// Simulated time, s (to the millisecond).
    pub t: f64,
    /// The UAV, 0 for the target.
    pub uav: u16,
    /// Position x, m.
    pub px: f64,
    /// Position y, m.
    pub py: f64,
    /// Velocity x, m/s.
    pub vx: f64,
    /// Velocity y, m/s.
    pub vy: f64,
}

impl TrajectoryRow {
    /// Position, m.
    pub fn p(&self) -> [f64; 2] {
        [self.px, self.py]
    }

    /// Velocity, m/s.
    pub fn v(&self) -> [f64; 2] {
        [self.vx, self.vy]
    }

    /// Writes the row as one CSV line: time to the millisecond, the state to the micrometre (or
    /// micrometre per second). Hand-formatted: the plant writes a row per body per sample.
    pub fn write_line(&self, out: &mut impl std::io::Write) -> std::io::Result<()> {
        use super::fixed::write_fixed;
        write_fixed(out, self.t, 3)?;
        write!(out, ",{},", self.uav)?;
        for (i, x) in [self.px, self.py, self.vx, self.vy].into_iter().enumerate() {
            if i > 0 {
                out.write_all(b",")?;
            }
            write_fixed(out, x, 6)?;
        }
        out.write_all(b"\n")
    }

    fn check(self) -> Result<Self, String> {
        for (name, x) in [("t", self.t), ("px", self.px), ("py", self.py), ("vx", self.vx), ("vy", self.vy)] {
            if !x.is_finite() {
                return Err(format!("{name} is not finite: {x}"));
            }
        }
        Ok(self)
    }
}

/// Parses one data line of `trajectory.csv` (not the header); the error is the problem,
/// without the place.
pub fn parse_trajectory_line(line: &str) -> Result<TrajectoryRow, String> {
    let record = csv::StringRecord::from(line.trim().split(',').collect::<Vec<_>>());
    if record.len() != 6 {
        return Err(format!("expected 6 fields {TRAJECTORY_HEADER}, got {}", record.len()));
    }
    let header = csv::StringRecord::from(TRAJECTORY_HEADER.split(',').collect::<Vec<_>>());
    record.deserialize::<TrajectoryRow>(Some(&header)).map_err(|e| e.to_string())?.check()
}

/// Reads `trajectory.csv` (None when the file does not exist). The header must be
/// [`TRAJECTORY_HEADER`]; a malformed row is an error naming its line.
pub fn read_trajectory(path: &Path) -> Result<Option<Vec<TrajectoryRow>>, RecordError> {
    let fail = |problem: String| RecordError { path: path.to_path_buf(), problem };
    let Some(mut r) = super::open_csv(path, TRAJECTORY_HEADER, "")? else { return Ok(None) };
    let mut rows = Vec::new();
    for (i, row) in r.deserialize::<TrajectoryRow>().enumerate() {
        let row = row.map_err(|e| super::csv_problem(&e, TRAJECTORY_HEADER)).and_then(TrajectoryRow::check);
        rows.push(row.map_err(|e| fail(format!("line {}: {e}", i + 2)))?);
    }
    Ok(Some(rows))
}

/// Writes `trajectory.csv`.
///
/// Rows are collected in memory and handed to the kernel in whole sample times (one `write` of
/// complete lines), at least every [`FLUSH_EVERY`] of wall time: a plant killed with SIGKILL
/// leaves a file that ends on a complete sample time, at most that much behind what it ran.
pub struct TrajectoryWriter {
    file: File,
    buf: Vec<u8>,
    every: u64,
    last_flush: Instant,
}

/// Longest wall time rows stay in memory.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);

impl TrajectoryWriter {
    /// Creates `dir/trajectory.csv` writing the rows of every `every`-th tick.
    pub fn create(dir: &Path, every: u64) -> io::Result<Self> {
        let file = File::create(dir.join("trajectory.csv"))?;
        let mut buf = Vec::with_capacity(1 << 16);
        writeln!(buf, "{TRAJECTORY_HEADER}")?;
        let mut w = Self { file, buf, every: every.max(1), last_flush: Instant::now() };
        w.flush()?;
        Ok(w)
    }

    /// Records the rows of tick `tick` (the target's first, then each flying body's) if it is a
    /// sample tick; otherwise `rows` is not read.
    pub fn record(&mut self, tick: u64, rows: impl IntoIterator<Item = TrajectoryRow>) -> io::Result<()> {
        if !tick.is_multiple_of(self.every) {
            return Ok(());
        }
        for row in rows {
            row.write_line(&mut self.buf)?;
        }
        if self.buf.len() >= 1 << 16 || self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.write_all(&self.buf)?;
        self.buf.clear();
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Writes what is left.
    pub fn finish(mut self) -> io::Result<()> {
        self.flush()
    }
}

/// Ticks between two samples for a sample period.
pub fn sample_every(dt: f64, period: f64) -> u64 {
    (period / dt).round().max(1.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectory_rows_round_trip_and_a_bad_row_names_its_line() {
        let dir = std::env::temp_dir().join(format!("uav-trajectory-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("trajectory.csv");
        let rows = [
            TrajectoryRow { t: 0.01, uav: 0, px: 1.0, py: -2.0, vx: 0.5, vy: 0.0 },
            TrajectoryRow { t: 0.01, uav: 6, px: 1.234_567_8, py: 0.0, vx: -0.25, vy: 3.0 },
        ];
        let mut text = format!("{TRAJECTORY_HEADER}\n").into_bytes();
        for r in &rows {
            r.write_line(&mut text).expect("line");
        }
        let text = String::from_utf8(text).expect("utf8");
        assert_eq!(
            text,
            "t,uav,px,py,vx,vy\n0.010,0,1.000000,-2.000000,0.500000,0.000000\n\
             0.010,6,1.234568,0.000000,-0.250000,3.000000\n"
        );
        std::fs::write(&path, &text).expect("write");
        let back = read_trajectory(&path).expect("read").expect("present");
        assert_eq!(back[0], rows[0]);
        assert_eq!(back[1].px, 1.234568);
        assert_eq!(parse_trajectory_line(text.lines().nth(2).expect("row")).expect("line"), back[1]);
        for (bad, why) in [
            ("1.0,2,x,0,0,0", "invalid float"),
            ("1.0,2,0,0,0", "expected 6 fields"),
            ("1.0,2,0,NaN,0,0", "py is not finite"),
            ("1.0,-1,0,0,0,0", "invalid digit"),
        ] {
            let e = parse_trajectory_line(bad).expect_err(bad);
            assert!(e.contains(why), "{bad}: {e}");
            std::fs::write(&path, format!("{TRAJECTORY_HEADER}\n{}\n{bad}\n", text.lines().nth(1).expect("row")))
                .expect("write");
            let e = read_trajectory(&path).expect_err(bad).to_string();
            assert!(e.contains("trajectory.csv") && e.contains("line 3"), "{bad}: {e}");
        }
        std::fs::write(&path, "t,uav,x,y\n").expect("write");
        assert!(read_trajectory(&path).expect_err("header").to_string().contains("expected the header"));
        std::fs::write(&path, "").expect("write");
        assert!(read_trajectory(&path).expect_err("empty").to_string().contains("empty file"));
        assert!(read_trajectory(&dir.join("absent.csv")).expect("absent").is_none());
        std::fs::remove_dir_all(&dir).ok();
    }
}
