//! What the plant records into the run directory: `trajectory.csv` (ground truth, uav 0 is the
//! target) at the scenario's sample period.

use crate::world::{BodyState, World};
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Header of `trajectory.csv`.
pub const TRAJECTORY_HEADER: &str = "t,uav,px,py,vx,vy";

/// Writes `trajectory.csv`.
pub struct TrajectoryWriter {
    out: BufWriter<File>,
    every: u64,
}

impl TrajectoryWriter {
    /// Creates `dir/trajectory.csv` writing one row per flying body every `every` ticks.
    pub fn create(dir: &Path, every: u64) -> io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 16, File::create(dir.join("trajectory.csv"))?);
        writeln!(out, "{TRAJECTORY_HEADER}")?;
        Ok(Self { out, every: every.max(1) })
    }

    /// Records the world if this tick is a sample tick.
    pub fn record(&mut self, w: &World) -> io::Result<()> {
        if !w.tick.is_multiple_of(self.every) {
            return Ok(());
        }
        let t = w.t();
        let x = &w.target;
        writeln!(self.out, "{t:.3},0,{:.6},{:.6},{:.6},{:.6}", x[0], x[2], x[1], x[3])?;
        for (i, b) in w.bodies.iter().enumerate() {
            if b.state == BodyState::Flying {
                let x = &b.x;
                writeln!(self.out, "{t:.3},{},{:.6},{:.6},{:.6},{:.6}", i + 1, x[0], x[2], x[1], x[3])?;
            }
        }
        Ok(())
    }

    /// Flushes to disk.
    pub fn finish(mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Ticks between two samples for a sample period.
pub fn sample_every(dt: f64, period: f64) -> u64 {
    (period / dt).round().max(1.0) as u64
}
