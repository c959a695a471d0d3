//! What the plant records into the run directory: `trajectory.csv` (ground truth, uav 0 is the
//! target) at the scenario's sample period.

use crate::world::{BodyState, World};
use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use uav_contract::records::TrajectoryRow;
pub use uav_contract::records::TRAJECTORY_HEADER;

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
    /// Creates `dir/trajectory.csv` writing one row per flying body every `every` ticks.
    pub fn create(dir: &Path, every: u64) -> io::Result<Self> {
        let file = File::create(dir.join("trajectory.csv"))?;
        let mut buf = Vec::with_capacity(1 << 16);
        writeln!(buf, "{TRAJECTORY_HEADER}")?;
        let mut w = Self { file, buf, every: every.max(1), last_flush: Instant::now() };
        w.flush()?;
        Ok(w)
    }

    /// Records the world if this tick is a sample tick.
    pub fn record(&mut self, w: &World) -> io::Result<()> {
        if !w.tick.is_multiple_of(self.every) {
            return Ok(());
        }
        let t = w.t();
        let x = &w.target;
        let row = |uav: usize, x: &[f64]| TrajectoryRow { t, uav: uav as u16, px: x[0], py: x[2], vx: x[1], vy: x[3] };
        row(0, &x[..]).write_line(&mut self.buf)?;
        for (i, b) in w.bodies.iter().enumerate() {
            if b.state == BodyState::Flying {
                row(i + 1, &b.x[..]).write_line(&mut self.buf)?;
            }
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
