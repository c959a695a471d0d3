//! What the plant records into the run directory: `trajectory.csv` (ground truth, uav 0 is the
//! target) at the scenario's sample period.

use crate::world::{BodyState, World};
use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// Header of `trajectory.csv`.
pub const TRAJECTORY_HEADER: &str = "t,uav,px,py,vx,vy";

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
        writeln!(self.buf, "{t:.3},0,{:.6},{:.6},{:.6},{:.6}", x[0], x[2], x[1], x[3])?;
        for (i, b) in w.bodies.iter().enumerate() {
            if b.state == BodyState::Flying {
                let x = &b.x;
                writeln!(self.buf, "{t:.3},{},{:.6},{:.6},{:.6},{:.6}", i + 1, x[0], x[2], x[1], x[3])?;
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
